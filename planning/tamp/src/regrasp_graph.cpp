#include "regrasp_graph.hpp"

#include <algorithm>
#include <iterator>
#include <set>
#include <sstream>

#include "grasp_selection.hpp"

namespace twinsert::planning::detail {

using core::Joint6;
using core::Pose;

namespace {

// Extra stable placements per graph build on which a goal grasp is usable (addPlacementChains).
constexpr int kGoalPlacements = 3;

Node nodeOf(int pose, int grasp, int arm) {
  Node n;
  n.pose = pose;
  n.grasp = grasp;
  n.arm = arm;
  return n;
}

std::vector<int> sharedGrasps(const std::vector<int>& a, const std::vector<int>& b) {
  std::vector<int> common;
  std::set_intersection(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(common));
  return common;
}

}  // namespace

void RegraspGraph::index() {
  nodes_at_pose.assign(poses.size(), {});
  nodes_of_grasp.clear();
  for (int i = 0; i < static_cast<int>(nodes.size()); ++i) {
    const Node& n = nodes[static_cast<size_t>(i)];
    nodes_at_pose[static_cast<size_t>(n.pose)].push_back(i);
    nodes_of_grasp[{n.grasp, n.arm}].push_back(i);
  }
}

double RegraspGraph::closingAngle(int a, int b) const {
  const double c = std::abs(grasp(a).T_part_tcp.linear().col(1).dot(grasp(b).T_part_tcp.linear().col(1)));
  return std::acos(std::min(1.0, c));
}

EdgeKind RegraspGraph::edgeKind(int from, int to) const {
  if (from < 0) return EdgeKind::Start;
  if (node(from).pose != node(to).pose) return EdgeKind::Transfer;
  return poseOf(from).onTable() ? EdgeKind::Transit : EdgeKind::Handover;
}

RegraspGraphBuilder::RegraspGraphBuilder(JobPlanner& jp, const PartProblem& P, std::mt19937_64& rng, int build)
    : jp_(jp), P_(P), D_(*P.data), rng_(rng), build_(build), uyaw_(-kPi, kPi) {}

GraphBuild RegraspGraphBuilder::build() {
  const auto t0 = Clock::now();
  GraphBuild out;
  G_.grasps = &D_.grasps;
  G_.poses.push_back({PoseKind::Initial, P_.T_world_initial, "initial", -1});
  if (P_.handover) addRandomHandovers();
  addTablePoses();
  graph_grasps_ = D_.graph_grasps;
  jp_.placeOtherPart(P_);
  jp_.restArms(P_);
  // The initial pose first: when no arm can take the part there, nothing else matters (and it
  // does not change with resampling or with the goal), so the job fails at once.
  buildNodes(0, 1);
  if (G_.nodes.empty() && addEveryGraspClearAtTheInitialPose()) {
    initial_counts_ = {0, 0, 0, 0};
    buildNodes(0, 1);
  }
  if (G_.nodes.empty()) {
    out.failure = jp_.timeLeft() ? PartFailure::InitialPoseUnreachable : PartFailure::OutOfTime;
    out.failure_reason = initialFailure();
    return out;
  }
  buildNodes(1);
  if (!D_.placements.empty()) addPlacementChains();
  const int directed = jp_.options().handover_poses > 0 ? std::max(1, jp_.options().handover_poses / 2) : 0;
  if (P_.handover && directed > 0) addDirectedHandovers(directed);
  G_.index();
  jp_.stats().graph_time_s += secondsSince(t0);
  jp_.stats().graph_nodes += static_cast<int>(G_.nodes.size());
  if (jp_.logging()) {
    std::ostringstream s;
    s << "[plan] " << P_.part_name << " build " << build_ << ": " << G_.nodes.size() << " nodes;";
    for (size_t pi = 0; pi < G_.poses.size(); ++pi) s << " " << G_.poses[pi].name << ":" << G_.nodes_at_pose[pi].size();
    jp_.log(s.str());
  }
  bool goal_reachable = false;
  for (int pi = 0; pi < static_cast<int>(G_.poses.size()); ++pi)
    goal_reachable = goal_reachable || (G_.isGoal(pi) && !G_.nodes_at_pose[static_cast<size_t>(pi)].empty());
  if (!goal_reachable) {
    out.failure = jp_.timeLeft() ? PartFailure::GoalUnreachable : PartFailure::OutOfTime;
    out.failure_reason = goalFailure();
    return out;
  }
  out.graph = std::move(G_);
  return out;
}

// The graph's grasps are a diverse subset, which may have dropped the only ones that work where the
// part lies: a part on a face that leaves few grasps clear of the table has them close together,
// near-copies to the subset (power_plug, table seed 9446: one of 70 left, unreachable; the sampler
// had found a reachable one). Then every grasp clear of the table there is tried; true when that
// adds any.
bool RegraspGraphBuilder::addEveryGraspClearAtTheInitialPose() {
  const AssemblyPlanner::Impl& I = jp_.impl();
  std::vector<int> clear =
      graspsClearOfTable(I.cell.table.T_world_top.inverse() * P_.T_world_initial, D_.grasps, I.gripper, 0.002);
  std::sort(clear.begin(), clear.end());
  std::vector<int> missing;
  std::set_difference(clear.begin(), clear.end(), graph_grasps_.begin(), graph_grasps_.end(),
                      std::back_inserter(missing));
  if (missing.empty()) return false;
  graph_grasps_.insert(graph_grasps_.end(), missing.begin(), missing.end());
  std::sort(graph_grasps_.begin(), graph_grasps_.end());
  if (jp_.logging())
    jp_.log("[plan] " + P_.part_name + " build " + std::to_string(build_) + ": no grasp at the initial pose; " +
            std::to_string(missing.size()) + " more grasps clear of the table tried there");
  return true;
}

void RegraspGraphBuilder::addRandomHandovers() {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int h = 0; h < jp_.options().handover_poses; ++h) {
    Eigen::Quaterniond q(std::normal_distribution<double>(0, 1)(rng_), std::normal_distribution<double>(0, 1)(rng_),
                         std::normal_distribution<double>(0, 1)(rng_), std::normal_distribution<double>(0, 1)(rng_));
    q.normalize();
    Pose T = Pose::Identity();
    T.linear() = q.toRotationMatrix();
    // Part centre in front of the torso, between the hands.
    const Eigen::Vector3d c(0.36 + 0.04 * u(rng_), 0.05 * u(rng_), 1.30 + 0.05 * u(rng_));
    T.translation() = c - T.linear() * D_.model->mass.center_of_mass;
    G_.poses.push_back({PoseKind::Handover, T, "handover " + std::to_string(++handover_count_), -1});
  }
}

void RegraspGraphBuilder::addTablePoses() {
  const AssemblyPlannerOptions& o = jp_.options();
  for (int pl : usefulPlacements(D_.placements, o.max_placements)) addPlacementPoses(pl, o.placement_positions, -1);
  if (P_.goal_placement < 0) {
    G_.poses.push_back({PoseKind::Goal, P_.T_world_goal, "goal", -1});
    return;
  }
  // A reorientation's goal: at the part's own spot (free once it is lifted) in four yaws, and at
  // sampled positions.
  Eigen::Vector3d spot = P_.T_world_initial * D_.model->mass.center_of_mass;
  spot.z() = jp_.impl().cell.table.topHeight();
  const double yaw = uyaw_(rng_);
  for (int k = 0; k < 4; ++k)
    G_.poses.push_back({PoseKind::Goal, tablePose(P_.goal_placement, spot, yaw + k * kPi / 2),
                        "reoriented placement " + std::to_string(++goal_count_), P_.goal_placement});
  addPlacementPoses(P_.goal_placement, o.placement_positions, -1, PoseKind::Goal);
}

Pose RegraspGraphBuilder::tablePose(int pl, const Eigen::Vector3d& p, double yaw) const {
  // 0.5 mm above the top: the part is set down, not pushed into the table.
  Pose T_world_table = Pose::Identity();
  T_world_table.translation() = p;
  T_world_table.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return translated(T_world_table * D_.placements[static_cast<size_t>(pl)].T_table_part, Eigen::Vector3d(0, 0, 0.0005));
}

int RegraspGraphBuilder::addPlacementPoses(int pl, int positions, int arm_side, PoseKind kind) {
  std::uniform_real_distribution<double> ux(0.22, 0.40), uy(0.06, 0.28);
  const double table_z = jp_.impl().cell.table.topHeight();
  int added = 0;
  for (int i = 0; i < positions; ++i) {
    for (int attempt = 0; attempt < 20; ++attempt) {
      const int arm = arm_side >= 0 ? arm_side : (P_.arms.size() == 1 ? P_.arms[0] : -1);
      const double side = arm >= 0 ? (arm == 0 ? 1.0 : -1.0) : (rng_() & 1 ? 1.0 : -1.0);
      const Eigen::Vector3d p(ux(rng_), side * uy(rng_), table_z);
      if (P_.other_arm < 0 && (Eigen::Vector2d(p.x(), p.y()) - P_.T_world_other_part.translation().head<2>()).norm() <
                                  D_.radius + P_.other_radius + 0.03)
        continue;
      const Pose T = tablePose(pl, p, uyaw_(rng_));
      if (kind == PoseKind::Goal)
        G_.poses.push_back({kind, T, "reoriented placement " + std::to_string(++goal_count_), pl});
      else
        G_.poses.push_back({kind, T, "placement " + std::to_string(++placement_count_), pl});
      ++added;
      break;
    }
  }
  return added;
}

// Placements that lead to the goal. A grasp carries the part from one table pose to another when
// it is usable on both, so stable placements form a graph of their own (two are linked when they
// share a usable grasp). A breadth-first search from the grasps taken at the initial pose to the
// placements on which a goal grasp is usable gives the shortest chains of placements; each is
// added at fresh table positions (the last on the goal arm's side) with the grasps that link it.
// Without them a part whose goal grasps are all axial (small connectors, when no handover fits)
// often has no way to its goal: the most stable placements leave it lying on its side, and few
// grasps work on it there.
void RegraspGraphBuilder::addPlacementChains() {
  std::set<int> initial_grasps;
  std::map<int, int> goal_grasps;  // grasp -> an arm that ends the job with it
  for (const Node& n : G_.nodes) {
    if (n.pose == 0) initial_grasps.insert(n.grasp);
    if (G_.isGoal(n.pose)) goal_grasps.emplace(n.grasp, n.arm);
  }
  const int np = static_cast<int>(D_.placements.size());
  std::vector<std::vector<int>> U(static_cast<size_t>(np));
  for (int t = 0; t < np; ++t) {
    U[static_cast<size_t>(t)] = D_.placements[static_cast<size_t>(t)].usable_grasps;
    std::sort(U[static_cast<size_t>(t)].begin(), U[static_cast<size_t>(t)].end());
  }
  std::vector<int> depth(static_cast<size_t>(np), -1), parent(static_cast<size_t>(np), -1);
  std::vector<int> queue;
  for (int t = 0; t < np; ++t) {
    for (int g : U[static_cast<size_t>(t)]) {
      if (initial_grasps.count(g)) {
        depth[static_cast<size_t>(t)] = 1;
        queue.push_back(t);
        break;
      }
    }
  }
  for (size_t qi = 0; qi < queue.size(); ++qi) {
    const int t = queue[qi];
    for (int t2 = 0; t2 < np; ++t2) {
      if (depth[static_cast<size_t>(t2)] >= 0 ||
          sharedGrasps(U[static_cast<size_t>(t)], U[static_cast<size_t>(t2)]).empty())
        continue;
      depth[static_cast<size_t>(t2)] = depth[static_cast<size_t>(t)] + 1;
      parent[static_cast<size_t>(t2)] = t;
      queue.push_back(t2);
    }
  }
  std::vector<std::pair<int, int>> targets;  // (goal arm, placement), in BFS order: shortest first
  for (int t : queue) {
    for (int g : U[static_cast<size_t>(t)]) {
      if (auto it = goal_grasps.find(g); it != goal_grasps.end()) {
        targets.push_back({it->second, t});
        break;
      }
    }
  }
  const int first_new = static_cast<int>(G_.poses.size());
  std::set<int> added;
  for (const auto& [arm, target] : targets) {
    if (static_cast<int>(added.size()) >= kGoalPlacements) break;
    for (int t = target; t >= 0; t = parent[static_cast<size_t>(t)]) {
      if (added.count(t) || static_cast<int>(added.size()) >= kGoalPlacements) break;
      added.insert(t);
      addPlacementPoses(t, jp_.options().placement_positions, t == target ? arm : -1);
      // The grasps that carry the part here from the previous placement of the chain (best
      // first), diverse; those from the initial pose are in the graph already.
      const int p = parent[static_cast<size_t>(t)];
      if (p >= 0) {
        const std::vector<int> link =
            diverseGrasps(D_.grasps, sharedGrasps(U[static_cast<size_t>(p)], U[static_cast<size_t>(t)]), 6);
        graph_grasps_.insert(graph_grasps_.end(), link.begin(), link.end());
      }
    }
  }
  std::sort(graph_grasps_.begin(), graph_grasps_.end());
  graph_grasps_.erase(std::unique(graph_grasps_.begin(), graph_grasps_.end()), graph_grasps_.end());
  if (jp_.logging()) {
    std::ostringstream s;
    s << "[plan] " << P_.part_name << " build " << build_ << ": " << initial_grasps.size() << " initial grasps, "
      << goal_grasps.size() << " goal grasps, " << queue.size() << " placements reached, targets:";
    for (const auto& [arm, t] : targets) s << " " << t << "(depth " << depth[static_cast<size_t>(t)] << ")";
    jp_.log(s.str());
  }
  if (static_cast<int>(G_.poses.size()) > first_new) buildNodes(first_new);
}

// Handover poses made for a pair of grasps: one the giving hand can take at the initial pose, one
// the goal hand ends with (closing axes perpendicular when that is required), the part turned so
// that each hand comes in from its own side (approach axes along the line between the arms'
// bases), at a random roll about that line.
void RegraspGraphBuilder::addDirectedHandovers(int directed) {
  const AssemblyPlannerOptions& o = jp_.options();
  const AssemblyPlanner::Impl& I = jp_.impl();
  std::vector<std::pair<int, int>> givers, takers;  // (grasp, arm)
  for (const Node& n : G_.nodes) {
    if (n.pose == 0) givers.push_back({n.grasp, n.arm});
    if (G_.isGoal(n.pose)) takers.push_back({n.grasp, n.arm});
  }
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double sin_tol = std::sin(o.perpendicular_tolerance_rad);
  int made = 0;
  for (int attempt = 0; attempt < 40 * directed && made < directed && !takers.empty() && !givers.empty(); ++attempt) {
    const auto [gj, taker] = takers[rng_() % takers.size()];
    const int giver = 1 - taker;
    // A giver grasp from the initial pose when the other arm can take one there, else any.
    std::vector<int> pool;
    for (const auto& [g, a] : givers)
      if (a == giver) pool.push_back(g);
    if (pool.empty() || (rng_() % 3) == 0) pool = graph_grasps_;
    const int gi = pool[rng_() % pool.size()];
    const Pose& Ti = D_.grasps[static_cast<size_t>(gi)].T_part_tcp;
    const Pose& Tj = D_.grasps[static_cast<size_t>(gj)].T_part_tcp;
    if (P_.require_perpendicular && std::abs(Ti.linear().col(1).dot(Tj.linear().col(1))) > sin_tol) continue;
    const Eigen::Vector3d ui = Ti.linear().col(2), uj = Tj.linear().col(2);
    if (ui.dot(uj) > -0.2) continue;  // the hands would come from one side
    // Each hand's fingers reach back from its TCP against its approach: the fingertips must not
    // pass each other, or the fingers collide.
    const Eigen::Vector3d pij = Tj.translation() - Ti.translation();
    // A reorientation hands a small block over between opposite faces: the two hands' pads must
    // not overlap along the shared approach axis at all.
    const double apart = P_.goal_placement >= 0 ? 2.0 * I.gripper.pad().z_max + 0.002 : 0.002;
    if (pij.dot(ui) < apart || -pij.dot(uj) < apart) continue;
    const Eigen::Vector3d c(0.36 + 0.04 * u(rng_), 0.05 * u(rng_), 1.30 + 0.05 * u(rng_));
    Eigen::Vector3d ai = c - I.kinematics[static_cast<size_t>(giver)].T_world_base().translation();
    Eigen::Vector3d aj = c - I.kinematics[static_cast<size_t>(taker)].T_world_base().translation();
    ai.z() = aj.z() = 0.0;
    const Eigen::Vector3d dw = (ai.normalized() - aj.normalized()).normalized();
    const Eigen::Vector3d dp = (ui - uj).normalized();
    Eigen::Vector3d ep = ui + uj - (ui + uj).dot(dp) * dp;
    if (ep.norm() < 1e-6) ep = dp.unitOrthogonal();
    ep.normalize();
    const Eigen::Vector3d ew =
        Eigen::AngleAxisd(kPi * u(rng_), dw).toRotationMatrix() * dw.cross(Eigen::Vector3d::UnitZ()).normalized();
    Eigen::Matrix3d Mw, Mp;
    Mw << dw, ew, dw.cross(ew);
    Mp << dp, ep, dp.cross(ep);
    Pose T = Pose::Identity();
    T.linear() = Mw * Mp.transpose();
    T.translation() = c - T.linear() * (0.5 * (Ti.translation() + Tj.translation()));
    G_.poses.push_back({PoseKind::Handover, T, "handover " + std::to_string(++handover_count_), -1});
    ++made;
  }
  buildNodes(static_cast<int>(G_.poses.size()) - made);
}

void RegraspGraphBuilder::buildNodes(int first_pose, int end_pose) {
  const AssemblyPlanner::Impl& I = jp_.impl();
  CollisionWorld& world = jp_.world();
  if (end_pose < 0) end_pose = static_cast<int>(G_.poses.size());
  for (int pi = first_pose; pi < end_pose && jp_.timeLeft(); ++pi) {
    const PartPose& pp = G_.poses[static_cast<size_t>(pi)];
    std::vector<int> usable;
    if (pp.onTable()) {
      const Pose T_table_part = I.cell.table.T_world_top.inverse() * pp.T_world_part;
      // In the table frame (top at z = 0), the part at its true height.
      usable = graspsClearOfTable(T_table_part, D_.grasps, I.gripper, 0.002);
      std::sort(usable.begin(), usable.end());
    }
    std::optional<std::string> ghost;
    if (pp.kind == PoseKind::Goal && P_.mating) {
      // The assembly part at its goal, as a ghost: the mating hand must clear it at full insertion.
      ghost = I.assembly.assembly.name + "@goal";
      world.addPart(*ghost, I.assembly.assembly.compound,
                    P_.T_world_assembled * I.assembly.T_assembly_mating.inverse());
      world.allowCollision(*ghost, P_.part_name);
    }
    const std::vector<int>& arms = pp.kind == PoseKind::Goal ? P_.goal_arms : P_.arms;
    const bool counted = pp.kind == PoseKind::Initial || pp.kind == PoseKind::Goal;
    std::array<int, 4>& counts = pp.kind == PoseKind::Goal ? goal_counts_ : initial_counts_;
    for (int gi : graph_grasps_) {
      if (pp.onTable() && !std::binary_search(usable.begin(), usable.end(), gi)) {
        if (pp.kind == PoseKind::Initial) ++initial_counts_[3];
        continue;
      }
      for (int arm : arms) {
        jp_.restArms(P_);
        if (!P_.mating) jp_.placeOtherPart(P_);
        if (counted) ++counts[0];
        bool reachable = false;
        std::optional<Node> n = pp.onTable() ? tableNode(pi, gi, arm, reachable)
                                             : airNode(pi, gi, arm, reachable, ghost ? &*ghost : nullptr);
        if (!n) {
          if (counted) ++counts[reachable ? 2 : 1];
          continue;
        }
        G_.nodes.push_back(std::move(*n));
      }
    }
    if (ghost) world.removePart(*ghost);
  }
  jp_.setPartFree(P_.part_name, P_.T_world_initial);
  jp_.restArms(P_);
}

// At the grasp with the jaw open for the approach, the part free between the fingers; then the
// approach pose, and the lift with the part in the hand.
std::optional<Node> RegraspGraphBuilder::tableNode(int pose, int grasp, int arm, bool& reachable) {
  const AssemblyPlannerOptions& o = jp_.options();
  const PartPose& pp = G_.poses[static_cast<size_t>(pose)];
  const Grasp& g = D_.grasps[static_cast<size_t>(grasp)];
  const Pose T_tcp = pp.T_world_part * g.T_part_tcp;
  Node n = nodeOf(pose, grasp, arm);
  jp_.setPartFree(P_.part_name, pp.T_world_part);
  jp_.setJaw(arm, g.approach_width);
  jp_.allowHand(P_.part_name, arm, true);
  const std::optional<Joint6> q = jp_.freeIk(arm, T_tcp, jp_.impl().home[static_cast<size_t>(arm)], &reachable);
  jp_.allowHand(P_.part_name, arm, false);
  if (!q) return std::nullopt;
  n.q_grasp = *q;
  const std::optional<Joint6> pre = jp_.nearIk(arm, backedOff(T_tcp, o.approach_distance_m), n.q_grasp);
  if (!pre) return std::nullopt;
  n.q_pre = *pre;
  jp_.holdPart(P_.part_name, arm, n.q_grasp, g);
  const std::optional<Joint6> lift =
      jp_.nearIk(arm, translated(T_tcp, Eigen::Vector3d(0, 0, o.lift_distance_m)), n.q_grasp);
  jp_.setPartFree(P_.part_name, pp.T_world_part);
  if (!lift) return std::nullopt;
  n.q_lift = *lift;
  return n;
}

// Held in the air: the part in the hand (it follows each IK candidate). A handover pose also needs
// the approach pose clear of the part standing still; a goal, the way into the assembly.
std::optional<Node> RegraspGraphBuilder::airNode(int pose, int grasp, int arm, bool& reachable,
                                                 const std::string* ghost) {
  const PartPose& pp = G_.poses[static_cast<size_t>(pose)];
  const Grasp& g = D_.grasps[static_cast<size_t>(grasp)];
  const Pose T_tcp = pp.T_world_part * g.T_part_tcp;
  Node n = nodeOf(pose, grasp, arm);
  jp_.setJaw(arm, g.jaw_width);
  jp_.setPartHeld(P_.part_name, arm, g);
  const std::optional<Joint6> q = jp_.freeIk(arm, T_tcp, jp_.impl().home[static_cast<size_t>(arm)], &reachable);
  if (!q) return std::nullopt;
  n.q_grasp = *q;
  if (pp.kind == PoseKind::Handover) {
    jp_.setArm(arm, n.q_grasp);
    jp_.setPartFree(P_.part_name, pp.T_world_part);
    jp_.setJaw(arm, g.approach_width);
    const std::optional<Joint6> pre = jp_.nearIk(arm, backedOff(T_tcp, jp_.options().approach_distance_m), n.q_grasp);
    if (!pre) return std::nullopt;
    n.q_pre = *pre;
  }
  if (pp.kind == PoseKind::Goal && P_.mating && !matingGoalDescent(n, g, *ghost)) return std::nullopt;
  if (pp.kind == PoseKind::Goal && !P_.mating && !clearOfTheMatingDescent(n, g)) return std::nullopt;
  return n;
}

// Straight descent to pre-assembly and on to full insertion, the hand clear of the ghost.
bool RegraspGraphBuilder::matingGoalDescent(Node& n, const Grasp& g, const std::string& ghost) {
  const double hand_clearance = jp_.options().hand_clearance_m;
  jp_.holdPart(P_.part_name, n.arm, n.q_grasp, g);
  std::string why;
  std::vector<Joint6> descent, insert;
  if (!jp_.linear(n.arm, n.q_grasp, P_.T_world_preassembly * g.T_part_tcp, descent, why) ||
      !jp_.linear(n.arm, descent.back(), P_.T_world_assembled * g.T_part_tcp, insert, why))
    return false;
  // Overlap-free is not enough: the hand must clear the counterpart (the ghost; its pair with the
  // held part is allowed) by hand_clearance_m at full insertion.
  jp_.setArm(n.arm, insert.back());
  const DistanceResult d = jp_.world().minimumDistance(std::max(hand_clearance, 1e-6));
  if (hand_clearance > 0.0 && d.found && (d.object_a == ghost || d.object_b == ghost)) return false;
  n.descent = std::move(descent);
  n.q_inserted = insert.back();
  return true;
}

// The mating arm descends and inserts next to this hand: its way down must be free.
bool RegraspGraphBuilder::clearOfTheMatingDescent(const Node& n, const Grasp& g) {
  const std::string& other_part = jp_.impl().assembly.mating.name;
  CollisionWorld& world = jp_.world();
  jp_.holdPart(P_.part_name, n.arm, n.q_grasp, g);
  world.allowCollision(P_.part_name, other_part);
  std::vector<Joint6> way = P_.other_goal->descent;
  way.push_back(P_.other_goal->q_inserted);
  bool clear = true;
  for (const Joint6& qo : way) {
    jp_.setArm(P_.other_arm, qo);
    if (world.inCollision()) {
      clear = false;
      break;
    }
  }
  world.resetCollisionRule(P_.part_name, other_part);
  jp_.placeOtherPart(P_);
  return clear;
}

std::string RegraspGraphBuilder::initialFailure() const {
  std::ostringstream s;
  s << "no IK-feasible collision-free grasp of " << P_.part_name << " at its initial pose (" << graph_grasps_.size()
    << " grasps: " << initial_counts_[3] << " blocked by the table; of " << initial_counts_[0]
    << " arm-grasp pairs left, " << initial_counts_[1] << " unreachable, " << initial_counts_[2] << " in collision)";
  return s.str();
}

std::string RegraspGraphBuilder::goalFailure() const {
  std::ostringstream s;
  s << "no IK-feasible collision-free grasp of " << P_.part_name;
  if (P_.goal_placement >= 0)
    s << " resting in its stable placement " << P_.goal_placement << " (of " << goal_counts_[0]
      << " arm-grasp pairs clear of the table, " << goal_counts_[1] << " unreachable, " << goal_counts_[2]
      << " in collision)";
  else
    s << " at its goal pose (of " << goal_counts_[0] << " arm-grasp pairs, " << goal_counts_[1] << " unreachable, "
      << goal_counts_[2] << " in collision or blocked on the way to insertion)";
  return s.str();
}

}  // namespace twinsert::planning::detail
