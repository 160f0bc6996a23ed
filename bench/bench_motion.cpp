// Motion planning of one arm in the dual-arm cell (planning/motion). Goal (issue): median planning
// time per motion <= 50 ms for BM_RRTConnect_UR3 (peers: about 10-120 ms per motion).
//
// Each BM_RRTConnect_UR3 run plans 50 seeded random collision-free start/goal pairs of the left arm
// with the right arm at home, one query per iteration (manual time = the planner's wall time), and
// reports the median and 90th percentile per motion (wall, as planning_time_s, and this thread's
// CPU time, which a loaded machine does not inflate), the success rate, the share of queries whose
// straight segment was already free (answered without RRT) and the mean number of waypoints.
// rrt_only:1 keeps only pairs whose straight segment collides, so RRT runs on every query;
// held_part:1 attaches a part to the left gripper (the part must be avoided too).
#include <benchmark/benchmark.h>

#include <time.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "test_support.hpp"  // planning/motion/tests: the tests' random configurations
#include "twinsert/core/cell.hpp"
#include "twinsert/planning/collision_world.hpp"
#include "twinsert/planning/motion.hpp"

namespace {

using twinsert::core::CellDescription;
using twinsert::core::CollisionGeometry;
using twinsert::core::GeometryType;
using twinsert::core::Joint6;
using twinsert::core::Pose;
using twinsert::planning::ArmJointLimits;
using twinsert::planning::CollisionWorld;
using twinsert::planning::test::randomWithinOneTurn;

constexpr int kQueries = 50;

const CellDescription& cell() {
  static const CellDescription c = twinsert::core::loadCell(std::string(TWINSERT_ASSETS_DIR) + "/cells/dual_ur3.json");
  return c;
}

CollisionGeometry box(double x, double y, double z, const Eigen::Vector3d& at) {
  CollisionGeometry g;
  g.type = GeometryType::Box;
  g.box_size = Eigen::Vector3d(x, y, z);
  g.T_link_geometry = Pose::Identity();
  g.T_link_geometry.translation() = at;
  return g;
}

struct Query {
  Joint6 start, goal;
};

std::vector<Query> makeQueries(CollisionWorld& world, const ArmJointLimits& limits, bool rrt_only, unsigned seed) {
  std::mt19937_64 rng(seed);
  const Joint6 home = cell().arm("left").home_q;
  auto randomFree = [&] {
    for (;;) {
      const Joint6 q = randomWithinOneTurn(rng, limits, home);
      world.setArmJoints("left", q);
      if (!world.inCollision()) return q;
    }
  };
  std::vector<Query> out;
  while (out.size() < kQueries) {
    Query q{randomFree(), randomFree()};
    if (!rrt_only || !world.checkArmSegment("left", q.start, q.goal, 0.02).collision_free) out.push_back(q);
  }
  world.setArmJoints("left", home);
  return out;
}

// This thread's CPU time, s: unlike wall time it does not grow when other processes share the cores.
double threadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

double percentile(std::vector<double> v, double p) {
  std::sort(v.begin(), v.end());
  const size_t i = std::min(v.size() - 1, static_cast<size_t>(std::ceil(p * static_cast<double>(v.size()))) - 1);
  return v[i];
}

void BM_RRTConnect_UR3(benchmark::State& state) {
  const bool held_part = state.range(0) != 0;
  const bool rrt_only = state.range(1) != 0;
  CollisionWorld world(cell());
  if (held_part) {
    // The mating-part stand-in of bench_collision: a block with three pegs, held below the TCP.
    world.addPart("mating",
                  {box(0.04, 0.03, 0.02, {0, 0, 0}), box(0.006, 0.006, 0.015, {-0.012, 0, 0.0175}),
                   box(0.006, 0.006, 0.015, {0, 0, 0.0175}), box(0.006, 0.006, 0.015, {0.012, 0, 0.0175})},
                  Pose::Identity());
    Pose T_tcp_part = Pose::Identity();
    T_tcp_part.translation() = Eigen::Vector3d(0, 0, 0.02);
    world.attachPart("mating", "left", T_tcp_part);
  }
  const ArmJointLimits limits = twinsert::planning::armJointLimits(cell().arm("left"));
  const std::vector<Query> queries = makeQueries(world, limits, rrt_only, 7);

  std::vector<double> times_ms, cpu_ms;
  int succeeded = 0, straight = 0;
  size_t waypoints = 0;
  size_t i = 0;
  for (auto _ : state) {
    const Query& q = queries[i % queries.size()];
    twinsert::planning::RrtConnectOptions options;
    options.seed = i + 1;
    const double cpu0 = threadCpuSeconds();
    const auto r = twinsert::planning::planArmMotion(world, "left", q.start, q.goal, limits, options);
    cpu_ms.push_back(1e3 * (threadCpuSeconds() - cpu0));
    state.SetIterationTime(r.planning_time_s);
    times_ms.push_back(1e3 * r.planning_time_s);
    succeeded += r.success;
    straight += r.success && r.path.size() == 2;
    waypoints += r.path.size();
    ++i;
  }
  const double n = static_cast<double>(times_ms.size());
  state.counters["median_ms"] = percentile(times_ms, 0.5);
  state.counters["p90_ms"] = percentile(times_ms, 0.9);
  state.counters["median_cpu_ms"] = percentile(cpu_ms, 0.5);
  state.counters["p90_cpu_ms"] = percentile(cpu_ms, 0.9);
  state.counters["success_rate"] = succeeded / n;
  state.counters["straight_fraction"] = straight / n;
  state.counters["waypoints"] = succeeded > 0 ? static_cast<double>(waypoints) / succeeded : 0.0;
}
BENCHMARK(BM_RRTConnect_UR3)
    ->ArgNames({"held_part", "rrt_only"})
    ->Args({0, 0})
    ->Args({0, 1})
    ->Args({1, 0})
    ->Args({1, 1})
    ->Iterations(kQueries)
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond);

// Trapezoidal time parameterization of a random path of state.range(0) waypoints.
void BM_TimeParameterize(benchmark::State& state) {
  const ArmJointLimits limits = twinsert::planning::armJointLimits(cell().arm("left"));
  std::mt19937_64 rng(3);
  std::vector<Joint6> path;
  for (int k = 0; k < state.range(0); ++k) path.push_back(randomWithinOneTurn(rng, limits, cell().arm("left").home_q));
  double duration = 0.0;
  for (auto _ : state) {
    const auto traj = twinsert::planning::timeParameterize(path, limits);
    duration = traj.duration();
    benchmark::DoNotOptimize(duration);
  }
  state.counters["trajectory_s"] = duration;
}
BENCHMARK(BM_TimeParameterize)->Arg(5)->Arg(50);

// Sampling a trajectory (what an executor does every control cycle).
void BM_TrajectorySample(benchmark::State& state) {
  const ArmJointLimits limits = twinsert::planning::armJointLimits(cell().arm("left"));
  std::mt19937_64 rng(4);
  std::vector<Joint6> path;
  for (int k = 0; k < 50; ++k) path.push_back(randomWithinOneTurn(rng, limits, cell().arm("left").home_q));
  const auto traj = twinsert::planning::timeParameterize(path, limits);
  double t = 0.0;
  const double dt = 0.008;
  for (auto _ : state) {
    benchmark::DoNotOptimize(traj.position(t));
    t += dt;
    if (t > traj.duration()) t = 0.0;
  }
}
BENCHMARK(BM_TrajectorySample);

// A 100 mm vertical retreat of the TCP from a grasp pose over the table, with collision checks.
void BM_LinearMove_Retreat100mm(benchmark::State& state) {
  CollisionWorld world(cell());
  const auto& arm = cell().arm("left");
  const auto kin = arm.kinematics();
  const ArmJointLimits limits = twinsert::planning::armJointLimits(arm);
  Pose grasp = Pose::Identity();
  grasp.linear() = (Eigen::Matrix3d() << 1, 0, 0, 0, -1, 0, 0, 0, -1).finished();
  grasp.translation() = Eigen::Vector3d(0.35, 0.2, cell().table.topHeight() + 0.03);
  const Joint6 q_grasp = kin.solveTcp(grasp, arm.home_q).front();
  Pose retreat = grasp;
  retreat.translation().z() += 0.1;
  size_t ok = 0;
  for (auto _ : state) {
    const auto r = twinsert::planning::planLinearMove(kin, q_grasp, retreat, limits, &world, "left");
    ok += r.success;
  }
  state.counters["success_rate"] = static_cast<double>(ok) / static_cast<double>(state.iterations());
}
BENCHMARK(BM_LinearMove_Retreat100mm)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
