// The regrasp graph of a manifold job's mating part: its nodes reach their grasps, it is the same
// for the same seed, and the two ways it fails are told apart.
#include <gtest/gtest.h>

#include <random>

#include "part_problem_fixture.hpp"
#include "regrasp_graph.hpp"

namespace twinsert::planning::detail {
namespace {

using testing::PartProblemFixture;

double poseError(const core::Pose& a, const core::Pose& b) {
  return (a.translation() - b.translation()).norm() + (a.linear() - b.linear()).norm();
}

GraphBuild buildFor(PartProblemFixture& f, const PartProblem& P, std::uint64_t seed = 7) {
  std::mt19937_64 rng(seed);
  return RegraspGraphBuilder(*f.jp, P, rng, 0).build();
}

TEST(RegraspGraph, EveryNodeReachesItsGraspAndTheGoalNodesReachTheAssembly) {
  PartProblemFixture f(9001);
  const GraphBuild b = buildFor(f, f.problem);
  ASSERT_EQ(b.failure, PartFailure::None) << b.failure_reason;
  const RegraspGraph& G = b.graph;
  ASSERT_FALSE(G.nodes_at_pose[0].empty());
  int handover_nodes = 0, goal_nodes = 0, table_nodes = 0;
  for (int n = 0; n < static_cast<int>(G.nodes.size()); ++n) {
    const Node& node = G.node(n);
    const core::ArmKinematics& kin = f.impl.kinematics[static_cast<size_t>(node.arm)];
    const core::Pose T_tcp = G.poseOf(n).T_world_part * G.grasp(n).T_part_tcp;
    EXPECT_LT(poseError(kin.tcpInWorld(node.q_grasp), T_tcp), 1e-6) << n;
    switch (G.poseOf(n).kind) {
      case PoseKind::Initial:
      case PoseKind::Placement: {
        ++table_nodes;
        const core::Pose lifted = translated(T_tcp, Eigen::Vector3d(0, 0, f.options.lift_distance_m));
        EXPECT_LT(poseError(kin.tcpInWorld(node.q_lift), lifted), 1e-6) << n;
        EXPECT_LT(poseError(kin.tcpInWorld(node.q_pre), backedOff(T_tcp, f.options.approach_distance_m)), 1e-6) << n;
        break;
      }
      case PoseKind::Handover:
        ++handover_nodes;
        EXPECT_LT(poseError(kin.tcpInWorld(node.q_pre), backedOff(T_tcp, f.options.approach_distance_m)), 1e-6) << n;
        break;
      case PoseKind::Goal:
        ++goal_nodes;
        EXPECT_EQ(node.arm, 1);  // the problem's goal arm
        ASSERT_FALSE(node.descent.empty());
        EXPECT_LT(poseError(kin.tcpInWorld(node.descent.back()), f.frames.T_pre * G.grasp(n).T_part_tcp), 1e-4);
        EXPECT_LT(poseError(kin.tcpInWorld(node.q_inserted), f.frames.T_assembled * G.grasp(n).T_part_tcp), 1e-4);
        break;
    }
  }
  EXPECT_GT(table_nodes, 0);
  EXPECT_GT(handover_nodes, 0);
  EXPECT_GT(goal_nodes, 0);
  for (int n = 0; n < static_cast<int>(G.nodes.size()); ++n) {
    const auto& same = G.nodes_of_grasp.at({G.node(n).grasp, G.node(n).arm});
    EXPECT_NE(std::find(same.begin(), same.end(), n), same.end());
  }
}

TEST(RegraspGraph, TheSameSeedBuildsTheSameGraphAndAnotherSeedSamplesOtherPoses) {
  PartProblemFixture f(9002);
  const GraphBuild a = buildFor(f, f.problem, 11), b = buildFor(f, f.problem, 11), c = buildFor(f, f.problem, 12);
  ASSERT_EQ(a.failure, PartFailure::None) << a.failure_reason;
  ASSERT_EQ(a.graph.poses.size(), b.graph.poses.size());
  ASSERT_EQ(a.graph.nodes.size(), b.graph.nodes.size());
  for (size_t i = 0; i < a.graph.poses.size(); ++i) {
    EXPECT_EQ(a.graph.poses[i].name, b.graph.poses[i].name);
    EXPECT_TRUE(a.graph.poses[i].T_world_part.isApprox(b.graph.poses[i].T_world_part, 0.0));
  }
  for (size_t i = 0; i < a.graph.nodes.size(); ++i) {
    EXPECT_EQ(a.graph.nodes[i].grasp, b.graph.nodes[i].grasp);
    EXPECT_EQ(a.graph.nodes[i].q_grasp, b.graph.nodes[i].q_grasp);
  }
  ASSERT_GT(c.graph.poses.size(), 1u);
  EXPECT_FALSE(c.graph.poses[1].T_world_part.isApprox(a.graph.poses[1].T_world_part, 1e-9));
}

TEST(RegraspGraph, APartOutOfReachFailsAtItsInitialPoseAndAGoalOutOfReachAtTheGoal) {
  PartProblemFixture f(9003);
  PartProblem far = f.problem;
  far.T_world_initial.translation() += Eigen::Vector3d(1.5, 0.0, 0.0);
  const GraphBuild a = buildFor(f, far);
  EXPECT_EQ(a.failure, PartFailure::InitialPoseUnreachable);
  EXPECT_NE(a.failure_reason.find("at its initial pose"), std::string::npos) << a.failure_reason;
  PartProblem high = f.problem;
  for (core::Pose* T : {&high.T_world_goal, &high.T_world_preassembly, &high.T_world_assembled})
    T->translation() += Eigen::Vector3d(0.0, 0.0, 1.5);
  const GraphBuild b = buildFor(f, high);
  EXPECT_EQ(b.failure, PartFailure::GoalUnreachable);
  EXPECT_NE(b.failure_reason.find("at its goal pose"), std::string::npos) << b.failure_reason;
}

}  // namespace
}  // namespace twinsert::planning::detail
