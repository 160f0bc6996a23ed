// The clearance a joint path keeps: the continuous certificate (certifyClearance) and planArmMotion
// with RrtConnectOptions::clearance_m (issue 19: a path that grazed a part ended in a protective stop).
#include <gtest/gtest.h>

#include <algorithm>
#include <string>
#include <vector>

#include "test_support.hpp"
#include "twinsert/planning/motion.hpp"

namespace twinsert::planning {
namespace {

using core::Joint6;
using test::box;
using test::cell;
using test::leftLimits;
using test::poseAt;

// The smallest clearance of the left arm along the path, sampled finely (the reference the
// certificate must never exceed).
double sampledClearance(CollisionWorld& world, const std::vector<Joint6>& path, double step_rad = 2e-4) {
  double best = 1.0;
  for (size_t k = 0; k + 1 < path.size(); ++k) {
    const Joint6 d = path[k + 1] - path[k];
    const int n = std::max(1, static_cast<int>(d.cwiseAbs().maxCoeff() / step_rad));
    for (int i = 0; i <= n; ++i) {
      world.setArmJoints("left", path[k] + (static_cast<double>(i) / n) * d);
      const DistanceResult r = world.armClearance("left", std::max(best, 1e-6));
      if (r.found) best = std::min(best, r.distance);
    }
  }
  return best;
}

// Two poses over the table with a wall between them, 5 cm above the table.
struct WallScene {
  CollisionWorld world{cell()};
  Joint6 start, goal;
  WallScene() {
    const double top = cell().table.topHeight();
    start = test::solveTcp("left", poseAt({0.35, 0.05, top + 0.05}, test::approachDown()));
    goal = test::solveTcp("left", poseAt({0.35, 0.35, top + 0.05}, test::approachDown()));
    world.addPart("wall", {box({0.3, 0.02, 0.12})}, poseAt({0.35, 0.2, top + 0.061}));
  }
};

TEST(CollisionWorldClearance, PaddedCollisionAgreesWithTheDistance) {
  WallScene s;
  s.world.setArmJoints("left", s.start);
  const DistanceResult d = s.world.armClearance("left", 0.5);
  ASSERT_TRUE(d.found);
  ASSERT_GT(d.distance, 0.002);
  EXPECT_FALSE(s.world.inCollision());
  EXPECT_FALSE(s.world.inCollision(0.9 * d.distance));
  EXPECT_TRUE(s.world.inCollision(1.1 * d.distance)) << "closest pair " << d.object_a << " / " << d.object_b;
  EXPECT_THROW(s.world.inCollision(-1e-3), std::invalid_argument);
}

TEST(CollisionWorldClearance, SweepRadiusBoundsTheMotionOfEveryPoint) {
  CollisionWorld world(cell());
  const Joint6 q0 = cell().arm("left").home_q;
  world.setArmJoints("left", q0);
  const double R = world.sweepRadius("left");
  EXPECT_GT(R, 0.3);
  EXPECT_LT(R, 5.0);
  // A small change on every joint moves the TCP by less than R times the largest change.
  const core::ArmKinematics kin = cell().arm("left").kinematics();
  for (const double dq : {1e-3, 1e-2}) {
    Joint6 q = q0;
    for (int j = 0; j < 6; ++j) q[j] += (j % 2 ? -dq : dq);
    const double moved = (kin.tcpInWorld(q).translation() - kin.tcpInWorld(q0).translation()).norm();
    EXPECT_LT(moved, R * dq) << "dq " << dq;
  }
}

TEST(CertifyClearance, HoldsOnEveryConfigurationAndFailsAboveTheTrueClearance) {
  WallScene s;
  RrtConnectOptions options;
  options.seed = 3;
  const MotionPlanResult r = planArmMotion(s.world, "left", s.start, s.goal, leftLimits(), options);
  ASSERT_TRUE(r.success) << r.failure_reason;
  const double sampled = sampledClearance(s.world, r.path);
  ASSERT_GT(sampled, 0.0);
  // Below the true clearance (less the certificate's own minimum step) it holds ...
  const ClearanceCertificate low = certifyClearance(s.world, "left", r.path, 0.0);
  EXPECT_TRUE(low.certified) << low.failure_reason;
  EXPECT_LE(low.min_clearance_m, sampled + 1e-9);
  // ... and above it, it must fail, naming where.
  const ClearanceCertificate high = certifyClearance(s.world, "left", r.path, sampled + 1e-3);
  EXPECT_FALSE(high.certified);
  EXPECT_NE(high.failure_reason.find("segment"), std::string::npos) << high.failure_reason;
  EXPECT_THROW(certifyClearance(s.world, "left", r.path, -1.0), std::invalid_argument);
}

TEST(PlanArmMotion, KeepsTheRequestedClearanceAroundAnObstacle) {
  WallScene s;
  RrtConnectOptions plain;
  plain.seed = 5;
  RrtConnectOptions kept = plain;
  kept.clearance_m = 0.01;
  const MotionPlanResult a = planArmMotion(s.world, "left", s.start, s.goal, leftLimits(), plain);
  const MotionPlanResult b = planArmMotion(s.world, "left", s.start, s.goal, leftLimits(), kept);
  ASSERT_TRUE(a.success) << a.failure_reason;
  ASSERT_TRUE(b.success) << b.failure_reason;
  EXPECT_EQ(a.certified_clearance_m, 0.0);
  // Half the search's clearance: 10 mm, or half the endpoints' clearance where that is less.
  double ends = 1.0;
  for (const Joint6& q : {s.start, s.goal}) {
    s.world.setArmJoints("left", q);
    const DistanceResult d = s.world.armClearance("left", 1.0);
    if (d.found) ends = std::min(ends, d.distance);
  }
  EXPECT_NEAR(b.certified_clearance_m, std::min(0.005, 0.25 * ends), 1e-9);
  EXPECT_GT(b.certified_clearance_m, 0.001);
  EXPECT_GE(sampledClearance(s.world, b.path), b.certified_clearance_m);
  EXPECT_GT(sampledClearance(s.world, b.path), sampledClearance(s.world, a.path))
      << "the plain plan should hug the wall closer than the one that keeps a clearance";
  EXPECT_EQ(validateJointPath(s.world, "left", b.path, leftLimits()), "");
}

// The clearance belongs to the moving arm: the other arm parked 3 mm over the table (a hand
// holding a part at staging, in the planner) is no reason to fail. Before, every state of the
// left arm was invalid at the clearance and OMPL reported "Motion planning start tree could not be
// initialized" (rj45 table seeds 9441-9446).
TEST(PlanArmMotion, TheOtherArmStandingCloseToTheTableDoesNotBlockTheMotion) {
  WallScene s;
  const double top = cell().table.topHeight();
  DistanceResult right;
  for (double h = 0.05; h > 0.0; h -= 0.001) {
    s.world.setArmJoints("right", test::solveTcp("right", poseAt({0.35, -0.25, top + h}, test::approachDown())));
    right = s.world.armClearance("right", 0.05);
    if (right.found && right.distance < 0.004) break;
  }
  ASSERT_TRUE(right.found);
  ASSERT_LT(right.distance, 0.004);
  ASSERT_FALSE(s.world.inCollision());
  RrtConnectOptions kept;
  kept.seed = 5;
  kept.clearance_m = 0.01;
  const MotionPlanResult r = planArmMotion(s.world, "left", s.start, s.goal, leftLimits(), kept);
  ASSERT_TRUE(r.success) << r.failure_reason;
  EXPECT_GT(r.certified_clearance_m, 0.001);
  EXPECT_GE(sampledClearance(s.world, r.path), r.certified_clearance_m);
}

TEST(PlanArmMotion, ClearanceIsCappedByWhatTheEndpointsHave) {
  WallScene s;
  // The table is a few centimetres below both ends: asking for 50 mm keeps half of what they have.
  double ends = 1.0;
  for (const Joint6& q : {s.start, s.goal}) {
    s.world.setArmJoints("left", q);
    const DistanceResult d = s.world.armClearance("left", 1.0);
    ASSERT_TRUE(d.found);
    ends = std::min(ends, d.distance);
  }
  ASSERT_LT(ends, 0.1);
  RrtConnectOptions kept;
  kept.clearance_m = 0.05;
  const MotionPlanResult r = planArmMotion(s.world, "left", s.start, s.goal, leftLimits(), kept);
  ASSERT_TRUE(r.success) << r.failure_reason;
  EXPECT_NEAR(r.certified_clearance_m, 0.25 * ends, 1e-9);
  EXPECT_GE(sampledClearance(s.world, r.path), r.certified_clearance_m);
  RrtConnectOptions bad;
  bad.clearance_m = 0.1;
  EXPECT_THROW((void)planArmMotion(s.world, "left", s.start, s.goal, leftLimits(), bad), std::invalid_argument);
}

}  // namespace
}  // namespace twinsert::planning
