#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "test_support.hpp"
#include "twinsert/planning/motion.hpp"

namespace twinsert::planning {
namespace {

using core::Joint6;
using core::Pose;
using test::cell;
using test::leftLimits;
using test::poseAt;

double distanceToSegment(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const Eigen::Vector3d ab = b - a;
  const double s = std::clamp((p - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0);
  return (a + s * ab - p).norm();
}

TEST(PlanLinearMove, RetreatStaysOnTheLine) {
  CollisionWorld world(cell());
  const core::ArmKinematics kin = cell().arm("left").kinematics();
  const double top = cell().table.topHeight();
  const Pose grasp = poseAt({0.35, 0.2, top + 0.03}, test::approachDown());
  const Joint6 q_grasp = test::solveTcp("left", grasp);
  Pose retreat = grasp;
  retreat.translation().z() += 0.10;
  const LinearMoveResult r = planLinearMove(kin, q_grasp, retreat, leftLimits(), &world, "left");
  ASSERT_TRUE(r.success) << r.failure_reason;
  EXPECT_TRUE(r.failure_reason.empty());
  EXPECT_EQ(r.path.size(), 51u);  // 100 mm in 2 mm steps
  EXPECT_EQ(r.path.front(), q_grasp);
  for (const Joint6& q : r.path) {
    const Pose T = kin.tcpInWorld(q);
    EXPECT_LE(distanceToSegment(T.translation(), grasp.translation(), retreat.translation()), 1e-4);
    EXPECT_LE(core::poseError(T, grasp).rotation_rad, 1e-6);
  }
  const core::PoseError end = core::poseError(kin.tcpInWorld(r.path.back()), retreat);
  EXPECT_LT(end.translation_m, 1e-9);
  EXPECT_LT(end.rotation_rad, 1e-9);
  EXPECT_EQ(validateJointPath(world, "left", r.path, leftLimits()), "");
}

TEST(PlanLinearMove, RotatesInSmallSteps) {
  const core::ArmKinematics kin = cell().arm("left").kinematics();
  const double top = cell().table.topHeight();
  const Pose a = poseAt({0.35, 0.2, top + 0.1}, test::approachDown());
  const Pose b = poseAt({0.35, 0.2, top + 0.1},
                        Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()).toRotationMatrix() * test::approachDown());
  const LinearMoveResult r = planLinearMove(kin, test::solveTcp("left", a), b, leftLimits());
  ASSERT_TRUE(r.success) << r.failure_reason;
  EXPECT_EQ(r.path.size(), 10u);  // 0.3 rad in steps of at most 2 degrees: 9 steps
  EXPECT_LT(core::poseError(kin.tcpInWorld(r.path.back()), b).rotation_rad, 1e-9);
}

TEST(PlanLinearMove, FailsOutsideReach) {
  const core::ArmKinematics kin = cell().arm("left").kinematics();
  const double top = cell().table.topHeight();
  const Pose a = poseAt({0.35, 0.2, top + 0.1}, test::approachDown());
  const Pose far = poseAt({1.2, 0.2, top + 0.1}, test::approachDown());
  const Joint6 qa = test::solveTcp("left", a);
  // Stepping out of reach, the elbow straightens and the arm passes the elbow singularity (the
  // joint rates blow up) before IK has no solution at all: either reason is a failure.
  const LinearMoveResult r = planLinearMove(kin, qa, far, leftLimits());
  EXPECT_FALSE(r.success);
  EXPECT_TRUE(r.path.empty());
  EXPECT_TRUE(r.failure_reason.rfind("no IK solution at step ", 0) == 0 ||
              r.failure_reason.find("singularity") != std::string::npos)
      << r.failure_reason;
  // In one step (a coarse max_step_m) the goal itself is the first IK query.
  const LinearMoveResult one = planLinearMove(kin, qa, far, leftLimits(), nullptr, {}, 10.0);
  EXPECT_FALSE(one.success);
  EXPECT_EQ(one.failure_reason.rfind("no IK solution at step 1 of 1", 0), 0u) << one.failure_reason;
}

TEST(PlanLinearMove, FailsThroughTheWristSingularity) {
  const core::ArmKinematics kin = cell().arm("left").kinematics();
  // Two configurations on either side of sin(q5) = 0 with everything else equal: the straight
  // Cartesian line between them passes by the singularity, where q4 and q6 swing.
  Joint6 qa = cell().arm("left").home_q;
  qa[4] = 0.05;
  Joint6 qb = qa;
  qb[4] = -0.05;
  const LinearMoveResult r = planLinearMove(kin, qa, kin.tcpInWorld(qb), leftLimits());
  EXPECT_FALSE(r.success);
  EXPECT_NE(r.failure_reason.find("jumps"), std::string::npos) << r.failure_reason;
  EXPECT_NE(r.failure_reason.find("singularity"), std::string::npos) << r.failure_reason;
}

TEST(PlanLinearMove, FailsOnCollision) {
  CollisionWorld world(cell());
  const core::ArmKinematics kin = cell().arm("left").kinematics();
  const double top = cell().table.topHeight();
  const Pose high = poseAt({0.35, 0.2, top + 0.15}, test::approachDown());
  const Pose low = poseAt({0.35, 0.2, top - 0.02}, test::approachDown());  // into the table
  const LinearMoveResult r = planLinearMove(kin, test::solveTcp("left", high), low, leftLimits(), &world, "left");
  EXPECT_FALSE(r.success);
  EXPECT_EQ(r.failure_reason.rfind("collision at step ", 0), 0u) << r.failure_reason;
  EXPECT_NE(r.failure_reason.find("table"), std::string::npos) << r.failure_reason;
  EXPECT_EQ(world.armJoints("left"), cell().arm("left").home_q);  // restored
}

TEST(PlanLinearMove, RespectsTighterLimits) {
  const core::ArmKinematics kin = cell().arm("left").kinematics();
  const double top = cell().table.topHeight();
  const Pose a = poseAt({0.35, 0.2, top + 0.05}, test::approachDown());
  const Joint6 qa = test::solveTcp("left", a);
  Pose b = a;
  b.translation().x() += 0.1;
  const LinearMoveResult free_move = planLinearMove(kin, qa, b, leftLimits());
  ASSERT_TRUE(free_move.success) << free_move.failure_reason;
  // Limit the shoulder pan to where it starts, plus a hair toward wherever the move turns it.
  ArmJointLimits tight = leftLimits();
  const double q0_end = free_move.path.back()[0];
  if (q0_end > qa[0])
    tight.upper[0] = qa[0] + 1e-3;
  else
    tight.lower[0] = qa[0] - 1e-3;
  ASSERT_GT(std::abs(q0_end - qa[0]), 1e-2);
  const LinearMoveResult r = planLinearMove(kin, qa, b, tight);
  EXPECT_FALSE(r.success);
  EXPECT_NE(r.failure_reason.find("out of joint limits"), std::string::npos) << r.failure_reason;
  EXPECT_NE(r.failure_reason.find("joint 1 = "), std::string::npos) << r.failure_reason;
}

TEST(PlanLinearMove, RejectsBadArguments) {
  CollisionWorld world(cell());
  const core::ArmKinematics kin = cell().arm("left").kinematics();
  const Joint6 home = cell().arm("left").home_q;
  const Pose T = kin.tcpInWorld(home);
  EXPECT_THROW(planLinearMove(kin, home, T, leftLimits(), &world), std::invalid_argument);
  EXPECT_THROW(planLinearMove(kin, home, T, leftLimits(), nullptr, {}, 0.0), std::invalid_argument);
  EXPECT_THROW(planLinearMove(kin, home, T, leftLimits(), nullptr, {}, 0.002, -1.0), std::invalid_argument);
  const LinearMoveResult same = planLinearMove(kin, home, T, leftLimits());
  ASSERT_TRUE(same.success) << same.failure_reason;
  EXPECT_EQ(same.path.size(), 2u);  // one step to the (same) goal
}

}  // namespace
}  // namespace twinsert::planning
