#include <gtest/gtest.h>

#include <random>
#include <stdexcept>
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

struct Query {
  Joint6 start, goal;
};

// Collision-free start/goal pairs whose straight segment collides (the ones RRT has to solve).
std::vector<Query> hardQueries(CollisionWorld& world, size_t n, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::vector<Query> out;
  while (out.size() < n) {
    Query q{test::randomFree(world, "left", rng, leftLimits()), test::randomFree(world, "left", rng, leftLimits())};
    if (!world.checkArmSegment("left", q.start, q.goal, 0.02).collision_free) out.push_back(q);
  }
  return out;
}

TEST(PlanArmMotion, RandomQueriesGiveValidPaths) {
  CollisionWorld world(cell());  // right arm at home
  const Joint6 before = world.armJoints("left");
  std::mt19937_64 rng(11);
  int succeeded = 0, straight = 0;
  std::string failures;
  for (int k = 0; k < 20; ++k) {
    const Joint6 start = test::randomFree(world, "left", rng, leftLimits());
    const Joint6 goal = test::randomFree(world, "left", rng, leftLimits());
    world.setArmJoints("left", before);
    RrtConnectOptions options;
    options.seed = static_cast<std::uint64_t>(k + 1);
    const MotionPlanResult r = planArmMotion(world, "left", start, goal, leftLimits(), options);
    EXPECT_EQ(world.armJoints("left"), before) << "query " << k << ": the arm's configuration was not restored";
    if (!r.success) {
      EXPECT_FALSE(r.failure_reason.empty());
      EXPECT_TRUE(r.path.empty());
      failures += "query " + std::to_string(k) + ": " + r.failure_reason + "\n";
      continue;
    }
    ++succeeded;
    straight += r.path.size() == 2;
    EXPECT_TRUE(r.failure_reason.empty());
    ASSERT_GE(r.path.size(), 2u);
    EXPECT_EQ(r.path.front(), start);
    EXPECT_EQ(r.path.back(), goal);
    EXPECT_EQ(validateJointPath(world, "left", r.path, leftLimits()), "") << "query " << k;
    EXPECT_GE(r.planning_time_s, r.simplify_time_s);
  }
  EXPECT_GE(succeeded, 18) << failures;
  EXPECT_LT(straight, 20) << "every query was a straight line; the test would not exercise RRT";
}

TEST(PlanArmMotion, GoesAroundAnObstacle) {
  CollisionWorld world(cell());
  const double top = cell().table.topHeight();
  // Two grasp-like poses over the table with a wall between them.
  const Joint6 start = test::solveTcp("left", poseAt({0.35, 0.05, top + 0.05}, test::approachDown()));
  const Joint6 goal = test::solveTcp("left", poseAt({0.35, 0.35, top + 0.05}, test::approachDown()));
  world.addPart("wall", {box({0.3, 0.02, 0.12})}, poseAt({0.35, 0.2, top + 0.061}));
  world.setArmJoints("left", start);
  ASSERT_FALSE(world.inCollision()) << test::describe(world);
  world.setArmJoints("left", goal);
  ASSERT_FALSE(world.inCollision()) << test::describe(world);
  ASSERT_FALSE(world.checkArmSegment("left", start, goal, 0.02).collision_free)
      << "the straight line must collide for the test to mean something";
  const MotionPlanResult r = planArmMotion(world, "left", start, goal, leftLimits());
  ASSERT_TRUE(r.success) << r.failure_reason;
  EXPECT_GT(r.path.size(), 2u);
  EXPECT_EQ(validateJointPath(world, "left", r.path, leftLimits()), "");
}

TEST(PlanArmMotion, SolvesQueriesWhoseStraightLineHitsTheCell) {
  CollisionWorld world(cell());
  const auto queries = hardQueries(world, 3, 21);
  for (size_t k = 0; k < queries.size(); ++k) {
    RrtConnectOptions options;
    options.seed = 100 + k;
    const MotionPlanResult r = planArmMotion(world, "left", queries[k].start, queries[k].goal, leftLimits(), options);
    ASSERT_TRUE(r.success) << "query " << k << ": " << r.failure_reason;
    EXPECT_GT(r.path.size(), 2u);
    EXPECT_EQ(validateJointPath(world, "left", r.path, leftLimits()), "");
  }
}

TEST(PlanArmMotion, StraightLineIsReturnedDirectly) {
  CollisionWorld world(cell());
  const Joint6 home = cell().arm("left").home_q;
  Joint6 goal = home;
  goal[0] += 0.1;
  ASSERT_TRUE(world.checkArmSegment("left", home, goal, 0.02).collision_free);
  const MotionPlanResult r = planArmMotion(world, "left", home, goal, leftLimits());
  ASSERT_TRUE(r.success) << r.failure_reason;
  ASSERT_EQ(r.path.size(), 2u);
  EXPECT_EQ(r.path[0], home);
  EXPECT_EQ(r.path[1], goal);
}

TEST(PlanArmMotion, StartInCollisionNamesThePair) {
  CollisionWorld world(cell());
  const double top = cell().table.topHeight();
  const Joint6 below = test::solveTcp("left", poseAt({0.35, 0.2, top - 0.01}, test::approachDown()));
  const MotionPlanResult r = planArmMotion(world, "left", below, cell().arm("left").home_q, leftLimits());
  EXPECT_FALSE(r.success);
  EXPECT_TRUE(r.path.empty());
  EXPECT_EQ(r.failure_reason.rfind("start configuration in collision: ", 0), 0u) << r.failure_reason;
  EXPECT_NE(r.failure_reason.find("left/"), std::string::npos) << r.failure_reason;
  EXPECT_NE(r.failure_reason.find("table"), std::string::npos) << r.failure_reason;
}

TEST(PlanArmMotion, GoalOutOfLimitsNamesTheJoint) {
  CollisionWorld world(cell());
  Joint6 goal = cell().arm("left").home_q;
  goal[2] = 3.5;  // the elbow is limited to ±π
  const MotionPlanResult r = planArmMotion(world, "left", cell().arm("left").home_q, goal, leftLimits());
  EXPECT_FALSE(r.success);
  EXPECT_EQ(r.failure_reason.rfind("goal configuration out of joint limits: joint 3 = 3.5 rad", 0), 0u)
      << r.failure_reason;
}

TEST(PlanArmMotion, UnreachableGoalFailsFast) {
  CollisionWorld world(cell());
  const double top = cell().table.topHeight();
  const Joint6 goal = test::solveTcp("left", poseAt({0.35, 0.2, top + 0.05}, test::approachDown()));
  // A block enclosing the goal's gripper: the goal itself collides.
  world.addPart("block", {box({0.12, 0.12, 0.12})}, poseAt({0.35, 0.2, top + 0.08}));
  const MotionPlanResult r = planArmMotion(world, "left", cell().arm("left").home_q, goal, leftLimits());
  EXPECT_FALSE(r.success);
  EXPECT_EQ(r.failure_reason.rfind("goal configuration in collision: ", 0), 0u) << r.failure_reason;
  EXPECT_NE(r.failure_reason.find("block"), std::string::npos) << r.failure_reason;
  EXPECT_LT(r.planning_time_s, 0.05);
}

TEST(PlanArmMotion, ReportsTimeout) {
  CollisionWorld world(cell());
  const auto queries = hardQueries(world, 1, 31);
  RrtConnectOptions options;
  options.time_budget_s = 1e-6;  // ends before the first RRT iteration
  const MotionPlanResult r = planArmMotion(world, "left", queries[0].start, queries[0].goal, leftLimits(), options);
  EXPECT_FALSE(r.success);
  EXPECT_EQ(r.failure_reason, "no path found within 1e-06 s");
}

TEST(PlanArmMotion, SameSeedGivesTheSamePath) {
  CollisionWorld world(cell());
  const auto queries = hardQueries(world, 2, 41);
  RrtConnectOptions options;
  options.seed = 5;
  const MotionPlanResult a = planArmMotion(world, "left", queries[0].start, queries[0].goal, leftLimits(), options);
  // Calls in between (another query, another seed) must not leak state into the next one.
  RrtConnectOptions other = options;
  other.seed = 6;
  const MotionPlanResult c = planArmMotion(world, "left", queries[0].start, queries[0].goal, leftLimits(), other);
  (void)planArmMotion(world, "left", queries[1].start, queries[1].goal, leftLimits(), other);
  const MotionPlanResult b = planArmMotion(world, "left", queries[0].start, queries[0].goal, leftLimits(), options);
  ASSERT_TRUE(a.success) << a.failure_reason;
  ASSERT_TRUE(b.success) << b.failure_reason;
  ASSERT_EQ(a.path.size(), b.path.size());
  for (size_t i = 0; i < a.path.size(); ++i) EXPECT_EQ(a.path[i], b.path[i]) << "state " << i;
  // Different seeds should explore differently (not a requirement, but a check that seeds act).
  if (c.success && c.path.size() == a.path.size()) {
    bool same = true;
    for (size_t i = 0; i < a.path.size(); ++i) same = same && a.path[i] == c.path[i];
    EXPECT_FALSE(same);
  }
}

TEST(PlanArmMotion, AvoidsAnAttachedPart) {
  CollisionWorld world(cell());
  CollisionWorld bare = world.clone();
  // A 30 cm rod held along the approach axis, sticking out beyond the fingertips.
  world.addPart("rod", {box({0.03, 0.03, 0.30})}, core::Pose::Identity());
  world.attachPart("rod", "left", poseAt({0.0, 0.0, 0.16}));
  // Free pairs (with the rod) whose straight line is free for the bare arm but not with the rod.
  std::mt19937_64 rng(51);
  std::vector<Query> queries;
  for (int tries = 0; queries.size() < 3 && tries < 20000; ++tries) {
    Query q{test::randomFree(world, "left", rng, leftLimits()), test::randomFree(world, "left", rng, leftLimits())};
    if (bare.checkArmSegment("left", q.start, q.goal, 0.02).collision_free &&
        !world.checkArmSegment("left", q.start, q.goal, 0.02).collision_free)
      queries.push_back(q);
  }
  ASSERT_EQ(queries.size(), 3u) << "test set-up: no query where only the rod collides";
  for (size_t k = 0; k < queries.size(); ++k) {
    const MotionPlanResult r = planArmMotion(world, "left", queries[k].start, queries[k].goal, leftLimits());
    ASSERT_TRUE(r.success) << "query " << k << ": " << r.failure_reason;
    EXPECT_GT(r.path.size(), 2u);
    EXPECT_EQ(validateJointPath(world, "left", r.path, leftLimits()), "") << "query " << k;
  }
}

TEST(PlanArmMotion, RejectsBadArguments) {
  CollisionWorld world(cell());
  const Joint6 home = cell().arm("left").home_q;
  RrtConnectOptions bad;
  bad.time_budget_s = 0.0;
  EXPECT_THROW(planArmMotion(world, "left", home, home, leftLimits(), bad), std::invalid_argument);
  bad = {};
  bad.check_step_rad = -1.0;
  EXPECT_THROW(planArmMotion(world, "left", home, home, leftLimits(), bad), std::invalid_argument);
  EXPECT_THROW(planArmMotion(world, "middle", home, home, leftLimits()), std::invalid_argument);
}

TEST(ValidateJointPath, ReportsLimitsAndCollisions) {
  CollisionWorld world(cell());
  const double top = cell().table.topHeight();
  const Joint6 above = test::solveTcp("left", poseAt({0.35, 0.2, top + 0.05}, test::approachDown()));
  const Joint6 below = test::solveTcp("left", poseAt({0.35, 0.2, top - 0.01}, test::approachDown()));
  EXPECT_EQ(validateJointPath(world, "left", {above}, leftLimits()), "");
  EXPECT_EQ(validateJointPath(world, "left", {}, leftLimits()), "empty path");
  const std::string hit = validateJointPath(world, "left", {above, below}, leftLimits());
  EXPECT_EQ(hit.rfind("segment 0-1 in collision", 0), 0u) << hit;
  EXPECT_NE(hit.find("table"), std::string::npos) << hit;
  Joint6 out = above;
  out[3] = 7.0;
  const std::string limit = validateJointPath(world, "left", {above, out}, leftLimits());
  EXPECT_EQ(limit.rfind("state 1 out of joint limits: joint 4 = 7 rad", 0), 0u) << limit;
}

TEST(ArmJointLimits, FromTheUrdf) {
  const ArmJointLimits l = armJointLimits(cell().arm("left"));
  EXPECT_DOUBLE_EQ(l.upper[0], 2.0 * M_PI);
  EXPECT_DOUBLE_EQ(l.lower[2], -M_PI);
  EXPECT_DOUBLE_EQ(l.max_velocity[0], M_PI);
  EXPECT_DOUBLE_EQ(l.max_velocity[5], 2.0 * M_PI);
  EXPECT_EQ(l.max_acceleration, Joint6::Constant(3.0));
  EXPECT_EQ(armJointLimits(cell().arm("left"), 1.4).max_acceleration, Joint6::Constant(1.4));
  EXPECT_THROW(armJointLimits(cell().arm("left"), 0.0), std::invalid_argument);
  EXPECT_THROW(armJointLimits(cell().arm("left"), -1.0), std::invalid_argument);
}

}  // namespace
}  // namespace twinsert::planning
