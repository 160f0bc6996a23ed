// Internal to the assembly planner: the part problems one job attempt solves. The mating part
// first (both arms, handovers, ends held at the staging pose above its pre-assembly pose), then
// the assembly part (the other arm alone, the mating arm waiting at staging), and, when the
// assembly part's table pose leads nowhere, its reorientation into another stable placement.
#pragma once

#include <array>
#include <cstdint>
#include <utility>
#include <vector>

#include "job_planner.hpp"

namespace twinsert::planning::detail {

// The frames of one attempt: the assembly part's goal and, below the staging pose, where the
// mating part meets it.
struct AttemptFrames {
  int mating_arm = 0;
  core::Pose T_goal = core::Pose::Identity();       // the assembly part held for insertion
  core::Pose T_pre = core::Pose::Identity();        // the mating part at pre-assembly
  core::Pose T_staging = core::Pose::Identity();    // the mating part waiting above it
  core::Pose T_assembled = core::Pose::Identity();  // the mating part fully in
};
AttemptFrames attemptFrames(const AssemblyPlanner::Impl& I, const core::Pose& T_goal, int mating_arm,
                            double staging_offset_m);

using ArmRest = std::array<core::Joint6, kArmCount>;

// Each fills `data` with the part's grasps for the graph; the problem points to it.
PartProblem matingProblem(const JobPlanner& jp, const AttemptFrames& f, const core::Pose& T_world_mating_initial,
                          const core::Pose& T_world_assembly, const ArmRest& rest, bool perpendicular,
                          std::uint64_t salt, PartData& data);
PartProblem assemblyProblem(const JobPlanner& jp, const AttemptFrames& f, const core::Pose& T_world_assembly,
                            const ArmRest& rest, const Node& mating_goal, std::uint64_t salt, PartData& data);
// Into stable placement `placement`, from the assembly part's initial pose; `clear_initial`: its
// grasps clear of the table there.
PartProblem reorientationProblem(const JobPlanner& jp, int placement, const core::Pose& T_world_assembly_initial,
                                 const core::Pose& T_world_mating_initial, const std::vector<int>& clear_initial,
                                 const ArmRest& rest, std::uint64_t salt, PartData& data);

// The stable placements of the assembly part worth a reorientation: on another face than the one
// it lies on, with a table-clear grasp that reaches one of the goals (`reaching`: the grasps that
// reach each goal); most such grasps first, ties in placement order.
std::vector<int> reorientationCandidates(const AssemblyPlanner::Impl& I, const core::Pose& T_world_assembly_initial,
                                         const std::vector<std::vector<int>>& reaching);

}  // namespace twinsert::planning::detail
