#include "job_planner.hpp"

#include <algorithm>
#include <map>
#include <random>
#include <set>
#include <sstream>

#include "edge_realizer.hpp"
#include "grasp_sequence_search.hpp"
#include "regrasp_graph.hpp"

namespace twinsert::planning::detail {

using core::Joint6;
using core::Pose;

JobPlanner::JobPlanner(const AssemblyPlanner::Impl& impl, const AssemblyPlannerOptions& options,
                       Clock::time_point deadline, PlanningStats& stats)
    : impl_(impl), opt_(options), deadline_(deadline), stats_(stats), world_(impl.base_world.clone()) {
  for (int a = 0; a < kArmCount; ++a)
    limits_[static_cast<size_t>(a)] = armJointLimits(impl.cell.arm(kArmNames[a]), options.max_acceleration);
  world_.addPart(impl.assembly.mating.name, impl.assembly.mating.compound, Pose::Identity());
  world_.addPart(impl.assembly.assembly.name, impl.assembly.assembly.compound, Pose::Identity());
}

void JobPlanner::setJaw(int arm, double pad_width) {
  const double w =
      std::clamp(2.0 * impl_.gripper.fingerOpeningForJaw(pad_width), 0.0, impl_.cell.arm(kArmNames[arm]).jaw_max_width);
  world_.setJawWidth(kArmNames[arm], w);
}

void JobPlanner::allowHand(const std::string& part, int arm, bool allow) {
  for (const char* link : kGripperLinks) {
    const std::string obj = std::string(kArmNames[arm]) + "/" + link;
    if (allow)
      world_.allowCollision(part, obj);
    else
      world_.resetCollisionRule(part, obj);
  }
}

void JobPlanner::placeOtherPart(const PartProblem& P) {
  const std::string& other_part = P.mating ? impl_.assembly.assembly.name : impl_.assembly.mating.name;
  if (P.other_arm < 0) {
    if (world_.attachedArm(other_part)) world_.detachPart(other_part);
    world_.setPartPose(other_part, P.T_world_other_part);
    return;
  }
  setArm(P.other_arm, P.other_goal->q_grasp);
  const Grasp& og = impl_.mating.grasps[static_cast<size_t>(P.other_grasp)];
  setJaw(P.other_arm, og.jaw_width);
  world_.attachPart(other_part, kArmNames[P.other_arm], og.T_part_tcp.inverse());
}

void JobPlanner::restArms(const PartProblem& P) {
  for (int a = 0; a < kArmCount; ++a) {
    if (a == P.other_arm) continue;
    setArm(a, P.rest[static_cast<size_t>(a)]);
    setJaw(a, impl_.cell.arm(kArmNames[a]).jaw_max_width);
  }
}

void JobPlanner::setPartFree(const std::string& part, const Pose& T_world_part) {
  if (world_.attachedArm(part)) world_.detachPart(part);
  world_.setPartPose(part, T_world_part);
}

void JobPlanner::setPartHeld(const std::string& part, int arm, const Grasp& g) {
  world_.attachPart(part, kArmNames[arm], g.T_part_tcp.inverse());
}

void JobPlanner::holdPart(const std::string& part, int arm, const Joint6& q, const Grasp& g) {
  setArm(arm, q);
  setJaw(arm, g.jaw_width);
  setPartHeld(part, arm, g);
}

std::optional<Joint6> JobPlanner::freeIk(int arm, const Pose& T_world_tcp, const Joint6& seed, bool* reachable) {
  std::array<Joint6, core::UrKinematics::kMaxSolutions> sols;
  const int n = impl_.kinematics[static_cast<size_t>(arm)].solveTcp(T_world_tcp, seed, sols);
  if (reachable) *reachable = n > 0;
  for (int i = 0; i < n; ++i) {
    setArm(arm, sols[static_cast<size_t>(i)]);
    if (!world_.inCollision()) return sols[static_cast<size_t>(i)];
  }
  return std::nullopt;
}

std::optional<Joint6> JobPlanner::nearIk(int arm, const Pose& T_world_tcp, const Joint6& seed) {
  std::array<Joint6, core::UrKinematics::kMaxSolutions> sols;
  const int n = impl_.kinematics[static_cast<size_t>(arm)].solveTcp(T_world_tcp, seed, sols);
  if (n == 0) return std::nullopt;
  if ((sols[0] - seed).cwiseAbs().maxCoeff() > 1.0) return std::nullopt;
  setArm(arm, sols[0]);
  if (world_.inCollision()) return std::nullopt;
  return sols[0];
}

std::vector<int> JobPlanner::reachingGrasps(const PartData& D, const Pose& T_world_part, int arm) const {
  std::vector<int> out;
  std::array<Joint6, core::UrKinematics::kMaxSolutions> sols;
  for (int i = 0; i < static_cast<int>(D.grasps.size()); ++i) {
    if (impl_.kinematics[static_cast<size_t>(arm)].solveTcp(T_world_part * D.grasps[static_cast<size_t>(i)].T_part_tcp,
                                                            impl_.home[static_cast<size_t>(arm)], sols) > 0)
      out.push_back(i);
  }
  return out;
}

double JobPlanner::moveTime(int arm, const Joint6& a, const Joint6& b) const {
  const ArmJointLimits& l = limits_[static_cast<size_t>(arm)];
  double t = 0.0;
  for (int j = 0; j < 6; ++j) {
    t = std::max(t, trapezoidTime(b[j] - a[j], l.max_velocity[j] * opt_.velocity_scale,
                                  l.max_acceleration[j] * opt_.acceleration_scale));
  }
  return t;
}

double JobPlanner::linearTime(double d) const {
  return trapezoidTime(d, opt_.linear_speed_mps, opt_.linear_accel_mps2);
}

bool JobPlanner::motion(int arm, const Joint6& a, const Joint6& b, std::uint64_t key, std::vector<Joint6>& path,
                        std::string& why) {
  RrtConnectOptions o = opt_.rrt;
  o.seed = mix(opt_.seed ^ mix(key));
  o.time_budget_s = std::max(0.01, std::min(o.time_budget_s, remaining()));
  o.cancel = opt_.cancel;
  const auto t0 = Clock::now();
  MotionPlanResult r = planArmMotion(world_, kArmNames[arm], a, b, limits_[static_cast<size_t>(arm)], o);
  stats_.motion_time_s += secondsSince(t0);
  ++stats_.motions_planned;
  if (!r.success) {
    why = std::string(kArmNames[arm]) + " arm motion: " + r.failure_reason;
    return false;
  }
  path = std::move(r.path);
  return true;
}

bool JobPlanner::linear(int arm, const Joint6& q0, const Pose& T_goal, std::vector<Joint6>& path, std::string& why) {
  const auto t0 = Clock::now();
  LinearMoveResult r = planLinearMove(impl_.kinematics[static_cast<size_t>(arm)], q0, T_goal,
                                      limits_[static_cast<size_t>(arm)], &world_, kArmNames[arm]);
  stats_.motion_time_s += secondsSince(t0);
  if (!r.success) {
    why = std::string(kArmNames[arm]) + " arm straight move: " + r.failure_reason;
    return false;
  }
  path = std::move(r.path);
  return true;
}

namespace {

PlanStep step(StepKind kind, int arm, const std::string& part, const std::string& stage, const std::string& label) {
  PlanStep s;
  s.kind = kind;
  s.arm = kArmNames[arm];
  s.part = part;
  s.stage = stage;
  s.label = label;
  return s;
}

}  // namespace

PlanStep JobPlanner::jointStep(int arm, const std::vector<Joint6>& path, const std::string& part,
                               const std::string& stage, const std::string& label) const {
  PlanStep s = step(StepKind::JointMotion, arm, part, stage, label);
  s.trajectory =
      timeParameterize(path, limits_[static_cast<size_t>(arm)], opt_.velocity_scale, opt_.acceleration_scale);
  s.duration_s = s.trajectory.duration();
  return s;
}

PlanStep JobPlanner::linearStep(int arm, const std::vector<Joint6>& path, const std::string& part,
                                const std::string& stage, const std::string& label) const {
  PlanStep s = step(StepKind::LinearMove, arm, part, stage, label);
  s.linear = timeLinearPath(path, impl_.kinematics[static_cast<size_t>(arm)], limits_[static_cast<size_t>(arm)],
                            opt_.linear_speed_mps, opt_.linear_accel_mps2);
  s.duration_s = s.linear.duration();
  return s;
}

PlanStep JobPlanner::gripperStep(int arm, bool close, double width, const std::string& part, const std::string& stage,
                                 const std::string& label) const {
  PlanStep s = step(close ? StepKind::GripperClose : StepKind::GripperOpen, arm, part, stage, label);
  s.gripper_width_m = width;
  s.gripper_force_n = close ? opt_.gripper_force_n : 0.0;
  s.duration_s = close ? kCloseTime : kOpenTime;
  return s;
}

namespace {

// Names the stages of a path's edges: "<part role>: pick-up" (or "grasp"), "regrasp N" for each
// placement or handover and the transfer into it, "goal" for the last transfer; a reorientation
// numbers its stages instead ("assembly: reorient 1", 2, ...).
class StageNamer {
 public:
  explicit StageNamer(const PartProblem& P) : P_(P), prefix_(P.mating ? "mating: " : "assembly: ") {}

  std::string next(EdgeKind kind, bool into_goal) {
    std::string stage;
    if (kind == EdgeKind::Start)
      stage = prefix_ + (P_.mating ? "pick-up" : "grasp");
    else if (kind == EdgeKind::Transfer)
      stage = into_goal ? prefix_ + "goal" : prefix_ + "regrasp " + std::to_string(regrasp_index_ + 1);
    else
      stage = prefix_ + "regrasp " + std::to_string(++regrasp_index_);
    if (P_.goal_placement < 0) return stage;
    if (stage != plain_stage_) ++reorient_stage_;
    plain_stage_ = stage;
    return prefix_ + "reorient " + std::to_string(reorient_stage_);
  }

 private:
  const PartProblem& P_;
  std::string prefix_;
  int regrasp_index_ = 0;
  std::string plain_stage_;
  int reorient_stage_ = 0;
};

// One path's realisation: its steps and grasps, or the edge that failed.
struct PathRealization {
  bool ok = true;
  bool out_of_time = false;
  std::pair<int, int> failed_edge{-1, -1};
  std::string why;
  std::vector<PlanStep> steps;
  std::vector<GraspUse> grasps;
  int handovers = 0, placements = 0;
  double best_handover_angle = -1.0;
};

// The edges already realised in this graph (their steps, whatever stage they were named for).
using RealizedEdges = std::map<std::pair<int, int>, std::vector<PlanStep>>;

PathRealization realizePath(const JobPlanner& jp, const PartProblem& P, const RegraspGraph& G, const SearchPath& sp,
                            EdgeRealizer& realizer, RealizedEdges& realized) {
  PathRealization r;
  StageNamer names(P);
  for (size_t i = 0; i < sp.nodes.size(); ++i) {
    const int to = sp.nodes[i];
    const int from = i == 0 ? -1 : sp.nodes[i - 1];
    const Node& nb = G.node(to);
    const EdgeKind kind = G.edgeKind(from, to);
    const std::string stage = names.next(kind, G.isGoal(nb.pose));
    if (kind == EdgeKind::Handover) {
      ++r.handovers;
      r.best_handover_angle = std::max(r.best_handover_angle, G.closingAngle(from, to));
    } else if (kind == EdgeKind::Transit) {
      ++r.placements;
    }
    if (kind != EdgeKind::Transfer) {
      GraspUse use;
      use.part = P.part_name;
      use.arm = kArmNames[nb.arm];
      use.at = G.poses[static_cast<size_t>(nb.pose)].name;
      use.T_part_tcp = G.grasp(to).T_part_tcp;
      use.jaw_width_m = G.grasp(to).jaw_width;
      r.grasps.push_back(use);
    }
    if (const auto cached = realized.find({from, to}); cached != realized.end()) {
      for (PlanStep s : cached->second) {
        s.stage = stage;
        r.steps.push_back(std::move(s));
      }
      continue;
    }
    std::vector<PlanStep> edge_steps;
    if (!jp.timeLeft() || !realizer.realize(from, to, kind, stage, edge_steps, r.why)) {
      r.ok = false;
      r.out_of_time = !jp.timeLeft();
      r.failed_edge = {from, to};
      return r;
    }
    realized[{from, to}] = edge_steps;
    for (auto& s : edge_steps) r.steps.push_back(std::move(s));
  }
  return r;
}

}  // namespace

PartPlanOutcome JobPlanner::solvePart(const PartProblem& P) {
  PartPlanOutcome out;
  std::mt19937_64 rng(mix(opt_.seed ^ (P.mating ? 0x11 : 0x22) ^ (P.salt << 8)));
  std::string last_failure, motion_failure;
  PartFailure last_kind = PartFailure::None;
  for (int build = 0; build <= opt_.max_rebuilds && timeLeft(); ++build) {
    if (build > 0) ++stats_.rebuilds;
    GraphBuild built = RegraspGraphBuilder(*this, P, rng, build).build();
    if (built.failure != PartFailure::None) {
      out.failure = built.failure;
      out.failure_reason = std::move(built.failure_reason);
      return out;  // neither the initial pose nor the goal changes with resampling
    }
    const RegraspGraph& G = built.graph;
    EdgeRealizer realizer(*this, P, G, build);
    SearchRules rules;
    rules.need_perpendicular = P.require_perpendicular && P.handover;
    rules.perpendicular_min_rad = kPi / 2 - opt_.perpendicular_tolerance_rad;
    for (int a : P.goal_arms) rules.goal_arm_mask |= 1 << a;
    std::map<std::string, int> failing_pairs;  // logged only
    const EdgeCost cost = [&](int from, int to, EdgeKind kind) { return realizer.estimatedTime(from, to, kind); };
    const HandoverCheck clear = [&](int giver, int taker) {
      return realizer.handoverClear(giver, taker, logging() ? &failing_pairs : nullptr);
    };
    std::set<std::pair<int, int>> deleted;
    RealizedEdges realized;
    while (timeLeft()) {
      const auto ts = Clock::now();
      ++stats_.searches;
      const SearchPath sp = findGraspSequence(G, deleted, rules, cost, clear);
      stats_.search_time_s += secondsSince(ts);
      if (!sp.found) {
        if (logging()) {
          std::ostringstream s;
          s << "[plan] " << P.part_name << " build " << build << ": no path; failing handover pairs:";
          for (const auto& [k, v] : failing_pairs) s << " " << k << ":" << v;
          log(s.str());
        }
        last_kind = PartFailure::NoGraspSequence;
        last_failure = "no grasp sequence for " + P.part_name +
                       (rules.need_perpendicular ? " with a perpendicular handover" : "") +
                       (motion_failure.empty() ? "" : " (last motion failure: " + motion_failure + ")");
        break;
      }
      PathRealization r = realizePath(*this, P, G, sp, realizer, realized);
      restArms(P);
      setPartFree(P.part_name, P.T_world_initial);
      if (r.out_of_time) {
        last_kind = PartFailure::OutOfTime;
        last_failure = "time budget spent";
        break;
      }
      if (!r.ok) {
        // Backtracking: the edge that did not plan leaves the graph, and the search runs again.
        motion_failure = r.why;
        deleted.insert(r.failed_edge);
        ++stats_.edges_deleted;
        continue;
      }
      out.success = true;
      out.steps = std::move(r.steps);
      out.grasps = std::move(r.grasps);
      out.goal = G.node(sp.nodes.back());
      out.T_world_goal_reached = G.poseOf(sp.nodes.back()).T_world_part;
      out.handovers = r.handovers;
      out.placements = r.placements;
      out.best_handover_angle = r.best_handover_angle;
      stats_.graph_edges += static_cast<int>(realized.size());
      return out;
    }
    if (!timeLeft()) break;
  }
  const std::string budget = "time budget of " + std::to_string(opt_.time_budget_s) + " s spent";
  if (!timeLeft() || last_kind == PartFailure::None) {
    out.failure = PartFailure::OutOfTime;
    out.failure_reason = last_failure.empty()                  ? budget + " planning " + P.part_name
                         : last_kind == PartFailure::OutOfTime ? last_failure
                                                               : last_failure + " (" + budget + ")";
  } else {
    out.failure = last_kind;
    out.failure_reason = last_failure;
  }
  return out;
}

}  // namespace twinsert::planning::detail
