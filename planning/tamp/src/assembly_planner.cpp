#include "twinsert/planning/assembly_planner.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "grasp_selection.hpp"
#include "job_planner.hpp"
#include "part_problems.hpp"
#include "twinsert/planning/collision_world.hpp"

namespace twinsert::planning {

using core::Joint6;
using core::Pose;
using detail::ArmRest;
using detail::assemblyProblem;
using detail::AttemptFrames;
using detail::attemptFrames;
using detail::axialGrasps;
using detail::Clock;
using detail::JobPlanner;
using detail::kArmCount;
using detail::kArmNames;
using detail::kPi;
using detail::matingProblem;
using detail::mix;
using detail::PartData;
using detail::PartFailure;
using detail::PartPlanOutcome;
using detail::reorientationCandidates;
using detail::reorientationProblem;
using detail::secondsSince;

void checkOptions(const AssemblyPlannerOptions& o) {
  auto fail = [](const std::string& what) { throw std::invalid_argument("assembly planner option " + what); };
  if (!(o.time_budget_s > 0.0) || !std::isfinite(o.time_budget_s)) fail("time_budget_s must be > 0");
  if (!(o.perpendicular_tolerance_rad >= 0.0 && o.perpendicular_tolerance_rad < kPi / 4))
    fail("perpendicular_tolerance_rad must lie in [0, pi/4)");
  if (!o.mating_arm.empty() && o.mating_arm != "left" && o.mating_arm != "right")
    fail("mating_arm must be \"left\", \"right\" or empty, not \"" + o.mating_arm + "\"");
  if (o.graph_grasps < 1 || o.graph_grasps > 600) fail("graph_grasps must lie in [1, 600]");
  if (o.handover_poses < 0 || o.handover_poses > 64) fail("handover_poses must lie in [0, 64]");
  if (o.placement_positions < 0 || o.placement_positions > 32) fail("placement_positions must lie in [0, 32]");
  if (o.max_placements < 0 || o.max_placements > 32) fail("max_placements must lie in [0, 32]");
  if (!(o.approach_distance_m >= 0.02 && o.approach_distance_m <= 0.2))
    fail("approach_distance_m must lie in [0.02, 0.2]");
  if (!(o.lift_distance_m >= 0.02 && o.lift_distance_m <= 0.2)) fail("lift_distance_m must lie in [0.02, 0.2]");
  if (!(o.staging_offset_m >= 0.0 && o.staging_offset_m <= 0.2)) fail("staging_offset_m must lie in [0, 0.2]");
  if (!(o.linear_speed_mps > 0.0 && o.linear_speed_mps <= 0.5)) fail("linear_speed_mps must lie in (0, 0.5]");
  if (!(o.linear_accel_mps2 > 0.0 && o.linear_accel_mps2 <= 5.0)) fail("linear_accel_mps2 must lie in (0, 5]");
  if (!(o.velocity_scale > 0.0 && o.velocity_scale <= 1.0)) fail("velocity_scale must lie in (0, 1]");
  if (!(o.acceleration_scale > 0.0 && o.acceleration_scale <= 1.0)) fail("acceleration_scale must lie in (0, 1]");
  if (!(o.max_acceleration > 0.0 && o.max_acceleration <= 20.0)) fail("max_acceleration must lie in (0, 20]");
  if (!(o.gripper_speed_mps >= 0.02 && o.gripper_speed_mps <= 0.15)) fail("gripper_speed_mps must lie in [0.02, 0.15]");
  if (!(o.gripper_force_n >= 20.0 && o.gripper_force_n <= 235.0)) fail("gripper_force_n must lie in [20, 235]");
  if (o.max_rebuilds < 0 || o.max_rebuilds > 100) fail("max_rebuilds must lie in [0, 100]");
  if (!(o.hand_clearance_m >= 0.0 && o.hand_clearance_m <= 0.01)) fail("hand_clearance_m must lie in [0, 0.01]");
  if (!(o.rrt.time_budget_s > 0.0)) fail("rrt.time_budget_s must be > 0");
  if (!(o.rrt.range_rad > 0.0)) fail("rrt.range_rad must be > 0");
  if (!(o.rrt.check_step_rad > 0.0 && o.rrt.check_step_rad <= 0.1)) fail("rrt.check_step_rad must lie in (0, 0.1]");
  if (!(o.rrt.clearance_m >= 0.0 && o.rrt.clearance_m <= 0.05)) fail("rrt.clearance_m must lie in [0, 0.05]");
}
AssemblyPlanner::Impl::Impl(const core::CellDescription& c, const core::AssemblyModel& a, const GraspCache& cache)
    : cell(c),
      assembly(a),
      gripper(GripperModel::fromRobotModel(*c.arm(kArmNames[0]).model)),
      kinematics{kin(c, kArmNames[0]), kin(c, kArmNames[1])},
      base_world(c) {
  const auto t0 = Clock::now();
  for (int i = 0; i < kArmCount; ++i) home[static_cast<size_t>(i)] = cell.arm(kArmNames[i]).home_q;
  auto analyse = [&](const core::PartModel& part, PartData& out) {
    out.model = &part;
    AntipodalGraspParams params;
    params.center_of_mass = part.mass.center_of_mass;
    out.grasps = cache.graspsFor(part.mesh, gripper, params);
    if (out.grasps.empty()) throw std::invalid_argument("assembly planner: part " + part.name + " has no grasps");
    PlacementParams pp;
    pp.center_of_mass = part.mass.center_of_mass;
    out.placements = stablePlacements(part.mesh, out.grasps, gripper, pp);
    for (const auto& v : part.mesh.vertices) out.radius = std::max(out.radius, v.norm());
  };
  analyse(assembly.mating, mating);
  // The grasp a person would use for insertion: along the insertion axis, across the body's
  // narrower side, fingertips 1 mm behind the mating face, so the hand stays clear of the
  // counterpart at full depth. Small connectors (USB, RJ45) often have no sampled grasp that does.
  if (const std::vector<Grasp> axial = axialGrasps(assembly.mating, gripper); !axial.empty()) {
    for (const Grasp& g : axial) {
      mating.grasps.push_back(g);
      mating.axial_grasps.push_back(static_cast<int>(mating.grasps.size()) - 1);
    }
    PlacementParams pp;
    pp.center_of_mass = assembly.mating.mass.center_of_mass;
    mating.placements = stablePlacements(assembly.mating.mesh, mating.grasps, gripper, pp);
  }
  analyse(assembly.assembly, assembly_part);
  grasp_analysis_s = secondsSince(t0);
}

AssemblyPlanner::AssemblyPlanner(const core::CellDescription& cell, const core::AssemblyModel& assembly,
                                 const GraspCache& cache)
    : impl_(std::make_unique<Impl>(cell, assembly, cache)) {}
AssemblyPlanner::~AssemblyPlanner() = default;

const core::AssemblyModel& AssemblyPlanner::assembly() const { return impl_->assembly; }
const std::vector<StablePlacement>& AssemblyPlanner::placements(bool mating) const {
  return mating ? impl_->mating.placements : impl_->assembly_part.placements;
}
const std::vector<Grasp>& AssemblyPlanner::grasps(bool mating) const {
  return mating ? impl_->mating.grasps : impl_->assembly_part.grasps;
}

Pose AssemblyPlanner::defaultAssemblyGoal(const std::string& mating_arm, int turn) const {
  // The parts meet between the hands in front of the torso, the insertion horizontal from the
  // mating hand's side towards the assembly hand's: each hand then grasps its part from its own side
  // and neither reaches over the other. `turn` rotates the goal by quarter turns about the
  // insertion axis (the fit does not care; reachability does).
  const Eigen::Vector3d v = impl_->assembly.insertion_direction.normalized();
  const Eigen::Vector3d v_world(0.0, mating_arm == "left" ? -1.0 : 1.0, 0.0);
  Pose T = Pose::Identity();
  T.linear() = Eigen::AngleAxisd(turn * kPi / 2, v_world).toRotationMatrix() *
               Eigen::Quaterniond::FromTwoVectors(v, v_world).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.36, 0.0, 1.20);
  return T;
}
namespace {

// One plan() call: its attempts (arm assignment, goal turn, handover constraint), the
// reorientation of the assembly part when no attempt finds a way for it, and the result.
class JobPlanning {
 public:
  JobPlanning(const AssemblyPlanner& planner, const AssemblyPlanner::Impl& I, const AssemblyPlanRequest& request,
              const AssemblyPlannerOptions& options, Clock::time_point deadline)
      : planner_(planner),
        I_(I),
        request_(request),
        options_(options),
        deadline_(deadline),
        start_{request.q_left_start.value_or(I.home[0]), request.q_right_start.value_or(I.home[1])} {}

  enum class Outcome { Planned, AssemblyPartFailed, Failed };

  // The job from the assembly part at T_world_assembly, both hands free at their start: every
  // attempt in turn until one plans (result.plan, all but its stages) or the budget is spent
  // (`failures` says why). AssemblyPartFailed: some attempt found no way for the assembly part,
  // which a reorientation may give it.
  Outcome planFrom(const Pose& T_world_assembly, std::string& failures);
  // Reorientation (see the header): both hands free, the part handed over in the air (or
  // regrasped on the table) and left resting on another face, then the job again from there.
  // True when that planned; else `failures` says why.
  bool reorient(std::string& failures);

  bool cancelled() const { return options_.cancel != nullptr && options_.cancel->load(); }
  bool timeLeft() const { return Clock::now() < deadline_ && !cancelled(); }
  Plan& plan() { return plan_; }
  const PlanningStats& stats() const { return stats_; }
  // The kind of the first part failure met (None: none yet); PartOutOfReach once a part was found
  // out of reach where it lies.
  PlanFailure failure() const { return failure_; }

 private:
  struct Attempt {
    int mating_arm, turn;
    bool perpendicular;
  };
  Pose goalFor(int mating_arm, int turn) const {
    return request_.T_world_assembly_goal.value_or(planner_.defaultAssemblyGoal(kArmNames[mating_arm], turn));
  }
  int goalTurns() const { return request_.T_world_assembly_goal ? 1 : 4; }
  std::vector<Attempt> attempts(const Pose& T_world_assembly) const;
  std::string attemptName(const Attempt& a) const;
  // The plan from the two parts' outcomes: mating part, assembly part, descent and insertion.
  void compose(const AttemptFrames& f, bool perpendicular, PartPlanOutcome& mo, PartPlanOutcome& ao,
               const JobPlanner& jp, const std::string& failures);

  const AssemblyPlanner& planner_;
  const AssemblyPlanner::Impl& I_;
  const AssemblyPlanRequest& request_;
  const AssemblyPlannerOptions& options_;
  Clock::time_point deadline_;
  ArmRest start_;
  PlanningStats stats_;
  // Records the first failure's kind; a part out of reach where it lies overrides any other.
  void noteFailure(PartFailure f);

  std::uint64_t attempt_index_ = 0;  // salts the sampled poses; runs on across planFrom calls
  Plan plan_;
  PlanFailure failure_ = PlanFailure::None;
};

void JobPlanning::noteFailure(PartFailure f) {
  PlanFailure kind = PlanFailure::None;
  switch (f) {
    case PartFailure::None:
      return;
    case PartFailure::InitialPoseUnreachable:
      failure_ = PlanFailure::PartOutOfReach;
      return;
    case PartFailure::GoalUnreachable:
      kind = PlanFailure::GoalOutOfReach;
      break;
    case PartFailure::NoGraspSequence:
      kind = PlanFailure::NoGraspSequence;
      break;
    case PartFailure::OutOfTime:
      kind = PlanFailure::OutOfTime;
      break;
  }
  if (failure_ == PlanFailure::None) failure_ = kind;
}

std::vector<JobPlanning::Attempt> JobPlanning::attempts(const Pose& T_world_assembly) const {
  using Perp = AssemblyPlannerOptions::Perpendicular;
  // The arm whose side of the table the assembly part lies on carries it (it has to reach it).
  std::vector<int> order;
  if (options_.mating_arm.empty()) {
    const bool assembly_on_left = T_world_assembly.translation().y() > 0.0;
    order = assembly_on_left ? std::vector<int>{1, 0} : std::vector<int>{0, 1};
  } else {
    order = {options_.mating_arm == "left" ? 0 : 1};
  }
  std::vector<Attempt> out;
  for (bool perp : {true, false}) {
    if (perp && options_.perpendicular_handover == Perp::Off) continue;
    if (!perp && options_.perpendicular_handover == Perp::Required) continue;
    for (int turn = 0; turn < goalTurns(); ++turn)
      for (int arm : order) out.push_back({arm, turn, perp});
  }
  return out;
}

std::string JobPlanning::attemptName(const Attempt& a) const {
  return "with the " + std::string(kArmNames[a.mating_arm]) + " arm holding the mating part" +
         (request_.T_world_assembly_goal ? "" : " and goal turn " + std::to_string(a.turn)) +
         (a.perpendicular ? "" : " without a perpendicular handover");
}

JobPlanning::Outcome JobPlanning::planFrom(const Pose& T_world_assembly, std::string& failures) {
  std::array<bool, kArmCount> assembly_blocked{false, false};  // the assembly part is out of this arm's reach
  bool assembly_failed = false;
  for (const Attempt& attempt : attempts(T_world_assembly)) {
    const std::uint64_t salt = attempt_index_++;
    if (cancelled()) break;
    JobPlanner jp(I_, options_, deadline_, stats_);
    const AttemptFrames f =
        attemptFrames(I_, goalFor(attempt.mating_arm, attempt.turn), attempt.mating_arm, options_.staging_offset_m);
    const int assembly_arm = 1 - attempt.mating_arm;
    if (assembly_blocked[static_cast<size_t>(assembly_arm)]) continue;  // reason given once already
    PartData mating_data;
    PartPlanOutcome mo = jp.solvePart(matingProblem(jp, f, request_.T_world_mating_initial, T_world_assembly, start_,
                                                    attempt.perpendicular, salt, mating_data));
    if (!mo.success) {
      noteFailure(mo.failure);
      if (mo.failure == PartFailure::InitialPoseUnreachable) {
        // Both arms were tried at a pose no attempt changes: stop here with that reason.
        failures = mo.failure_reason;
        return Outcome::Failed;
      }
      failures += std::string(failures.empty() ? "" : "; ") + attemptName(attempt) + ": " + mo.failure_reason;
      if (!jp.timeLeft()) break;
      continue;
    }
    PartData assembly_data;
    PartPlanOutcome ao = jp.solvePart(assemblyProblem(jp, f, T_world_assembly, start_, mo.goal, salt, assembly_data));
    if (!ao.success) {
      assembly_failed = true;
      if (ao.failure == PartFailure::InitialPoseUnreachable) {
        // Out of this hand's reach where it lies; the other hand may take it in another attempt.
        assembly_blocked[static_cast<size_t>(assembly_arm)] = true;
        if (assembly_blocked[0] && assembly_blocked[1]) {
          // Out of both hands' reach: a reorientation cannot start either.
          noteFailure(ao.failure);
          failures = ao.failure_reason + " (with either arm)";
          return Outcome::Failed;
        }
      } else {
        noteFailure(ao.failure);
      }
      failures += std::string(failures.empty() ? "" : "; ") + attemptName(attempt) + ": " + ao.failure_reason;
      if (!jp.timeLeft()) break;
      continue;
    }
    compose(f, attempt.perpendicular, mo, ao, jp, failures);
    return Outcome::Planned;
  }
  return assembly_failed ? Outcome::AssemblyPartFailed : Outcome::Failed;
}

void JobPlanning::compose(const AttemptFrames& f, bool perpendicular, PartPlanOutcome& mo, PartPlanOutcome& ao,
                          const JobPlanner& jp, const std::string& failures) {
  Plan& plan = plan_;
  plan.assembly = I_.assembly.name;
  plan.mating_part = I_.assembly.mating.name;
  plan.assembly_part = I_.assembly.assembly.name;
  plan.mating_arm = kArmNames[f.mating_arm];
  plan.assembly_arm = kArmNames[1 - f.mating_arm];
  plan.T_world_assembly_goal = f.T_goal;
  plan.T_world_mating_preassembly = f.T_pre;
  plan.insertion_direction_world = (f.T_goal.linear() * I_.assembly.insertion_direction).normalized();
  plan.approach_distance_m = I_.assembly.pre_assembly_offset - I_.assembly.insertion_depth;
  plan.insertion_depth_m = I_.assembly.insertion_depth;
  plan.depth_tolerance_m =
      I_.assembly.mating.success_tolerance.axial > 0.0 ? I_.assembly.mating.success_tolerance.axial : 0.0005;
  plan.steps = std::move(mo.steps);
  for (auto& s : ao.steps) plan.steps.push_back(std::move(s));
  // The mating arm descends to pre-assembly beside the assembly hand.
  plan.steps.push_back(jp.linearStep(f.mating_arm, mo.goal.descent, plan.mating_part, "mating: descend",
                                     "down to the pre-assembly pose"));
  PlanStep ins;
  ins.kind = StepKind::Insertion;
  ins.arm = plan.mating_arm;
  ins.part = plan.mating_part;
  ins.stage = "insertion";
  ins.label = "compliant insertion";
  plan.steps.push_back(ins);
  plan.grasps = std::move(mo.grasps);
  for (auto& g : ao.grasps) plan.grasps.push_back(std::move(g));
  plan.handovers = mo.handovers + ao.handovers;
  plan.placements = mo.placements + ao.placements;
  plan.best_handover_angle_rad = mo.best_handover_angle;
  plan.perpendicular_handover = mo.best_handover_angle >= kPi / 2 - options_.perpendicular_tolerance_rad - 1e-9;
  if (!perpendicular && options_.perpendicular_handover == AssemblyPlannerOptions::Perpendicular::Preferred)
    plan.warnings.push_back("no grasp sequence with a perpendicular handover of " + plan.mating_part + " was found (" +
                            failures + "); planned without that constraint");
}

bool JobPlanning::reorient(std::string& failures) {
  const PartData& D = I_.assembly_part;
  const std::string& part = I_.assembly.assembly.name;
  JobPlanner jr(I_, options_, deadline_, stats_);
  // The grasps with which the assembly arm reaches the goal, per arm assignment and goal turn.
  std::vector<std::vector<int>> reaching;
  for (int mating_arm = 0; mating_arm < kArmCount; ++mating_arm) {
    if (!options_.mating_arm.empty() && options_.mating_arm != kArmNames[mating_arm]) continue;
    for (int turn = 0; turn < goalTurns(); ++turn)
      reaching.push_back(jr.reachingGrasps(D, goalFor(mating_arm, turn), 1 - mating_arm));
  }
  std::string reasons;
  auto reason = [&](const std::string& why) {
    if (!reasons.empty()) reasons += "; ";
    reasons += why;
  };
  const std::vector<int> clear_initial = graspsClearOfTable(
      I_.cell.table.T_world_top.inverse() * request_.T_world_assembly_initial, D.grasps, I_.gripper, 0.002);
  std::uint64_t k = 0;
  for (const int pl : reorientationCandidates(I_, request_.T_world_assembly_initial, reaching)) {
    if (!jr.timeLeft()) {
      reason("time budget spent");
      break;
    }
    PartData data;
    const std::uint64_t salt = (std::uint64_t{1} << 32) + k++;  // apart from the attempts' salts
    PartPlanOutcome ro = jr.solvePart(reorientationProblem(
        jr, pl, request_.T_world_assembly_initial, request_.T_world_mating_initial, clear_initial, start_, salt, data));
    std::string into = "into stable placement " + std::to_string(pl);
    if (!ro.success) {
      reason(into + ": " + ro.failure_reason);
      if (ro.failure == PartFailure::InitialPoseUnreachable) break;  // no hand takes it where it lies
      continue;
    }
    std::string after;
    if (planFrom(ro.T_world_goal_reached, after) == Outcome::Planned) {
      for (auto& s : plan_.steps) ro.steps.push_back(std::move(s));
      plan_.steps = std::move(ro.steps);
      for (auto& g : plan_.grasps) ro.grasps.push_back(std::move(g));
      plan_.grasps = std::move(ro.grasps);
      plan_.handovers += ro.handovers;
      plan_.placements += ro.placements + 1;  // set down in its new placement and picked up again
      return true;
    }
    // The first attempt's reason stands for the rest (they are many and alike).
    const size_t cut = after.find("; ");
    into += ", then " + after.substr(0, cut);
    if (cut != std::string::npos) into += " (and other attempts)";
    reason(into);
  }
  failures +=
      "; even after reorienting " + part + ": " +
      (reasons.empty() ? "no stable placement on another face has a table-clear grasp that reaches the goal" : reasons);
  return false;
}

}  // namespace

std::string_view planFailureName(PlanFailure failure) {
  switch (failure) {
    case PlanFailure::None:
      return "none";
    case PlanFailure::Cancelled:
      return "cancelled";
    case PlanFailure::OutOfTime:
      return "out_of_time";
    case PlanFailure::PartOutOfReach:
      return "part_out_of_reach";
    case PlanFailure::GoalOutOfReach:
      return "goal_out_of_reach";
    case PlanFailure::NoGraspSequence:
      return "no_grasp_sequence";
  }
  return "unknown";
}

AssemblyPlanResult AssemblyPlanner::plan(const AssemblyPlanRequest& request,
                                         const AssemblyPlannerOptions& options) const {
  checkOptions(options);
  const auto t0 = Clock::now();
  const auto deadline =
      t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(options.time_budget_s));
  JobPlanning job(*this, *impl_, request, options, deadline);
  std::string failures;
  const JobPlanning::Outcome outcome = job.planFrom(request.T_world_assembly_initial, failures);
  AssemblyPlanResult result;
  result.success = outcome == JobPlanning::Outcome::Planned;
  if (outcome == JobPlanning::Outcome::AssemblyPartFailed && job.timeLeft()) result.success = job.reorient(failures);
  if (result.success) {
    result.plan = std::move(job.plan());
    Plan& plan = result.plan;
    for (const PlanStep& s : plan.steps) {
      if (plan.stages.empty() || plan.stages.back().name != s.stage) plan.stages.push_back({s.stage, 0.0, 0});
      plan.stages.back().estimated_time_s += s.duration_s;
      ++plan.stages.back().steps;
    }
  } else {
    result.failure_reason = job.cancelled()    ? "planning cancelled"
                            : failures.empty() ? "time budget spent before planning started"
                                               : failures;
    if (job.cancelled())
      result.failure = PlanFailure::Cancelled;
    else if (failures.empty() || (!job.timeLeft() && job.failure() != PlanFailure::PartOutOfReach))
      result.failure = PlanFailure::OutOfTime;
    else
      result.failure = job.failure() == PlanFailure::None ? PlanFailure::NoGraspSequence : job.failure();
  }
  result.stats = job.stats();
  result.stats.grasp_analysis_time_s = impl_->grasp_analysis_s;
  result.stats.total_time_s = secondsSince(t0);
  return result;
}

TablePoses sampleTablePoses(const AssemblyPlanner& planner, const core::CellDescription& cell, std::uint64_t seed) {
  std::mt19937_64 rng(mix(seed ^ 0x7ab1e));
  const core::AssemblyModel& A = planner.assembly();
  std::uniform_real_distribution<double> ux(0.22, 0.38), uy(0.08, 0.24), uyaw(-kPi, kPi);
  const GripperModel gripper = GripperModel::fromRobotModel(*cell.arm("left").model);
  std::array<core::ArmKinematics, kArmCount> kin{cell.arm("left").kinematics(), cell.arm("right").kinematics()};
  auto radius = [](const core::PartModel& p) {
    double r = 0.0;
    for (const auto& v : p.mesh.vertices) r = std::max(r, v.norm());
    return r;
  };
  const double r_m = radius(A.mating), r_a = radius(A.assembly);
  // A pose is kept when some arm reaches some usable grasp there (top-down reach varies with yaw).
  auto reachable = [&](const Pose& T_world_part, bool mating) {
    const auto& grasps = planner.grasps(mating);
    const Pose T_table_part = cell.table.T_world_top.inverse() * T_world_part;
    for (int gi : graspsClearOfTable(T_table_part, grasps, gripper, 0.002)) {
      for (int a = 0; a < kArmCount; ++a) {
        if (!kin[static_cast<size_t>(a)]
                 .solveTcp(T_world_part * grasps[static_cast<size_t>(gi)].T_part_tcp,
                           cell.arms[static_cast<size_t>(a)].home_q)
                 .empty())
          return true;
      }
    }
    return false;
  };
  TablePoses out;
  const double side = rng() & 1 ? 1.0 : -1.0;  // mating part on this side, the assembly part on the other
  for (int which = 0; which < 2; ++which) {
    const bool mating = which == 0;
    const auto& places = planner.placements(mating);
    if (places.empty()) throw std::invalid_argument("sampleTablePoses: a part has no stable placement");
    for (int attempt = 0;; ++attempt) {
      if (attempt > 1000)
        throw std::runtime_error("sampleTablePoses: no reachable table pose found for " +
                                 (mating ? A.mating.name : A.assembly.name));
      // The four most stable placements first; later ones (e.g. a tall part standing) when those
      // leave no reachable grasp.
      const int pl = static_cast<int>(rng() % std::min<size_t>(places.size(), attempt < 200 ? 4 : 32));
      Pose T_table = Pose::Identity();
      T_table.translation() = Eigen::Vector3d(ux(rng), (mating ? side : -side) * uy(rng), cell.table.topHeight());
      T_table.linear() = Eigen::AngleAxisd(uyaw(rng), Eigen::Vector3d::UnitZ()).toRotationMatrix();
      const Pose T = T_table * places[static_cast<size_t>(pl)].T_table_part;
      if (!mating && (T.translation().head<2>() - out.T_world_mating.translation().head<2>()).norm() < r_m + r_a + 0.03)
        continue;
      if (!reachable(T, mating)) continue;
      (mating ? out.T_world_mating : out.T_world_assembly) = T;
      (mating ? out.mating_placement : out.assembly_placement) = pl;
      break;
    }
  }
  return out;
}

}  // namespace twinsert::planning
