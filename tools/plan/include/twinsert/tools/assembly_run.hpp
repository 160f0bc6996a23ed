// The whole assembly job on the twin, end to end, without the server: both parts dropped at
// seeded random stable poses on the table, the plan made from their true poses (as a camera would
// report them), executed through the Cell interface, then the compliant insertion by the mating
// arm, and the ground truth checked. Shared by twinsert-plan --execute, its tests and the
// benchmark, so all of them measure the same job.
#pragma once

#include <cstdint>
#include <string>

#include "twinsert/compliance/insertion.hpp"
#include "twinsert/core/cell.hpp"
#include "twinsert/core/part_model.hpp"
#include "twinsert/planning/assembly_planner.hpp"
#include "twinsert/planning/plan_executor.hpp"
#include "twinsert/twin/twin_cell.hpp"

namespace twinsert::tools {

struct AssemblyRunOptions {
  std::uint64_t seed = 1;
  planning::AssemblyPlannerOptions planner;
  twin::TwinConfig twin;
  compliance::InsertionParameters insertion;
  bool insert = true;  // run the compliant phase after the plan
};

struct AssemblyRunResult {
  planning::AssemblyPlanResult plan;
  planning::ExecutionResult execution;
  compliance::InsertionResult insertion;
  bool executed = false;  // the plan ran to the insertion step
  bool inserted = false;  // ground truth: mating part within the assembly's tolerances
  // Ground truth at the pre-assembly pose (before insertion): the mating part's error relative to
  // the assembly part as held, along and across the insertion axis, and in angle.
  double preassembly_lateral_error_m = 0.0;
  double preassembly_axial_error_m = 0.0;
  double preassembly_angle_error_rad = 0.0;
  // After insertion.
  double final_depth_short_m = 0.0;
  double final_lateral_error_m = 0.0;
  double simulated_time_s = 0.0;
  double wall_time_s = 0.0;
  std::string failure;  // empty on full success
};

AssemblyRunResult runAssemblyOnTwin(const core::CellDescription& cell, const core::AssemblyModel& assembly,
                                    const planning::AssemblyPlanner& planner, const AssemblyRunOptions& options);

}  // namespace twinsert::tools
