// twinsert-plan --assembly NAME [--seed S] [--trials N] [--json OUT] [--no-perpendicular]
//               [--time-budget S] [--execute]
// Plans the assembly job from seeded random stable table poses of both parts and prints a summary
// per seed (and the plan as JSON with --json, for the first seed). With --execute each plan runs on
// the twin (parts dropped at those poses, plan from their true poses, then compliant insertion).
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <string>

#include "twinsert/core/cell.hpp"
#include "twinsert/core/part_model.hpp"
#include "twinsert/planning/assembly_planner.hpp"
#include "twinsert/tools/assembly_run.hpp"

using namespace twinsert;

int main(int argc, char** argv) {
  std::string assembly = "manifold", json_out;
  std::uint64_t seed = 1;
  int trials = 1;
  bool execute = false;
  planning::AssemblyPlannerOptions options;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::cerr << "twinsert-plan: " << a << " needs a value\n";
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--assembly")
      assembly = next();
    else if (a == "--seed")
      seed = std::stoull(next());
    else if (a == "--trials")
      trials = std::stoi(next());
    else if (a == "--json")
      json_out = next();
    else if (a == "--no-perpendicular")
      options.perpendicular_handover = planning::AssemblyPlannerOptions::Perpendicular::Off;
    else if (a == "--time-budget")
      options.time_budget_s = std::stod(next());
    else if (a == "--execute")
      execute = true;
    else {
      std::cerr << "twinsert-plan: unknown argument " << a << "\n";
      return 2;
    }
  }
  const core::CellDescription cell = core::loadCell(std::string(TWINSERT_ASSETS_DIR) + "/cells/dual_ur3.json");
  const core::AssemblyModel model = core::loadAssembly(std::string(TWINSERT_ASSETS_DIR) + "/parts/" + assembly);
  planning::AssemblyPlanner planner(cell, model);
  int ok = 0;
  for (int k = 0; k < trials; ++k) {
    const std::uint64_t s = seed + static_cast<std::uint64_t>(k);
    options.seed = s;
    tools::AssemblyRunResult run;
    planning::AssemblyPlanResult r;
    if (execute) {
      tools::AssemblyRunOptions ro;
      ro.seed = s;
      ro.planner = options;
      run = tools::runAssemblyOnTwin(cell, model, planner, ro);
      r = run.plan;
    } else {
      const planning::TablePoses poses = planning::sampleTablePoses(planner, cell, s);
      planning::AssemblyPlanRequest req;
      req.T_world_mating_initial = poses.T_world_mating;
      req.T_world_assembly_initial = poses.T_world_assembly;
      r = planner.plan(req, options);
    }
    const auto& st = r.stats;
    std::cout << std::fixed << std::setprecision(3) << "seed " << s << ": " << (r.success ? "ok" : "FAILED")
              << " planning " << st.total_time_s << " s (graph " << st.graph_time_s << ", search " << st.search_time_s
              << ", motion " << st.motion_time_s << "; " << st.motions_planned << " motions, " << st.edges_deleted
              << " edges deleted, " << st.rebuilds << " rebuilds)";
    if (r.success) {
      ++ok;
      std::cout << " est. execution " << r.plan.estimatedDuration() << " s, handovers " << r.plan.handovers
                << " (best angle " << r.plan.best_handover_angle_rad * 180 / 3.14159265 << " deg), placements "
                << r.plan.placements << ", mating arm " << r.plan.mating_arm << "\n";
      if (!execute)
        std::cout << "    mating hand clearance at full insertion "
                  << tools::matingHandClearance(cell, model, r.plan) * 1000 << " mm\n";
      for (const auto& stg : r.plan.stages)
        std::cout << "    " << std::setw(24) << std::left << stg.name << std::right << stg.estimated_time_s << " s\n";
      if (execute) {
        std::cout << "    twin: " << (run.failure.empty() ? "assembled" : run.failure) << "\n    mating hand clearance "
                  << run.hand_clearance_m * 1000 << " mm (" << run.clearance_replans << " replans)\n    executed "
                  << run.execution.duration_s << " s simulated; at pre-assembly lateral "
                  << run.preassembly_lateral_error_m * 1000 << " mm, axial " << run.preassembly_axial_error_m * 1000
                  << " mm, angle " << run.preassembly_angle_error_rad * 180 / 3.14159265 << " deg; insertion "
                  << run.insertion.total_time_s << " s (linear " << run.insertion.phase_time_s[0] << ", spiral "
                  << run.insertion.phase_time_s[1] << ", impedance " << run.insertion.phase_time_s[2] << "), peak "
                  << run.insertion.peak_force_n << " N, short " << run.final_depth_short_m * 1000 << " mm, lateral "
                  << run.final_lateral_error_m * 1000 << " mm; wall " << run.wall_time_s << " s\n";
        if (!run.failure.empty()) --ok;
      }
      if (!json_out.empty() && k == 0) std::ofstream(json_out) << planning::toJson(r.plan).dump(1) << "\n";
    } else {
      std::cout << "\n    " << r.failure_reason << "\n";
    }
  }
  std::cout << ok << "/" << trials << " planned\n";
  return ok == trials ? 0 : 1;
}
