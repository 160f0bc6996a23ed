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
  // The mating hand must clear the assembly part by this much at full insertion (see
  // matingHandClearance); a plan with less is replanned (other planner seeds, then the other
  // mating arm), up to clearance_replans times. The planner itself only rejects overlap, so a
  // hand whose fingers reach past the mating face flush with the assembly part's sides passes it,
  // and on the twin those fingertips stop on the assembly part's edge half-way in. ≤ 0: no check.
  double min_hand_clearance_m = 0.001;
  int clearance_replans = 8;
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
  // Smallest distance between the mating arm (gripper, fingers, links) and the assembly part at
  // full insertion, in the planner's collision model (negative: overlap), and how many plans were
  // rejected for too little clearance before this one.
  double hand_clearance_m = 0.0;
  int clearance_replans = 0;
  double simulated_time_s = 0.0;
  double wall_time_s = 0.0;
  std::string failure;  // empty on full success
};

// The smallest distance between the mating arm (its gripper and fingers with the plan's goal jaw
// width, and its links) and the assembly part at its goal, with the mating arm at full insertion
// (the plan's pre-assembly configuration moved along the insertion axis by the approach distance
// plus the depth), up to `max_distance`; +max_distance when nothing is closer, -1 when the
// full-insertion pose has no IK solution near the pre-assembly configuration.
double matingHandClearance(const core::CellDescription& cell, const core::AssemblyModel& assembly,
                           const planning::Plan& plan, double max_distance = 0.01);

AssemblyRunResult runAssemblyOnTwin(const core::CellDescription& cell, const core::AssemblyModel& assembly,
                                    const planning::AssemblyPlanner& planner, const AssemblyRunOptions& options);

}  // namespace twinsert::tools
