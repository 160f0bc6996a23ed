#include "part_problems.hpp"

#include <algorithm>
#include <iterator>

#include "grasp_selection.hpp"

namespace twinsert::planning::detail {

using core::Pose;

AttemptFrames attemptFrames(const AssemblyPlanner::Impl& I, const Pose& T_goal, int mating_arm,
                            double staging_offset_m) {
  AttemptFrames f;
  f.mating_arm = mating_arm;
  f.T_goal = T_goal;
  f.T_pre = T_goal * I.assembly.preAssemblyPose();
  f.T_staging = T_goal * I.assembly.preAssemblyPose(I.assembly.pre_assembly_offset + staging_offset_m);
  f.T_assembled = T_goal * I.assembly.T_assembly_mating;
  return f;
}

namespace {

std::vector<int> clearOfTable(const AssemblyPlanner::Impl& I, const PartData& D, const Pose& T_world_part) {
  return graspsClearOfTable(I.cell.table.T_world_top.inverse() * T_world_part, D.grasps, I.gripper, 0.002);
}

// `part` with the graph's grasps for a part lying at T_world_initial that `arm` ends holding at
// T_world_goal.
PartData withGraphGrasps(const JobPlanner& jp, const PartData& part, const Pose& T_world_initial,
                         const Pose& T_world_goal, int arm) {
  const AssemblyPlannerOptions& o = jp.options();
  PartData data = part;
  data.graph_grasps = graphGrasps(data.grasps, data.placements, clearOfTable(jp.impl(), data, T_world_initial),
                                  jp.reachingGrasps(data, T_world_goal, arm), o.graph_grasps, o.max_placements);
  return data;
}

}  // namespace

PartProblem matingProblem(const JobPlanner& jp, const AttemptFrames& f, const Pose& T_world_mating_initial,
                          const Pose& T_world_assembly, const ArmRest& rest, bool perpendicular, std::uint64_t salt,
                          PartData& data) {
  const AssemblyPlanner::Impl& I = jp.impl();
  data = withGraphGrasps(jp, I.mating, T_world_mating_initial, f.T_staging, f.mating_arm);
  data.graph_grasps = withAxial(std::move(data.graph_grasps), data.axial_grasps);
  PartProblem M;
  M.mating = true;
  M.part_name = I.assembly.mating.name;
  M.data = &data;
  M.arms = {0, 1};
  M.goal_arms = {f.mating_arm};
  M.handover = true;
  M.require_perpendicular = perpendicular;
  M.salt = salt;
  M.rest = rest;
  M.T_world_initial = T_world_mating_initial;
  M.T_world_goal = f.T_staging;
  M.T_world_preassembly = f.T_pre;
  M.T_world_assembled = f.T_assembled;
  M.T_world_other_part = T_world_assembly;
  M.other_radius = I.assembly_part.radius;
  return M;
}

PartProblem assemblyProblem(const JobPlanner& jp, const AttemptFrames& f, const Pose& T_world_assembly,
                            const ArmRest& rest, const Node& mating_goal, std::uint64_t salt, PartData& data) {
  const AssemblyPlanner::Impl& I = jp.impl();
  const AssemblyPlannerOptions& o = jp.options();
  const int assembly_arm = 1 - f.mating_arm;
  data = withGraphGrasps(jp, I.assembly_part, T_world_assembly, f.T_goal, assembly_arm);
  PartProblem A;
  A.mating = false;
  A.part_name = I.assembly.assembly.name;
  A.data = &data;
  A.arms = {assembly_arm};
  A.goal_arms = {assembly_arm};
  A.handover = o.assembly_part_handover;
  A.require_perpendicular = false;
  A.salt = salt;
  A.rest = rest;
  A.T_world_initial = T_world_assembly;
  A.T_world_goal = f.T_goal;
  A.other_arm = f.mating_arm;
  A.other_grasp = mating_goal.grasp;
  A.other_goal = &mating_goal;
  return A;
}

PartProblem reorientationProblem(const JobPlanner& jp, int placement, const Pose& T_world_assembly_initial,
                                 const Pose& T_world_mating_initial, const std::vector<int>& clear_initial,
                                 const ArmRest& rest, std::uint64_t salt, PartData& data) {
  const AssemblyPlanner::Impl& I = jp.impl();
  const AssemblyPlannerOptions& o = jp.options();
  // Every grasp usable at either end (few on a small block: the handover needs the shallowest,
  // which a diverse subset drops), and their shallow variants (this problem's only).
  data = I.assembly_part;
  std::vector<int> ends = data.placements[static_cast<size_t>(placement)].usable_grasps;
  data.graph_grasps = graphGrasps(data.grasps, data.placements, clear_initial, ends, o.graph_grasps, o.max_placements);
  ends.insert(ends.end(), clear_initial.begin(), clear_initial.end());
  for (const Grasp& g : shallowGrasps(I.assembly.assembly, I.gripper, I.assembly_part.grasps, ends)) {
    data.grasps.push_back(g);
    ends.push_back(static_cast<int>(data.grasps.size()) - 1);
  }
  data.graph_grasps = withAxial(std::move(data.graph_grasps), ends);
  PartProblem R;
  R.mating = false;
  R.part_name = I.assembly.assembly.name;
  R.data = &data;
  R.arms = R.goal_arms = {0, 1};
  R.handover = true;  // the other hand takes it in the air from a side the table blocked
  R.rest = rest;
  R.T_world_initial = T_world_assembly_initial;
  R.T_world_other_part = T_world_mating_initial;
  R.other_radius = I.mating.radius;
  R.goal_placement = placement;
  R.salt = salt;
  return R;
}

std::vector<int> reorientationCandidates(const AssemblyPlanner::Impl& I, const Pose& T_world_assembly_initial,
                                         const std::vector<std::vector<int>>& reaching) {
  const PartData& D = I.assembly_part;
  const Eigen::Vector3d up = I.cell.table.T_world_top.linear().col(2);
  const Eigen::Vector3d up_initial = T_world_assembly_initial.linear().transpose() * up;
  std::vector<std::pair<size_t, int>> candidates;  // (overlap, placement)
  for (int pl = 0; pl < static_cast<int>(D.placements.size()); ++pl) {
    const StablePlacement& sp = D.placements[static_cast<size_t>(pl)];
    if ((sp.T_table_part.linear().transpose() * Eigen::Vector3d::UnitZ()).dot(up_initial) > std::cos(0.2))
      continue;  // the face it lies on already
    std::vector<int> usable = sp.usable_grasps;
    std::sort(usable.begin(), usable.end());
    size_t overlap = 0;
    for (const std::vector<int>& r : reaching) {
      std::vector<int> common;
      std::set_intersection(usable.begin(), usable.end(), r.begin(), r.end(), std::back_inserter(common));
      overlap = std::max(overlap, common.size());
    }
    if (overlap > 0) candidates.push_back({overlap, pl});
  }
  std::stable_sort(candidates.begin(), candidates.end(),
                   [](const auto& a, const auto& b) { return a.first > b.first; });
  std::vector<int> out;
  out.reserve(candidates.size());
  for (const auto& [overlap, pl] : candidates) out.push_back(pl);
  return out;
}

}  // namespace twinsert::planning::detail
