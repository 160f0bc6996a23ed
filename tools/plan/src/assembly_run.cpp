#include "twinsert/tools/assembly_run.hpp"

#include <chrono>

#include "twinsert/twin/part_spec.hpp"

namespace twinsert::tools {

namespace {
// Pose of the mating part relative to where it sits when assembled, in the assembly part's frame:
// axial (along the insertion direction; positive = short of full insertion), lateral, angle.
void relativeError(const core::AssemblyModel& A, const core::Pose& T_world_assembly, const core::Pose& T_world_mating,
                   double preassembly_offset, double& axial, double& lateral, double& angle) {
  const core::Pose T_rel = T_world_assembly.inverse() * T_world_mating;
  const core::Pose T_goal = A.preAssemblyPose(preassembly_offset);
  const Eigen::Vector3d d = T_rel.translation() - T_goal.translation();
  const Eigen::Vector3d v = A.insertion_direction.normalized();
  axial = -d.dot(v);
  lateral = (d - d.dot(v) * v).norm();
  angle = Eigen::AngleAxisd(T_goal.linear().transpose() * T_rel.linear()).angle();
}
}  // namespace

AssemblyRunResult runAssemblyOnTwin(const core::CellDescription& cell, const core::AssemblyModel& A,
                                    const planning::AssemblyPlanner& planner, const AssemblyRunOptions& options) {
  const auto wall0 = std::chrono::steady_clock::now();
  AssemblyRunResult out;
  twin::TwinConfig tc = options.twin;
  tc.seed = options.seed;
  twin::TwinCell twin(cell, tc);
  const planning::TablePoses poses = planning::sampleTablePoses(planner, cell, options.seed);
  const int mating = twin.addPart(twin::partSpecFromModel(A.mating, false), poses.T_world_mating, true);
  const int assembly = twin.addPart(twin::partSpecFromModel(A.assembly, false), poses.T_world_assembly, true);
  for (int i = 0; i < 25; ++i) twin.waitForNextCycle();  // let the parts settle on the table

  planning::AssemblyPlanRequest req;
  req.T_world_mating_initial = twin.truePartPose(mating);
  req.T_world_assembly_initial = twin.truePartPose(assembly);
  planning::AssemblyPlannerOptions po = options.planner;
  po.seed = options.seed;
  out.plan = planner.plan(req, po);
  auto finish = [&]() {
    out.simulated_time_s = twin.time();
    out.wall_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
    return out;
  };
  if (!out.plan.success) {
    out.failure = "planning: " + out.plan.failure_reason;
    return finish();
  }
  const planning::Plan& plan = out.plan.plan;
  planning::PlanExecutor exec(plan, twin);
  const double limit_s = twin.time() + plan.estimatedDuration() * 1.5 + 60.0;
  while (!exec.finished() && twin.time() < limit_s) {
    exec.step(twin);
    twin.waitForNextCycle();
  }
  out.execution = exec.result();
  if (!exec.finished()) {
    out.failure = "execution: did not finish in simulated time";
    return finish();
  }
  if (!out.execution.success) {
    out.failure = "execution: " + out.execution.failure_reason;
    return finish();
  }
  out.executed = out.execution.reached_insertion;
  relativeError(A, twin.truePartPose(assembly), twin.truePartPose(mating), A.pre_assembly_offset,
                out.preassembly_axial_error_m, out.preassembly_lateral_error_m, out.preassembly_angle_error_rad);
  if (!options.insert || !out.executed) return finish();

  const int arm = cell.armIndex(plan.mating_arm);
  const core::ArmDescription& desc = cell.arms[static_cast<size_t>(arm)];
  compliance::InsertionGoal goal;
  goal.insertion_direction_world = plan.insertion_direction_world;
  goal.approach_distance_m = plan.approach_distance_m;
  goal.insertion_depth_m = plan.insertion_depth_m;
  goal.depth_tolerance_m = plan.depth_tolerance_m;
  // Zero the wrist sensor with the part held and before contact, as on the real cell.
  core::ArmCommand zero;
  zero.zero_wrist_sensor = true;
  (void)twin.write(arm, zero);
  twin.waitForNextCycle();
  compliance::InsertionController ctl(desc.kinematics(), desc.T_flange_tcp.inverse() * desc.T_flange_sensor,
                                      options.insertion, goal, twin.controlPeriod());
  ctl.start(twin.read(arm));
  const double ins_limit = twin.time() + 120.0;
  while (!ctl.finished() && twin.time() < ins_limit) {
    const core::WriteResult w = twin.write(arm, ctl.step(twin.read(arm)));
    if (!w.ok()) break;
    twin.waitForNextCycle();
  }
  out.insertion = ctl.result();
  double axial = 0, lateral = 0, angle = 0;
  relativeError(A, twin.truePartPose(assembly), twin.truePartPose(mating), 0.0, axial, lateral, angle);
  out.final_depth_short_m = axial;
  out.final_lateral_error_m = lateral;
  const auto& tol = A.mating.success_tolerance;
  out.inserted = axial <= std::max(tol.axial, 5e-4) && lateral <= std::max(tol.lateral, 5e-4);
  if (!out.insertion.success)
    out.failure = "insertion: " + out.insertion.message;
  else if (!out.inserted)
    out.failure = "insertion: the controller reported success but the ground truth disagrees";
  return finish();
}

}  // namespace twinsert::tools
