// The edge realizer on a manifold job's mating-part graph: a start edge and a handover become the
// steps a user sees, end where their nodes are, and take at least the time the search assumed.
#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "edge_realizer.hpp"
#include "part_problem_fixture.hpp"
#include "regrasp_graph.hpp"

namespace twinsert::planning::detail {
namespace {

using testing::PartProblemFixture;

std::vector<StepKind> kinds(const std::vector<PlanStep>& steps) {
  std::vector<StepKind> out;
  out.reserve(steps.size());
  for (const PlanStep& s : steps) out.push_back(s.kind);
  return out;
}

double duration(const std::vector<PlanStep>& steps) {
  double t = 0.0;
  for (const PlanStep& s : steps) t += s.duration_s;
  return t;
}

struct Graph {
  PartProblemFixture f{9004};
  GraphBuild b;
  Graph() {
    std::mt19937_64 rng(3);
    b = RegraspGraphBuilder(*f.jp, f.problem, rng, 0).build();
  }
};

TEST(EdgeRealizer, AStartEdgeOpensMovesApproachesAndClosesOnThePart) {
  Graph g;
  ASSERT_EQ(g.b.failure, PartFailure::None) << g.b.failure_reason;
  const RegraspGraph& G = g.b.graph;
  EdgeRealizer r(*g.f.jp, g.f.problem, G, 0);
  const int n = G.nodes_at_pose[0].front();
  std::vector<PlanStep> steps;
  std::string why;
  ASSERT_TRUE(r.realize(-1, n, EdgeKind::Start, "mating: pick-up", steps, why)) << why;
  EXPECT_EQ(kinds(steps), (std::vector<StepKind>{StepKind::GripperOpen, StepKind::JointMotion, StepKind::LinearMove,
                                                 StepKind::GripperClose}));
  for (const PlanStep& s : steps) {
    EXPECT_EQ(s.stage, "mating: pick-up");
    EXPECT_EQ(s.arm, kArmNames[G.node(n).arm]);
    EXPECT_EQ(s.part, g.f.problem.part_name);
  }
  EXPECT_NE(steps[1].label.find("to above"), std::string::npos) << steps[1].label;
  const core::ArmKinematics& kin = g.f.impl.kinematics[static_cast<size_t>(G.node(n).arm)];
  const core::Pose T_tcp = G.poseOf(n).T_world_part * G.grasp(n).T_part_tcp;
  EXPECT_LT((kin.tcpInWorld(steps[2].linear.q.back()).translation() - T_tcp.translation()).norm(), 1e-4);
  EXPECT_NEAR(steps[3].gripper_width_m, G.grasp(n).jaw_width, 1e-12);
  EXPECT_LE(r.estimatedTime(-1, n, EdgeKind::Start), duration(steps) + 1e-6);
  EXPECT_GT(r.estimatedTime(-1, n, EdgeKind::Start), 0.0);
}

TEST(EdgeRealizer, AHandoverGivesThePartToTheOtherHandAndTheGiverGoesBackToRest) {
  Graph g;
  ASSERT_EQ(g.b.failure, PartFailure::None) << g.b.failure_reason;
  const RegraspGraph& G = g.b.graph;
  EdgeRealizer r(*g.f.jp, g.f.problem, G, 0);
  // The first handover of the graph that is clear at its ends and realises (its straight moves
  // may still collide on the way: the search then deletes the edge and backtracks).
  int giver = -1, taker = -1, clear = 0;
  std::vector<PlanStep> steps;
  for (int pose = 0; pose < static_cast<int>(G.poses.size()) && giver < 0; ++pose) {
    if (G.poses[static_cast<size_t>(pose)].kind != PoseKind::Handover) continue;
    for (int a : G.nodes_at_pose[static_cast<size_t>(pose)]) {
      for (int b : G.nodes_at_pose[static_cast<size_t>(pose)]) {
        if (giver >= 0 || G.node(a).arm == G.node(b).arm || !r.handoverClear(a, b, nullptr)) continue;
        ++clear;
        EXPECT_TRUE(r.handoverClear(a, b, nullptr));  // memoised: the same answer
        EXPECT_EQ(G.edgeKind(a, b), EdgeKind::Handover);
        steps.clear();
        std::string why;
        if (r.realize(a, b, EdgeKind::Handover, "mating: regrasp 1", steps, why)) {
          giver = a;
          taker = b;
        } else {
          EXPECT_TRUE(why.rfind(kArmNames[G.node(a).arm], 0) == 0 || why.rfind(kArmNames[G.node(b).arm], 0) == 0)
              << why;  // a failure names the arm that could not move
        }
      }
    }
  }
  ASSERT_GE(giver, 0) << clear << " clear handovers, none realised";
  EXPECT_EQ(kinds(steps), (std::vector<StepKind>{StepKind::GripperOpen, StepKind::JointMotion, StepKind::LinearMove,
                                                 StepKind::GripperClose, StepKind::GripperOpen, StepKind::LinearMove,
                                                 StepKind::JointMotion}));
  const std::string taker_arm = kArmNames[G.node(taker).arm], giver_arm = kArmNames[G.node(giver).arm];
  for (size_t i = 0; i < 4; ++i) EXPECT_EQ(steps[i].arm, taker_arm) << i;
  for (size_t i = 4; i < steps.size(); ++i) EXPECT_EQ(steps[i].arm, giver_arm) << i;
  EXPECT_EQ(steps[6].label, "back to rest");
  EXPECT_EQ(steps[6].trajectory.end(), g.f.rest[static_cast<size_t>(G.node(giver).arm)]);
  EXPECT_LE(r.estimatedTime(giver, taker, EdgeKind::Handover), duration(steps) + 1e-6);
}

}  // namespace
}  // namespace twinsert::planning::detail
