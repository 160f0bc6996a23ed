// Internal to the assembly planner: which of a part's analysed grasps and stable placements
// the regrasp graphs use.
#pragma once

#include <vector>

#include "twinsert/core/part_model.hpp"
#include "twinsert/planning/grasps.hpp"
#include "twinsert/planning/gripper_model.hpp"
#include "twinsert/planning/placements.hpp"

namespace twinsert::planning::detail {

// The grasp a person would use for insertion: along the insertion axis, across the body's
// narrower side, the fingertips behind the mating face (variants in the source).
std::vector<Grasp> axialGrasps(const core::PartModel& part, const GripperModel& gripper);
// For a reorientation: variants of grasps `from` backed off along the approach by 4 and 8 mm that
// still hold the part.
std::vector<Grasp> shallowGrasps(const core::PartModel& part, const GripperModel& gripper,
                                 const std::vector<Grasp>& grasps, const std::vector<int>& from);
// Greedy diverse subset of `candidates` (best first), at most `count`.
std::vector<int> diverseGrasps(const std::vector<Grasp>& grasps, const std::vector<int>& candidates, int count);
// The most stable placements (at most `count`) on which some grasp is usable.
std::vector<int> usefulPlacements(const std::vector<StablePlacement>& placements, int count);
// The graph's grasps: diverse over all, over those usable at the initial pose, those reaching the
// goal and those usable in each placement used; sorted, unique.
std::vector<int> graphGrasps(const std::vector<Grasp>& grasps, const std::vector<StablePlacement>& placements,
                             const std::vector<int>& usable_initial, const std::vector<int>& reach_goal, int count,
                             int max_placements);
// `grasps` with `axial` added; sorted, unique.
std::vector<int> withAxial(std::vector<int> grasps, const std::vector<int>& axial);

}  // namespace twinsert::planning::detail
