// A manifold job's mating-part problem on the real cell, for the tests of the planner's pieces
// (regrasp graph, edge realizer): the analysed parts, one JobPlanner, and the problem plan()
// would solve first for table seed `seed` with the right arm holding the mating part.
#pragma once

#include <chrono>
#include <memory>
#include <string>

#include "job_planner.hpp"
#include "part_problems.hpp"
#include "twinsert/core/cell.hpp"
#include "twinsert/core/part_model.hpp"
#include "twinsert/planning/assembly_planner.hpp"

namespace twinsert::planning::detail::testing {

struct PartProblemFixture {
  explicit PartProblemFixture(std::uint64_t seed, const std::string& assembly_name = "manifold")
      : cell(core::loadCell(TWINSERT_ASSETS_DIR "/cells/dual_ur3.json")),
        assembly(core::loadAssembly(std::string(TWINSERT_ASSETS_DIR "/parts/") + assembly_name)),
        planner(cell, assembly),
        impl(cell, assembly, GraspCache()) {
    options.seed = seed;
    poses = sampleTablePoses(planner, cell, seed);
    jp = std::make_unique<JobPlanner>(impl, options, Clock::now() + std::chrono::seconds(120), stats);
    frames = attemptFrames(impl, planner.defaultAssemblyGoal("right", 0), 1, options.staging_offset_m);
    rest = {impl.home[0], impl.home[1]};
    problem = matingProblem(*jp, frames, poses.T_world_mating, poses.T_world_assembly, rest, true, 0, data);
  }

  core::CellDescription cell;
  core::AssemblyModel assembly;
  AssemblyPlanner planner;  // for sampleTablePoses and the default goal
  AssemblyPlanner::Impl impl;
  AssemblyPlannerOptions options;
  PlanningStats stats;
  TablePoses poses;
  std::unique_ptr<JobPlanner> jp;
  AttemptFrames frames;
  ArmRest rest{};
  PartData data;
  PartProblem problem;
};

}  // namespace twinsert::planning::detail::testing
