// Combined task and motion planning of a whole assembly job (planning/tamp): the regrasp graphs,
// searches and motions from seeded random stable table poses of both parts to both parts at their
// pre-assembly poses. The paper (FACTS §1) reports no planning times; it reports the executed
// times of the manifold's stages on the real robot, which the plans' estimated execution times are
// compared with: mating part pick-up 7 s, regrasp 23 s, regrasp 22 s, goal 4 s; assembly part
// grasp 7 s, goal 6 s.
//
// BM_PlanAssembly/<assembly>: one plan per iteration (seed = iteration + 1, manual time = the
// planner's wall time on one core); the grasp analysis (on-disk cache) is done once before timing.
// Counters: success_rate, median_s and p90_s of the planning time (and median_cpu_s, p90_cpu_s: this
// thread's CPU time, which a loaded machine does not inflate), median_exec_s of the estimated
// execution time (successful plans), and per stage the median estimated time over successful plans
// (0 where a plan lacks the stage): mating_pickup_s, mating_regrasp1_s, mating_regrasp2_s (all further
// regrasps counted in), mating_goal_s (to staging and the descent to pre-assembly),
// assembly_grasp_s, assembly_regrasp_s, assembly_goal_s; paper_* hold the paper's figures.
#include <benchmark/benchmark.h>

#include <time.h>

#include <algorithm>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "twinsert/core/cell.hpp"
#include "twinsert/core/part_model.hpp"
#include "twinsert/planning/assembly_planner.hpp"

namespace {

using twinsert::planning::AssemblyPlanner;

const twinsert::core::CellDescription& cell() {
  static const twinsert::core::CellDescription c =
      twinsert::core::loadCell(std::string(TWINSERT_ASSETS_DIR) + "/cells/dual_ur3.json");
  return c;
}

struct Loaded {
  twinsert::core::AssemblyModel model;
  std::unique_ptr<AssemblyPlanner> planner;
};
const Loaded& loaded(const std::string& name) {
  static std::map<std::string, std::unique_ptr<Loaded>> cache;
  auto& slot = cache[name];
  if (!slot) {
    slot = std::make_unique<Loaded>();
    slot->model = twinsert::core::loadAssembly(std::string(TWINSERT_ASSETS_DIR) + "/parts/" + name);
    slot->planner = std::make_unique<AssemblyPlanner>(cell(), slot->model);
  }
  return *slot;
}

double threadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double k = p * static_cast<double>(v.size() - 1);
  const size_t i = static_cast<size_t>(k);
  const double f = k - static_cast<double>(i);
  return i + 1 < v.size() ? v[i] * (1.0 - f) + v[i + 1] * f : v[i];
}

void BM_PlanAssembly(benchmark::State& state, const std::string& name) {
  const Loaded& L = loaded(name);
  std::vector<double> times, cpu, exec;
  std::map<std::string, std::vector<double>> stage_times;
  const std::vector<std::string> stage_keys{"mating_pickup_s", "mating_regrasp1_s", "mating_regrasp2_s",
                                            "mating_goal_s",   "assembly_grasp_s",  "assembly_regrasp_s",
                                            "assembly_goal_s"};
  int succeeded = 0, handovers = 0, perpendicular = 0;
  std::uint64_t seed = 0;
  for (auto _ : state) {
    ++seed;
    twinsert::planning::AssemblyPlanRequest req;
    twinsert::planning::AssemblyPlanResult r;
    const double cpu0 = threadCpuSeconds();
    try {
      const auto poses = twinsert::planning::sampleTablePoses(*L.planner, cell(), seed);
      req.T_world_mating_initial = poses.T_world_mating;
      req.T_world_assembly_initial = poses.T_world_assembly;
      twinsert::planning::AssemblyPlannerOptions options;
      options.seed = seed;
      r = L.planner->plan(req, options);
    } catch (const std::runtime_error&) {
      r.success = false;  // no reachable table pose: counts as a failure
    }
    state.SetIterationTime(std::max(1e-9, r.stats.total_time_s));
    times.push_back(r.stats.total_time_s);
    cpu.push_back(threadCpuSeconds() - cpu0);
    if (!r.success) continue;
    ++succeeded;
    handovers += r.plan.handovers > 0;
    perpendicular += r.plan.perpendicular_handover;
    exec.push_back(r.plan.estimatedDuration());
    std::map<std::string, double> per;
    for (const auto& k : stage_keys) per[k] = 0.0;
    for (const auto& s : r.plan.stages) {
      const std::string& n = s.name;
      if (n == "mating: pick-up")
        per["mating_pickup_s"] += s.estimated_time_s;
      else if (n == "mating: regrasp 1")
        per["mating_regrasp1_s"] += s.estimated_time_s;
      else if (n.rfind("mating: regrasp", 0) == 0)
        per["mating_regrasp2_s"] += s.estimated_time_s;
      else if (n == "mating: goal" || n == "mating: descend")
        per["mating_goal_s"] += s.estimated_time_s;
      else if (n == "assembly: grasp")
        per["assembly_grasp_s"] += s.estimated_time_s;
      else if (n.rfind("assembly: regrasp", 0) == 0)
        per["assembly_regrasp_s"] += s.estimated_time_s;
      else if (n == "assembly: goal")
        per["assembly_goal_s"] += s.estimated_time_s;
    }
    for (const auto& [k, v] : per) stage_times[k].push_back(v);
  }
  const double n = static_cast<double>(times.size());
  state.counters["success_rate"] = succeeded / n;
  state.counters["median_s"] = percentile(times, 0.5);
  state.counters["p90_s"] = percentile(times, 0.9);
  state.counters["median_cpu_s"] = percentile(cpu, 0.5);
  state.counters["p90_cpu_s"] = percentile(cpu, 0.9);
  state.counters["median_exec_s"] = percentile(exec, 0.5);
  state.counters["handover_rate"] = succeeded > 0 ? static_cast<double>(handovers) / succeeded : 0.0;
  state.counters["perpendicular_rate"] = succeeded > 0 ? static_cast<double>(perpendicular) / succeeded : 0.0;
  for (const auto& k : stage_keys) state.counters[k] = percentile(stage_times[k], 0.5);
  if (name == "manifold") {
    state.counters["paper_mating_pickup_s"] = 7;
    state.counters["paper_mating_regrasp1_s"] = 23;
    state.counters["paper_mating_regrasp2_s"] = 22;
    state.counters["paper_mating_goal_s"] = 4;
    state.counters["paper_assembly_grasp_s"] = 7;
    state.counters["paper_assembly_goal_s"] = 6;
  }
}

const bool registered = [] {
  for (const char* name : {"manifold", "usb_a", "rj45", "dsub25", "vacuum_tube", "power_plug"}) {
    const std::string n = name;
    benchmark::RegisterBenchmark(("BM_PlanAssembly/" + n).c_str(), [n](benchmark::State& s) { BM_PlanAssembly(s, n); })
        ->Iterations(n == "manifold" ? 50 : 10)
        ->UseManualTime()
        ->Unit(benchmark::kMillisecond);
  }
  return true;
}();

}  // namespace

BENCHMARK_MAIN();
