#include "edge_realizer.hpp"

#include <algorithm>

namespace twinsert::planning::detail {

using core::Joint6;

EdgeRealizer::EdgeRealizer(JobPlanner& jp, const PartProblem& P, const RegraspGraph& G, int build)
    : jp_(jp), P_(P), G_(G), build_(build) {}

double EdgeRealizer::estimatedTime(int from, int to, EdgeKind kind) const {
  const AssemblyPlannerOptions& o = jp_.options();
  const Node& b = G_.node(to);
  auto rest = [&](int arm) -> const Joint6& { return P_.rest[static_cast<size_t>(arm)]; };
  switch (kind) {
    case EdgeKind::Start:
      return jp_.moveTime(b.arm, rest(b.arm), b.q_pre) + jp_.linearTime(o.approach_distance_m) + kCloseTime;
    case EdgeKind::Transfer: {
      const Node& a = G_.node(from);
      double c = jp_.moveTime(a.arm, G_.entryQ(from), G_.entryQ(to));
      if (G_.poseOf(from).onTable()) c += jp_.linearTime(o.lift_distance_m);
      if (G_.poseOf(to).onTable()) c += jp_.linearTime(o.lift_distance_m);
      return c;
    }
    case EdgeKind::Transit: {
      const Node& a = G_.node(from);
      double c = kOpenTime + 2.0 * jp_.linearTime(o.approach_distance_m) + kCloseTime;
      if (a.arm == b.arm)
        c += jp_.moveTime(a.arm, a.q_pre, b.q_pre);
      else
        c += jp_.moveTime(a.arm, a.q_pre, rest(a.arm)) + jp_.moveTime(b.arm, rest(b.arm), b.q_pre);
      return c;
    }
    case EdgeKind::Handover: {
      const Node& a = G_.node(from);
      return jp_.moveTime(b.arm, rest(b.arm), b.q_pre) + kCloseTime + kOpenTime +
             2.0 * jp_.linearTime(o.approach_distance_m) + jp_.moveTime(a.arm, a.q_pre, rest(a.arm));
    }
  }
  return 0.0;
}

bool EdgeRealizer::handoverClear(int giver, int taker, std::map<std::string, int>* failing_pairs) {
  // Memoised per unordered pair, as the search has always done (a pair is asked about in both
  // directions only when both hands can give at that pose).
  const auto key = pairKey(std::min(giver, taker), std::max(giver, taker));
  if (const auto it = handover_clear_.find(key); it != handover_clear_.end()) return it->second;
  CollisionWorld& world = jp_.world();
  const Node& na = G_.node(giver);
  const Node& nb = G_.node(taker);
  const Grasp& ga = G_.grasp(giver);
  const Grasp& gb = G_.grasp(taker);
  // The giver holds; the taker at its grasp (both hands on the part), then the taker approaching,
  // then the giver retreating.
  jp_.holdPart(P_.part_name, na.arm, na.q_grasp, ga);
  jp_.setArm(nb.arm, nb.q_grasp);
  jp_.setJaw(nb.arm, gb.jaw_width);
  jp_.allowHand(P_.part_name, nb.arm, true);
  bool ok = !world.inCollision();
  jp_.allowHand(P_.part_name, nb.arm, false);
  if (ok) {
    jp_.setArm(nb.arm, nb.q_pre);
    jp_.setJaw(nb.arm, gb.approach_width);
    ok = !world.inCollision();
  }
  if (ok) {
    jp_.holdPart(P_.part_name, nb.arm, nb.q_grasp, gb);
    jp_.setArm(na.arm, na.q_pre);
    jp_.setJaw(na.arm, ga.approach_width);
    ok = !world.inCollision();
  }
  if (!ok && failing_pairs != nullptr) {
    const auto pairs = world.collidingPairs();
    if (!pairs.empty()) ++(*failing_pairs)[pairs[0].object_a + "|" + pairs[0].object_b];
  }
  jp_.setPartFree(P_.part_name, P_.T_world_initial);
  jp_.restArms(P_);
  handover_clear_[key] = ok;
  return ok;
}

bool EdgeRealizer::realize(int from, int to, EdgeKind kind, const std::string& stage, std::vector<PlanStep>& steps,
                           std::string& why) {
  const Node& b = G_.node(to);
  Edge e{b,
         G_.grasp(to),
         G_.poses[static_cast<size_t>(b.pose)],
         mix(pairKey(from + 1, to) ^ (static_cast<std::uint64_t>(build_) << 56)),
         stage,
         steps,
         why};
  jp_.placeOtherPart(P_);
  jp_.restArms(P_);
  switch (kind) {
    case EdgeKind::Start:
      jp_.setPartFree(P_.part_name, e.pb.T_world_part);
      return pickUp(e, b.arm, P_.rest[static_cast<size_t>(b.arm)], P_.part_name + " at its " + e.pb.name + " pose");
    case EdgeKind::Transfer:
      return transfer(e, from, to);
    case EdgeKind::Transit:
      return transit(e, from);
    case EdgeKind::Handover:
      return handover(e, from);
  }
  return false;
}

bool EdgeRealizer::pickUp(Edge& e, int arm, const Joint6& q_from, const std::string& label) {
  const std::string& part = P_.part_name;
  jp_.setJaw(arm, e.gb.approach_width);
  e.steps.push_back(jp_.gripperStep(arm, false,
                                    std::min(e.gb.approach_width, jp_.impl().cell.arm(kArmNames[arm]).jaw_max_width),
                                    part, e.stage, "open for " + label));
  if (!jp_.motion(arm, q_from, e.b.q_pre, e.key ^ 1, path_, e.why)) return false;
  e.steps.push_back(jp_.jointStep(arm, path_, part, e.stage, "to above " + label));
  if (!jp_.linear(arm, e.b.q_pre, e.pb.T_world_part * e.gb.T_part_tcp, path_, e.why)) return false;
  e.steps.push_back(jp_.linearStep(arm, path_, part, e.stage, "approach " + label));
  e.steps.push_back(jp_.gripperStep(arm, true, e.gb.jaw_width, part, e.stage, "close on " + label));
  return true;
}

std::optional<Joint6> EdgeRealizer::letGo(Edge& e, int arm, const Joint6& q_at, const Grasp& g, const PartPose& pp,
                                          bool to_rest, std::uint64_t motion_key) {
  const std::string& part = P_.part_name;
  // q_at may be an element of path_: linear() reads it before it overwrites path_.
  jp_.setPartFree(part, pp.T_world_part);
  e.steps.push_back(jp_.gripperStep(arm, false, g.approach_width, part, e.stage, "release " + part));
  jp_.setArm(arm, q_at);
  jp_.setJaw(arm, g.approach_width);
  if (!jp_.linear(arm, q_at, backedOff(pp.T_world_part * g.T_part_tcp, jp_.options().approach_distance_m), path_,
                  e.why))
    return std::nullopt;
  e.steps.push_back(jp_.linearStep(arm, path_, part, e.stage, "retreat from " + part));
  const Joint6 q_off = path_.back();
  if (!to_rest) return q_off;
  const Joint6& q_rest = P_.rest[static_cast<size_t>(arm)];
  if (!jp_.motion(arm, q_off, q_rest, motion_key, path_, e.why)) return std::nullopt;
  e.steps.push_back(jp_.jointStep(arm, path_, part, e.stage, "back to rest"));
  jp_.setArm(arm, q_rest);
  return q_rest;
}

bool EdgeRealizer::transfer(Edge& e, int from, int to) {
  const std::string& part = P_.part_name;
  const AssemblyPlannerOptions& o = jp_.options();
  CollisionWorld& world = jp_.world();
  const Node& a = G_.node(from);
  const Grasp& ga = G_.grasp(from);
  const PartPose& pa = G_.poseOf(from);
  jp_.holdPart(part, a.arm, a.q_grasp, ga);
  Joint6 q = a.q_grasp;
  if (pa.onTable()) {
    world.allowCollision(part, "table");
    const bool ok =
        jp_.linear(a.arm, a.q_grasp,
                   translated(pa.T_world_part * ga.T_part_tcp, Eigen::Vector3d(0, 0, o.lift_distance_m)), path_, e.why);
    world.resetCollisionRule(part, "table");
    if (!ok) return false;
    e.steps.push_back(jp_.linearStep(a.arm, path_, part, e.stage, "lift " + part));
    q = path_.back();
  }
  if (!jp_.motion(a.arm, q, G_.entryQ(to), e.key ^ 2, path_, e.why)) return false;
  e.steps.push_back(jp_.jointStep(a.arm, path_, part, e.stage, "carry " + part + " to its " + e.pb.name + " pose"));
  if (!e.pb.onTable()) return true;
  jp_.setArm(a.arm, e.b.q_lift);
  world.allowCollision(part, "table");
  const bool ok = jp_.linear(a.arm, e.b.q_lift, e.pb.T_world_part * e.gb.T_part_tcp, path_, e.why);
  world.resetCollisionRule(part, "table");
  if (!ok) return false;
  e.steps.push_back(jp_.linearStep(a.arm, path_, part, e.stage, "set " + part + " down"));
  // A goal on the table (reorientation): the part stays there, the hand goes back to rest.
  return !G_.isGoal(e.b.pose) || letGo(e, e.b.arm, path_.back(), e.gb, e.pb, true, e.key ^ 5).has_value();
}

bool EdgeRealizer::transit(Edge& e, int from) {
  // Let go, back off, and take the new grasp (with the other hand if it is another arm).
  const Node& a = G_.node(from);
  const bool other_arm = a.arm != e.b.arm;
  const std::optional<Joint6> q_off = letGo(e, a.arm, a.q_grasp, G_.grasp(from), G_.poseOf(from), other_arm, e.key ^ 3);
  if (!q_off) return false;
  return pickUp(e, e.b.arm, other_arm ? P_.rest[static_cast<size_t>(e.b.arm)] : *q_off,
                P_.part_name + " at its " + e.pb.name + " pose");
}

bool EdgeRealizer::handover(Edge& e, int from) {
  // The receiving hand comes in, closes, the giving hand opens and leaves.
  const std::string& part = P_.part_name;
  const Node& a = G_.node(from);
  const Grasp& ga = G_.grasp(from);
  const PartPose& pa = G_.poseOf(from);
  jp_.holdPart(part, a.arm, a.q_grasp, ga);
  if (!pickUp(e, e.b.arm, P_.rest[static_cast<size_t>(e.b.arm)], part + " held by the " + kArmNames[a.arm] + " hand"))
    return false;
  jp_.holdPart(part, e.b.arm, e.b.q_grasp, e.gb);
  e.steps.push_back(jp_.gripperStep(a.arm, false, ga.approach_width, part, e.stage, "hand over " + part));
  jp_.setJaw(a.arm, ga.approach_width);
  if (!jp_.linear(a.arm, a.q_grasp, backedOff(pa.T_world_part * ga.T_part_tcp, jp_.options().approach_distance_m),
                  path_, e.why))
    return false;
  e.steps.push_back(jp_.linearStep(a.arm, path_, part, e.stage, "retreat after the handover"));
  const Joint6 q_off = path_.back();
  if (!jp_.motion(a.arm, q_off, P_.rest[static_cast<size_t>(a.arm)], e.key ^ 4, path_, e.why)) return false;
  e.steps.push_back(jp_.jointStep(a.arm, path_, part, e.stage, "back to rest"));
  return true;
}

}  // namespace twinsert::planning::detail
