// The grasp-sequence search on small hand-made regrasp graphs: cheapest path, the perpendicular
// handover rule, deleted edges, handover checks, and the goal arm.
#include <gtest/gtest.h>

#include <set>
#include <utility>
#include <vector>

#include "grasp_sequence_search.hpp"

namespace twinsert::planning::detail {
namespace {

Grasp graspClosingAlong(const Eigen::Vector3d& closing_axis) {
  Grasp g;
  g.T_part_tcp = core::Pose::Identity();
  // Column 1 of the TCP frame is the closing axis; keep the frame right-handed.
  const Eigen::Vector3d y = closing_axis.normalized();
  const Eigen::Vector3d z = y.unitOrthogonal();
  g.T_part_tcp.linear() << y.cross(z), y, z;
  return g;
}

// Poses: 0 initial (table), 1 and 2 handover poses in the air, 3 the goal. Grasps 0 and 2 close
// along x, grasp 1 along y.
struct Fixture {
  std::vector<Grasp> grasps{graspClosingAlong(Eigen::Vector3d::UnitX()), graspClosingAlong(Eigen::Vector3d::UnitY()),
                            graspClosingAlong(Eigen::Vector3d::UnitX())};
  RegraspGraph G;
  std::set<std::pair<int, int>> deleted;
  SearchRules rules;
  int handover_checks = 0;
  std::set<std::pair<int, int>> blocked_handovers;

  Fixture() {
    G.grasps = &grasps;
    G.poses = {{PoseKind::Initial, core::Pose::Identity(), "initial", 0},
               {PoseKind::Handover, core::Pose::Identity(), "handover 1", -1},
               {PoseKind::Handover, core::Pose::Identity(), "handover 2", -1},
               {PoseKind::Goal, core::Pose::Identity(), "goal", -1}};
    add(0, 0, 0);  // 0: left takes grasp 0 on the table
    add(1, 0, 0);  // 1: carried to handover 1
    add(1, 1, 1);  // 2: right takes it with grasp 1 (perpendicular to grasp 0)
    add(2, 0, 0);  // 3: or to handover 2
    add(2, 2, 1);  // 4: right takes it with grasp 2 (parallel to grasp 0)
    add(3, 1, 1);  // 5: goal with grasp 1
    add(3, 2, 1);  // 6: goal with grasp 2
    add(3, 0, 0);  // 7: goal held by the left arm without a handover
    G.index();
    rules.perpendicular_min_rad = 1.3;
    rules.goal_arm_mask = 1 << 1;  // the right arm ends the job
  }
  void add(int pose, int grasp, int arm) {
    Node n;
    n.pose = pose;
    n.grasp = grasp;
    n.arm = arm;
    G.nodes.push_back(n);
  }
  SearchPath find(const EdgeCost& cost) {
    return findGraspSequence(G, deleted, rules, cost, [&](int giver, int taker) {
      ++handover_checks;
      return !blocked_handovers.count({giver, taker});
    });
  }
};

// Unit costs, except that handover 2 is cheaper than handover 1.
double cost(int from, int to, EdgeKind kind) {
  (void)from;
  if (kind == EdgeKind::Transfer && to == 1) return 3.0;
  return 1.0;
}

TEST(GraspSequenceSearch, FindsTheCheapestPathThroughAHandover) {
  Fixture f;
  const SearchPath p = f.find(cost);
  ASSERT_TRUE(p.found);
  EXPECT_EQ(p.nodes, (std::vector<int>{0, 3, 4, 6}));
}

TEST(GraspSequenceSearch, APerpendicularHandoverIsTakenWhenRequiredEvenAtACost) {
  Fixture f;
  f.rules.need_perpendicular = true;
  const SearchPath p = f.find(cost);
  ASSERT_TRUE(p.found);
  EXPECT_EQ(p.nodes, (std::vector<int>{0, 1, 2, 5}));
  EXPECT_GE(f.G.closingAngle(1, 2), f.rules.perpendicular_min_rad);
}

TEST(GraspSequenceSearch, DeletedEdgesAndBlockedHandoversAreAvoided) {
  Fixture f;
  f.deleted.insert({3, 4});
  SearchPath p = f.find(cost);
  ASSERT_TRUE(p.found);
  EXPECT_EQ(p.nodes, (std::vector<int>{0, 1, 2, 5}));
  Fixture g;
  g.blocked_handovers.insert({3, 4});
  g.blocked_handovers.insert({1, 2});
  EXPECT_FALSE(g.find(cost).found);
  EXPECT_EQ(g.handover_checks, 2);
}

TEST(GraspSequenceSearch, OnlyAnAllowedArmEndsThePath) {
  Fixture f;
  f.rules.goal_arm_mask = 1 << 0;  // the left arm: node 7, no handover needed
  const SearchPath p = f.find(cost);
  ASSERT_TRUE(p.found);
  EXPECT_EQ(p.nodes, (std::vector<int>{0, 7}));
  // Required to hand over perpendicularly, the left arm gets the part back from the right.
  f.rules.need_perpendicular = true;
  const SearchPath back = f.find(cost);
  ASSERT_TRUE(back.found);
  EXPECT_EQ(back.nodes, (std::vector<int>{0, 1, 2, 1, 7}));
  f.rules.goal_arm_mask = 0;
  EXPECT_FALSE(f.find(cost).found);
}

TEST(GraspSequenceSearch, AHandoverIsCheckedOnlyWhenItCouldImproveADistance) {
  Fixture f;
  // Handover 1 costs so much that its handover can never beat the path through handover 2.
  const SearchPath p = f.find([](int from, int to, EdgeKind kind) {
    (void)from;
    return kind == EdgeKind::Transfer && to == 1 ? 100.0 : 1.0;
  });
  ASSERT_TRUE(p.found);
  EXPECT_EQ(f.handover_checks, 1);  // 3 -> 4 only
}

TEST(GraspSequenceSearch, NoTransferReturnsToTheInitialPoseAndNothingLeavesTheGoal) {
  Fixture f;
  // A second initial-pose node for grasp 0 would be a transfer back; and a node after the goal is
  // unreachable by construction: the path found must start at pose 0 and end at its first goal.
  const SearchPath p = f.find(cost);
  ASSERT_TRUE(p.found);
  EXPECT_EQ(f.G.node(p.nodes.front()).pose, 0);
  for (size_t i = 1; i < p.nodes.size(); ++i) EXPECT_NE(f.G.node(p.nodes[i]).pose, 0);
  EXPECT_TRUE(f.G.isGoal(f.G.node(p.nodes.back()).pose));
  for (size_t i = 0; i + 1 < p.nodes.size(); ++i) EXPECT_FALSE(f.G.isGoal(f.G.node(p.nodes[i]).pose));
}

}  // namespace
}  // namespace twinsert::planning::detail
