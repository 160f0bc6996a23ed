#include "twinsert/planning/collision_world.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <new>
#include <random>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "allocation_counter.hpp"
#include "twinsert/core/cell.hpp"

namespace twinsert::planning {
namespace {

using core::CollisionGeometry;
using core::GeometryType;
using core::Joint6;
using core::Pose;

const core::CellDescription& cell() {
  static const core::CellDescription c = core::loadCell(std::string(TWINSERT_ASSETS_DIR) + "/cells/dual_ur3.json");
  return c;
}

Pose poseAt(const Eigen::Vector3d& p, const Eigen::Matrix3d& R = Eigen::Matrix3d::Identity()) {
  Pose T = Pose::Identity();
  T.linear() = R;
  T.translation() = p;
  return T;
}

// TCP approach axis (z) pointing down, fingers closing along world y.
Eigen::Matrix3d approachDown() { return (Eigen::Matrix3d() << 1, 0, 0, 0, -1, 0, 0, 0, -1).finished(); }

Joint6 solveTcp(const std::string& arm, const Pose& T_world_tcp) {
  const auto& desc = cell().arm(arm);
  const auto solutions = desc.kinematics().solveTcp(T_world_tcp, desc.home_q);
  if (solutions.empty()) throw std::runtime_error("test set-up: no IK solution for arm " + arm);
  return solutions.front();
}

CollisionGeometry box(const Eigen::Vector3d& size, const Pose& T = Pose::Identity()) {
  CollisionGeometry g;
  g.type = GeometryType::Box;
  g.box_size = size;
  g.T_link_geometry = T;
  return g;
}

CollisionGeometry sphere(double r, const Pose& T = Pose::Identity()) {
  CollisionGeometry g;
  g.type = GeometryType::Sphere;
  g.radius = r;
  g.T_link_geometry = T;
  return g;
}

CollisionGeometry cylinder(double r, double length, const Pose& T = Pose::Identity()) {
  CollisionGeometry g;
  g.type = GeometryType::Cylinder;
  g.radius = r;
  g.length = length;
  g.T_link_geometry = T;
  return g;
}

CollisionGeometry cubeHull(double edge) {
  CollisionGeometry g;
  g.type = GeometryType::ConvexHull;
  for (int c = 0; c < 8; ++c)
    g.hull_points.emplace_back((c & 1 ? 0.5 : -0.5) * edge, (c & 2 ? 0.5 : -0.5) * edge, (c & 4 ? 0.5 : -0.5) * edge);
  return g;
}

bool hasPair(const std::vector<CollisionPair>& pairs, const std::string& a, const std::string& b) {
  return std::any_of(pairs.begin(), pairs.end(), [&](const CollisionPair& p) {
    return (p.object_a == a && p.object_b == b) || (p.object_a == b && p.object_b == a);
  });
}

bool startsWith(const std::string& s, const std::string& prefix) { return s.rfind(prefix, 0) == 0; }

// Both TCPs pointing down at nearby points in the shared workspace, the left one on the right's
// side: the wrists and grippers cross.
struct Crossed {
  Joint6 left, right;
};
Crossed crossedArms() {
  return {solveTcp("left", poseAt({0.3, -0.03, 1.2}, approachDown())),
          solveTcp("right", poseAt({0.3, 0.03, 1.2}, approachDown()))};
}

TEST(CollisionWorld, NamesArmLinksFixturesAndTable) {
  CollisionWorld world(cell());
  const auto names = world.objectNames();
  for (const char* n :
       {"left/base_link", "left/forearm_link", "left/left_finger_link", "right/gripper_base_link", "torso", "table"}) {
    EXPECT_NE(std::find(names.begin(), names.end(), n), names.end()) << n;
  }
  // Links without collision geometry are no objects.
  EXPECT_EQ(std::find(names.begin(), names.end(), "left/tcp"), names.end());
  EXPECT_EQ(world.armNames(), (std::vector<std::string>{"left", "right"}));
}

TEST(CollisionWorld, HomePoseIsCollisionFree) {
  CollisionWorld world(cell());
  EXPECT_FALSE(world.inCollision());
  EXPECT_TRUE(world.collidingPairs().empty());
  const DistanceResult d = world.minimumDistance(1.0);
  ASSERT_TRUE(d.found);
  EXPECT_GT(d.distance, 0.0);
}

TEST(CollisionWorld, TcpPoseMatchesArmKinematics) {
  CollisionWorld world(cell());
  const Joint6 q = (Joint6() << 0.3, -1.2, 1.0, -0.5, 0.7, 0.2).finished();
  world.setArmJoints("left", q);
  const Pose expected = cell().arm("left").kinematics().tcpInWorld(q);
  EXPECT_LT((world.tcpPose("left").matrix() - expected.matrix()).norm(), 1e-9);
}

TEST(CollisionWorld, CrossedArmsCollideLeftWithRight) {
  CollisionWorld world(cell());
  const Crossed c = crossedArms();
  // Each arm alone at its pose is free: the collision found below is between the arms.
  ASSERT_FALSE(world.dualArmInCollision(c.left, cell().arm("right").home_q));
  ASSERT_FALSE(world.dualArmInCollision(cell().arm("left").home_q, c.right));

  EXPECT_TRUE(world.dualArmInCollision(c.left, c.right));
  const auto pairs = world.collidingPairs();
  ASSERT_FALSE(pairs.empty());
  for (const auto& p : pairs) {
    EXPECT_TRUE(startsWith(p.object_a, "left/")) << p.object_a;
    EXPECT_TRUE(startsWith(p.object_b, "right/")) << p.object_b;
  }
  EXPECT_TRUE(hasPair(pairs, "left/gripper_base_link", "right/gripper_base_link"));
  const DistanceResult d = world.minimumDistance(0.1);
  ASSERT_TRUE(d.found);
  EXPECT_LT(d.distance, 0.0);
}

TEST(CollisionWorld, GripperBelowTableTopHitsTable) {
  CollisionWorld world(cell());
  const double top = cell().table.topHeight();
  const Joint6 above = solveTcp("left", poseAt({0.35, 0.2, top + 0.05}, approachDown()));
  const Joint6 below = solveTcp("left", poseAt({0.35, 0.2, top - 0.01}, approachDown()));
  world.setArmJoints("left", above);
  EXPECT_FALSE(world.inCollision());
  world.setArmJoints("left", below);
  EXPECT_TRUE(world.inCollision());
  const auto pairs = world.collidingPairs();
  ASSERT_FALSE(pairs.empty());
  for (const auto& p : pairs) EXPECT_EQ(p.object_b, "table") << p.object_a;
  EXPECT_TRUE(hasPair(pairs, "left/left_finger_link", "table"));
  EXPECT_TRUE(hasPair(pairs, "left/right_finger_link", "table"));
}

// A motion's clearance is the moving arm's: the other arm standing 5 mm over the table does not
// make every state of the first invalid (it did: RRT-connect's start tree could not be
// initialised, and the motion failed).
TEST(CollisionWorld, AnArmsClearanceIgnoresWhatStandsStillWithoutIt) {
  CollisionWorld world(cell());
  const double top = cell().table.topHeight();
  // Down in 1 mm steps until the right hand is within 6 mm of the table, not touching it.
  DistanceResult right;
  for (double h = 0.05; h > 0.0; h -= 0.001) {
    world.setArmJoints("right", solveTcp("right", poseAt({0.35, -0.2, top + h}, approachDown())));
    right = world.armClearance("right", 0.05);
    if (right.found && right.distance < 0.006) break;
  }
  ASSERT_TRUE(right.found);
  ASSERT_LT(right.distance, 0.006);
  ASSERT_FALSE(world.inCollision());
  world.setArmJoints("left", cell().arm("left").home_q);
  const DistanceResult left = world.armClearance("left", 0.05);
  const double left_distance = left.found ? left.distance : 0.05;
  ASSERT_GT(left_distance, right.distance + 0.002);
  // A clearance the left arm has and the right arm lacks.
  const double c = 0.5 * (left_distance + right.distance);
  EXPECT_TRUE(world.inCollision(c));              // every pair at the clearance
  EXPECT_TRUE(world.armInCollision("right", c));  // the arm near the table
  EXPECT_FALSE(world.armInCollision("left", c));  // the other arm, free
  const Joint6 home = cell().arm("left").home_q, q_right = world.armJoints("right");
  EXPECT_TRUE(world.checkArmSegment("left", home, home, 0.01, c).collision_free);
  EXPECT_FALSE(world.checkArmSegment("right", q_right, q_right, 0.01, c).collision_free);
  // In contact, every pair counts whatever the arm.
  world.setArmJoints("right", solveTcp("right", poseAt({0.35, -0.2, top - 0.01}, approachDown())));
  ASSERT_TRUE(world.inCollision());
  EXPECT_TRUE(world.armInCollision("left", 0.0));
  EXPECT_TRUE(world.armInCollision("left", c));
  EXPECT_THROW((void)world.armInCollision("middle", 0.01), std::invalid_argument);
  EXPECT_THROW((void)world.armInCollision("left", -1.0), std::invalid_argument);
}

TEST(CollisionWorld, AttachedPartMovesWithGripperAndCollidesWhereItIsCarried) {
  CollisionWorld world(cell());
  const double top = cell().table.topHeight();
  // A 10 cm rod held between the fingers, sticking out 6 cm beyond the fingertips.
  world.addPart("rod", {box({0.02, 0.02, 0.10})}, poseAt({0.5, -0.3, top + 0.05}));
  const Pose T_tcp_rod = poseAt({0.0, 0.0, 0.035});
  world.attachPart("rod", "left", T_tcp_rod);
  EXPECT_EQ(world.attachedArm("rod"), std::optional<std::string>("left"));
  EXPECT_TRUE(world.isCollisionAllowed("rod", "left/left_finger_link"));
  EXPECT_TRUE(world.isCollisionAllowed("rod", "left/gripper_base_link"));
  EXPECT_FALSE(world.isCollisionAllowed("rod", "left/ft300_link"));
  EXPECT_FALSE(world.isCollisionAllowed("rod", "right/left_finger_link"));

  // Fingertips 15 mm above the table, the rod's end 45 mm below its top.
  const Joint6 q = solveTcp("left", poseAt({0.35, 0.2, top + 0.04}, approachDown()));
  world.setArmJoints("left", q);
  EXPECT_LT((world.partPose("rod").matrix() - (world.tcpPose("left") * T_tcp_rod).matrix()).norm(), 1e-12);
  EXPECT_TRUE(world.inCollision());
  EXPECT_EQ(world.collidingPairs().size(), 1u);
  EXPECT_TRUE(hasPair(world.collidingPairs(), "rod", "table"));

  // The same arm pose without the rod is free.
  world.detachPart("rod");
  EXPECT_FALSE(world.attachedArm("rod").has_value());
  world.setPartPose("rod", poseAt({0.5, -0.3, top + 0.05}));
  EXPECT_FALSE(world.inCollision());
  EXPECT_FALSE(world.isCollisionAllowed("rod", "left/left_finger_link"));

  // Carried higher, the rod clears the table; moving the arm moves the rod.
  world.attachPart("rod", "left", T_tcp_rod);
  const Joint6 q_high = solveTcp("left", poseAt({0.35, 0.2, top + 0.15}, approachDown()));
  world.setArmJoints("left", q_high);
  EXPECT_FALSE(world.inCollision());
  EXPECT_NEAR(world.partPose("rod").translation().z(), top + 0.15 - 0.035, 1e-9);
}

TEST(CollisionWorld, DetachedPartStaysWhereTheGripperLeftIt) {
  CollisionWorld world(cell());
  world.addPart("block", {box({0.03, 0.03, 0.03})}, Pose::Identity());
  world.attachPart("block", "right", Pose::Identity());
  const Pose T_world_tcp = world.tcpPose("right");
  world.detachPart("block");
  world.setArmJoints("right", (Joint6() << 0.0, -1.0, 1.0, 0.0, 1.0, 0.0).finished());
  EXPECT_LT((world.partPose("block").matrix() - T_world_tcp.matrix()).norm(), 1e-12);
}

TEST(CollisionWorld, PartRestingOnTableIsNoCollisionButTheArmHittingItIs) {
  CollisionWorld world(cell());
  const double top = cell().table.topHeight();
  // Sunk 1 mm into the table: still-object pairs are not checked.
  world.addPart("block", {box({0.06, 0.1, 0.06})}, poseAt({0.35, 0.2, top + 0.029}));
  EXPECT_FALSE(world.inCollision());
  // The gripper pushed 2 cm into the block's top, still 1 cm above the table.
  const Joint6 q = solveTcp("left", poseAt({0.35, 0.2, top + 0.059 + 0.025 - 0.02}, approachDown()));
  world.setArmJoints("left", q);
  const auto pairs = world.collidingPairs();
  ASSERT_FALSE(pairs.empty());
  for (const auto& p : pairs) EXPECT_EQ(p.object_b, "block") << p.object_a;
}

TEST(CollisionWorld, DefaultRulesAllowAdjacentAndGripperLinks) {
  CollisionWorld world(cell());
  // One moving joint apart.
  EXPECT_TRUE(world.isCollisionAllowed("left/shoulder_link", "left/upper_arm_link"));
  // Fixed joints do not count: wrist_3 - flange - ft300 - gripper base are one rigid body.
  EXPECT_TRUE(world.isCollisionAllowed("left/wrist_3_link", "left/gripper_base_link"));
  EXPECT_TRUE(world.isCollisionAllowed("left/wrist_2_link", "left/gripper_base_link"));
  // Only gripper joints between them.
  EXPECT_TRUE(world.isCollisionAllowed("left/left_finger_link", "left/right_finger_link"));
  EXPECT_TRUE(world.isCollisionAllowed("left/base_link", "torso"));
  EXPECT_TRUE(world.isCollisionAllowed("right/base_link", "torso"));
  // Two moving joints apart and not overlapping by construction (the URDF splits the wrist-1
  // housing between forearm and wrist_1_link): a folded wrist must be reported.
  EXPECT_FALSE(world.isCollisionAllowed("left/forearm_link", "left/wrist_2_link"));

  EXPECT_FALSE(world.isCollisionAllowed("left/upper_arm_link", "left/wrist_1_link"));
  EXPECT_FALSE(world.isCollisionAllowed("left/wrist_1_link", "left/left_finger_link"));
  EXPECT_FALSE(world.isCollisionAllowed("left/shoulder_link", "torso"));
  EXPECT_FALSE(world.isCollisionAllowed("left/forearm_link", "right/forearm_link"));
  EXPECT_FALSE(world.isCollisionAllowed("left/base_link", "right/base_link"));
  EXPECT_FALSE(world.isCollisionAllowed("left/left_finger_link", "table"));
}

TEST(CollisionWorld, AdjacentLinksOverlapButAreNeverReported) {
  CollisionWorld world(cell());
  // At home the shoulder and upper-arm housings overlap at their joint: the ACM is what hides it.
  ASSERT_FALSE(world.inCollision());
  world.forbidCollision("left/shoulder_link", "left/upper_arm_link");
  EXPECT_FALSE(world.isCollisionAllowed("left/shoulder_link", "left/upper_arm_link"));
  EXPECT_TRUE(hasPair(world.collidingPairs(), "left/shoulder_link", "left/upper_arm_link"));
  world.resetCollisionRule("left/shoulder_link", "left/upper_arm_link");
  EXPECT_FALSE(world.inCollision());

  // Over many random states no reported pair is an allowed one.
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-M_PI, M_PI);
  int states_in_collision = 0;
  for (int k = 0; k < 300; ++k) {
    Joint6 ql, qr;
    for (int i = 0; i < 6; ++i) {
      ql[i] = u(rng);
      qr[i] = u(rng);
    }
    world.setDualArmJoints(ql, qr);
    const auto pairs = world.collidingPairs();
    states_in_collision += !pairs.empty();
    EXPECT_EQ(!pairs.empty(), world.inCollision());
    for (const auto& p : pairs) EXPECT_FALSE(world.isCollisionAllowed(p.object_a, p.object_b)) << p.object_a;
  }
  EXPECT_GT(states_in_collision, 0);
}

TEST(CollisionWorld, YesNoAnswerAgreesWithSignedDistance) {
  // The yes/no query stops GJK early and skips EPA; the distance query runs both to the end.
  CollisionWorld world(cell());
  world.addPart("block", {box({0.04, 0.03, 0.05}), sphere(0.02, poseAt({0, 0, 0.03}))}, Pose::Identity());
  world.attachPart("block", "left", poseAt({0, 0, 0.02}));
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-M_PI, M_PI);
  int colliding = 0, free = 0;
  for (int k = 0; k < 400; ++k) {
    Joint6 ql, qr;
    for (int i = 0; i < 6; ++i) {
      ql[i] = u(rng);
      qr[i] = u(rng);
    }
    const bool hit = world.dualArmInCollision(ql, qr);
    const DistanceResult d = world.minimumDistance(0.01);
    if (d.found && std::abs(d.distance) < 1e-9) continue;  // touching: either answer is right
    EXPECT_EQ(hit, d.found && d.distance < 0.0) << "state " << k << ", distance " << d.distance;
    (hit ? colliding : free) += 1;
  }
  EXPECT_GT(colliding, 50);
  EXPECT_GT(free, 50);
}

TEST(CollisionWorld, UserAllowedPairIsNotReported) {
  CollisionWorld world(cell());
  const Crossed c = crossedArms();
  world.setDualArmJoints(c.left, c.right);
  const auto pairs = world.collidingPairs();
  ASSERT_GE(pairs.size(), 2u);
  world.allowCollision(pairs[0].object_b, pairs[0].object_a);  // order does not matter
  EXPECT_TRUE(world.isCollisionAllowed(pairs[0].object_a, pairs[0].object_b));
  const auto after = world.collidingPairs();
  EXPECT_EQ(after.size(), pairs.size() - 1);
  EXPECT_FALSE(hasPair(after, pairs[0].object_a, pairs[0].object_b));
  // Allowing every colliding pair leaves the state free.
  for (const auto& p : pairs) world.allowCollision(p.object_a, p.object_b);
  EXPECT_FALSE(world.inCollision());
  world.resetCollisionRule(pairs[0].object_a, pairs[0].object_b);
  EXPECT_TRUE(world.inCollision());
  EXPECT_EQ(world.collidingPairs().size(), 1u);
}

// ---- Distances against analytic values. A probe part held by the left arm against a free target
// part, every other pair allowed, the whole layout turned by an arbitrary rotation.
class PrimitiveDistance : public ::testing::Test {
 protected:
  PrimitiveDistance() : world_(cell()) {}

  // Places probe and target (pieces given in a common layout frame L) and returns the distance
  // query's result.
  DistanceResult measure(const CollisionGeometry& probe, const CollisionGeometry& target) {
    const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
    T_world_layout_ = poseAt({1.5, 1.5, 2.0}, R);  // far from the robot
    world_.addPart("probe", {probe}, Pose::Identity());
    world_.addPart("target", {target}, T_world_layout_);
    world_.attachPart("probe", "left", world_.tcpPose("left").inverse() * T_world_layout_);
    const auto names = world_.objectNames();
    for (size_t i = 0; i < names.size(); ++i)
      for (size_t j = i + 1; j < names.size(); ++j) world_.allowCollision(names[i], names[j]);
    world_.forbidCollision("probe", "target");
    return world_.minimumDistance(0.5);
  }
  Eigen::Vector3d inLayout(const Eigen::Vector3d& p_world) const { return T_world_layout_.inverse() * p_world; }

  CollisionWorld world_;
  Pose T_world_layout_ = Pose::Identity();
};

TEST_F(PrimitiveDistance, SphereSphere) {
  const Eigen::Vector3d c2 = Eigen::Vector3d(0.03, -0.04, 0.06);
  const DistanceResult d = measure(sphere(0.02), sphere(0.025, poseAt(c2)));
  ASSERT_TRUE(d.found);
  EXPECT_NEAR(d.distance, c2.norm() - 0.045, 1e-6);
  EXPECT_EQ(d.object_a, "probe");
  EXPECT_EQ(d.object_b, "target");
  EXPECT_NEAR(inLayout(d.point_a_world).norm(), 0.02, 1e-6);
  EXPECT_NEAR((inLayout(d.point_b_world) - c2).norm(), 0.025, 1e-6);
  EXPECT_NEAR((d.point_a_world - d.point_b_world).norm(), d.distance, 1e-6);
}

TEST_F(PrimitiveDistance, SpheresPenetrating) {
  const DistanceResult d = measure(sphere(0.02), sphere(0.03, poseAt({0.0, 0.045, 0.0})));
  ASSERT_TRUE(d.found);
  EXPECT_NEAR(d.distance, -0.005, 1e-6);
  EXPECT_TRUE(world_.inCollision());
}

TEST_F(PrimitiveDistance, BoxBoxFaceToFace) {
  // Probe 4 x 6 x 2 cm at the origin; target 5 x 3 x 8 cm above it, offset sideways but with the
  // faces overlapping in plan: gap between z = 0.01 and the target's bottom.
  const double gap = 0.0123;
  const DistanceResult d =
      measure(box({0.04, 0.06, 0.02}), box({0.05, 0.03, 0.08}, poseAt({0.01, -0.01, 0.01 + gap + 0.04})));
  ASSERT_TRUE(d.found);
  EXPECT_NEAR(d.distance, gap, 1e-6);
  EXPECT_NEAR(inLayout(d.point_a_world).z(), 0.01, 1e-6);
  EXPECT_NEAR(inLayout(d.point_b_world).z(), 0.01 + gap, 1e-6);
}

TEST_F(PrimitiveDistance, CylinderSideToBoxFace) {
  // Cylinder r 1.5 cm, 8 cm long, lying along x; box face 7.7 mm above its top line.
  const double gap = 0.0077;
  const Pose along_x =
      poseAt(Eigen::Vector3d::Zero(), Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()).toRotationMatrix());
  const DistanceResult d =
      measure(cylinder(0.015, 0.08, along_x), box({0.04, 0.04, 0.02}, poseAt({0.0, 0.0, 0.015 + gap + 0.01})));
  ASSERT_TRUE(d.found);
  EXPECT_NEAR(d.distance, gap, 1e-6);
}

TEST_F(PrimitiveDistance, CylinderCapToBoxFace) {
  const double gap = 0.021;
  const DistanceResult d =
      measure(cylinder(0.01, 0.05), box({0.1, 0.1, 0.01}, poseAt({0.02, 0.0, 0.025 + gap + 0.005})));
  ASSERT_TRUE(d.found);
  EXPECT_NEAR(d.distance, gap, 1e-6);
}

TEST_F(PrimitiveDistance, ConvexHullKeepsItsSizeDespiteTheMargin) {
  // A 4 cm cube given as hull points: Bullet adds the margin outside, the world shrinks it first.
  const double gap = 0.009;
  const DistanceResult d = measure(cubeHull(0.04), box({0.04, 0.04, 0.04}, poseAt({0.0, 0.0, 0.04 + gap})));
  ASSERT_TRUE(d.found);
  EXPECT_NEAR(d.distance, gap, 1e-6);
}

TEST_F(PrimitiveDistance, PyramidHullBaseToBoxFace) {
  // A square pyramid (its apex joins four faces) with its 6 cm base 4 mm above a box.
  CollisionGeometry pyramid;
  pyramid.type = GeometryType::ConvexHull;
  pyramid.hull_points = {
      {-0.03, -0.03, 0.0}, {0.03, -0.03, 0.0}, {0.03, 0.03, 0.0}, {-0.03, 0.03, 0.0}, {0.0, 0.0, 0.05}};
  const double gap = 0.004;
  const DistanceResult d = measure(pyramid, box({0.1, 0.1, 0.02}, poseAt({0.0, 0.0, -gap - 0.01})));
  ASSERT_TRUE(d.found);
  EXPECT_NEAR(d.distance, gap, 1e-6);
}

TEST_F(PrimitiveDistance, NothingWithinMaxDistance) {
  measure(sphere(0.01), sphere(0.01, poseAt({0.0, 0.0, 0.3})));
  EXPECT_FALSE(world_.minimumDistance(0.1).found);
  const DistanceResult d = world_.minimumDistance(0.5);
  ASSERT_TRUE(d.found);
  EXPECT_NEAR(d.distance, 0.28, 1e-6);
}

TEST(CollisionWorld, TableBoxTopIsTheTableTop) {
  CollisionWorld world(cell());
  const auto& table = cell().table;
  world.addPart("ball", {sphere(0.01)}, Pose::Identity());
  // Held 2.5 cm above a point of the top, off its centre.
  const Pose T_world_ball = poseAt(table.T_world_top * Eigen::Vector3d(0.2, -0.3, 0.025));
  world.attachPart("ball", "left", world.tcpPose("left").inverse() * T_world_ball);
  const auto names = world.objectNames();
  for (size_t i = 0; i < names.size(); ++i)
    for (size_t j = i + 1; j < names.size(); ++j) world.allowCollision(names[i], names[j]);
  world.forbidCollision("ball", "table");
  const DistanceResult d = world.minimumDistance(0.1);
  ASSERT_TRUE(d.found);
  EXPECT_NEAR(d.distance, 0.015, 1e-6);
  EXPECT_EQ(d.object_a, "table");  // objects keep their order: arm links, fixtures, table, parts
  EXPECT_EQ(d.object_b, "ball");
  EXPECT_NEAR(d.point_a_world.z(), table.topHeight(), 1e-6);
  EXPECT_NEAR(d.point_b_world.z(), table.topHeight() + 0.015, 1e-6);
}

TEST(CollisionWorld, CompoundPartCollidesThroughItsGap) {
  // A U-shaped part (three boxes): a probe in its slot is free, pushed into a wall it collides.
  CollisionWorld world(cell());
  const double top = cell().table.topHeight();
  world.addPart("fork",
                {box({0.08, 0.01, 0.04}, poseAt({0, 0.03, 0})), box({0.08, 0.01, 0.04}, poseAt({0, -0.03, 0})),
                 box({0.08, 0.07, 0.01}, poseAt({0, 0, -0.025}))},
                Pose::Identity());
  world.attachPart("fork", "left", poseAt({0.0, 0.0, 0.10}));
  world.setArmJoints("left", solveTcp("left", poseAt({0.35, 0.2, top + 0.2}, approachDown())));
  const Pose T_world_fork = world.partPose("fork");
  world.addPart("pin", {cylinder(0.01, 0.05)}, T_world_fork * poseAt({0, 0, 0.01}));
  EXPECT_FALSE(world.inCollision());
  world.setPartPose("pin", T_world_fork * poseAt({0, 0.022, 0.01}));
  EXPECT_TRUE(hasPair(world.collidingPairs(), "fork", "pin"));
}

// ---- Segments: the left arm's shoulder pan sweeps the arm through the torso side.
TEST(CollisionWorld, SegmentWithFreeEndsAndCollidingMiddleIsCaught) {
  CollisionWorld world(cell());
  const Joint6 home = cell().arm("left").home_q;
  Joint6 q_from = home, q_to = home;
  q_from[0] += 0.8;
  q_to[0] += 2.1;
  world.setArmJoints("left", q_from);
  ASSERT_FALSE(world.inCollision());
  world.setArmJoints("left", q_to);
  ASSERT_FALSE(world.inCollision());
  world.setArmJoints("left", 0.5 * (q_from + q_to));
  ASSERT_TRUE(world.inCollision());

  world.setArmJoints("left", home);
  const SegmentCheckResult r = world.checkArmSegment("left", q_from, q_to, 0.02);
  EXPECT_FALSE(r.collision_free);
  EXPECT_GT(r.first_collision_fraction, 0.0);
  EXPECT_LT(r.first_collision_fraction, 0.5);
  EXPECT_TRUE(startsWith(r.pair.object_a, "left/")) << r.pair.object_a;
  // The first colliding state: the one before it is free, it is not.
  const double step = 1.0 / std::ceil((q_to - q_from).cwiseAbs().maxCoeff() / 0.02);
  world.setArmJoints("left", q_from + (r.first_collision_fraction - step) * (q_to - q_from));
  EXPECT_FALSE(world.inCollision());
  world.setArmJoints("left", q_from + r.first_collision_fraction * (q_to - q_from));
  EXPECT_TRUE(world.inCollision());
  EXPECT_EQ(r.states_checked, static_cast<int>(std::lround(r.first_collision_fraction / step)) + 1);

  // The arm is back where it was before the call.
  world.setArmJoints("left", home);
  world.checkArmSegment("left", q_from, q_to, 0.02);
  EXPECT_LT((world.armJoints("left") - home).norm(), 1e-15);

  // A step wider than the segment checks only its two free ends.
  const SegmentCheckResult coarse = world.checkArmSegment("left", q_from, q_to, 2.0);
  EXPECT_TRUE(coarse.collision_free);
  EXPECT_EQ(coarse.states_checked, 2);
}

TEST(CollisionWorld, FreeSegmentChecksEveryStep) {
  CollisionWorld world(cell());
  const Joint6 home = cell().arm("right").home_q;
  Joint6 q_to = home;
  q_to[1] += 0.5;
  const SegmentCheckResult r = world.checkArmSegment("right", home, q_to, 0.1);
  EXPECT_TRUE(r.collision_free);
  EXPECT_EQ(r.states_checked, 6);
}

// ---- Worlds per thread.
TEST(CollisionWorld, ClonesAreIndependentAndAgreeAcrossThreads) {
  CollisionWorld world(cell());
  world.addPart("block", {box({0.03, 0.03, 0.03})}, Pose::Identity());
  world.attachPart("block", "left", Pose::Identity());
  CollisionWorld copy = world.clone();
  const Crossed c = crossedArms();
  copy.setDualArmJoints(c.left, c.right);
  EXPECT_TRUE(copy.inCollision());
  EXPECT_FALSE(world.inCollision());
  EXPECT_EQ(copy.attachedArm("block"), std::optional<std::string>("left"));

  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-M_PI, M_PI);
  std::vector<std::pair<Joint6, Joint6>> states(400);
  for (auto& s : states)
    for (int i = 0; i < 6; ++i) {
      s.first[i] = u(rng);
      s.second[i] = u(rng);
    }
  std::vector<char> expected;
  for (const auto& s : states) expected.push_back(world.dualArmInCollision(s.first, s.second));

  std::vector<std::vector<char>> got(4);
  std::vector<std::thread> threads;
  std::vector<CollisionWorld> worlds;
  for (int t = 0; t < 4; ++t) worlds.push_back(world.clone());
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      for (const auto& s : states) got[t].push_back(worlds[t].dualArmInCollision(s.first, s.second));
    });
  }
  for (auto& th : threads) th.join();
  for (int t = 0; t < 4; ++t) EXPECT_EQ(got[t], expected) << "thread " << t;
}

TEST(CollisionWorld, QueriesDoNotAllocate) {
  CollisionWorld world(cell());
  world.addPart("block", {box({0.04, 0.03, 0.05}), cubeHull(0.02)}, Pose::Identity());
  world.attachPart("block", "left", poseAt({0, 0, 0.02}));
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-M_PI, M_PI);
  std::vector<std::pair<Joint6, Joint6>> states(200);
  for (auto& st : states)
    for (int i = 0; i < 6; ++i) {
      st.first[i] = u(rng);
      st.second[i] = u(rng);
    }
  Joint6 near_home = cell().arm("left").home_q;
  near_home[1] += 0.2;
  world.inCollision();  // builds the candidate pairs
  const long before = testing::allocationCount();
  int hits = 0;
  for (const auto& st : states) hits += world.dualArmInCollision(st.first, st.second);
  world.setDualArmJoints(cell().arm("left").home_q, cell().arm("right").home_q);
  const SegmentCheckResult r = world.checkArmSegment("left", cell().arm("left").home_q, near_home, 0.05);
  EXPECT_EQ(testing::allocationCount() - before, 0);
  // The counter is live: a list of names does allocate.
  world.setDualArmJoints(crossedArms().left, crossedArms().right);
  const long before_list = testing::allocationCount();
  EXPECT_FALSE(world.collidingPairs().empty());
  EXPECT_GT(testing::allocationCount(), before_list);
  EXPECT_GT(hits, 0);
  EXPECT_TRUE(r.collision_free);
}

// ---- Bad input names what is wrong.
template <typename F>
void expectInvalid(F&& f, const std::string& needle) {
  try {
    f();
    ADD_FAILURE() << "no exception; expected one naming '" << needle << "'";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

TEST(CollisionWorld, BadInputThrowsNamingIt) {
  CollisionWorld world(cell());
  const Joint6 q = Joint6::Zero();
  expectInvalid([&] { world.setArmJoints("middle", q); }, "'middle'");
  expectInvalid([&] { world.checkArmSegment("middle", q, q, 0.1); }, "'middle'");
  expectInvalid([&] { world.tcpPose("middle"); }, "'middle'");
  expectInvalid([&] { world.setArmPositions("left", Eigen::VectorXd::Zero(5)); }, "got 5");
  expectInvalid([&] { world.setArmPositions("left", Eigen::VectorXd::Zero(8)); }, "got 8");
  expectInvalid([&] { world.setJawWidth("left", 0.2); }, "'left'");
  expectInvalid([&] { world.attachPart("ghost", "left", Pose::Identity()); }, "'ghost'");
  expectInvalid([&] { world.setPartPose("ghost", Pose::Identity()); }, "'ghost'");
  expectInvalid([&] { world.removePart("ghost"); }, "'ghost'");
  expectInvalid([&] { world.partPose("left/forearm_link"); }, "'left/forearm_link'");
  expectInvalid([&] { world.allowCollision("left/forearm_link", "nowhere"); }, "'nowhere'");
  expectInvalid([&] { world.isCollisionAllowed("nowhere", "table"); }, "'nowhere'");
  expectInvalid([&] { world.checkArmSegment("left", q, q, 0.0); }, "max_joint_step");
  expectInvalid([&] { world.minimumDistance(-1.0); }, "max_distance");
  Joint6 nan_q = q;
  nan_q[2] = std::nan("");
  expectInvalid([&] { world.setArmJoints("right", nan_q); }, "'right'");

  world.addPart("block", {box({0.03, 0.03, 0.03})}, Pose::Identity());
  expectInvalid([&] { world.addPart("block", {box({0.01, 0.01, 0.01})}, Pose::Identity()); }, "'block'");
  expectInvalid([&] { world.addPart("table", {box({0.01, 0.01, 0.01})}, Pose::Identity()); }, "'table'");
  expectInvalid([&] { world.addPart("a/b", {box({0.01, 0.01, 0.01})}, Pose::Identity()); }, "'a/b'");
  expectInvalid([&] { world.addPart("empty", {}, Pose::Identity()); }, "'empty'");
  expectInvalid([&] { world.addPart("flat", {box({0.01, 0.0, 0.01})}, Pose::Identity()); }, "'flat'");
  world.attachPart("block", "left", Pose::Identity());
  expectInvalid([&] { world.setPartPose("block", Pose::Identity()); }, "'block'");
  expectInvalid([&] { world.attachPart("block", "middle", Pose::Identity()); }, "'middle'");

  expectInvalid([&] { CollisionWorld bad(cell(), CollisionWorldOptions{0.04}); }, "margin");
}

TEST(CollisionWorld, RemovingAPartForgetsItAndItsRules) {
  CollisionWorld world(cell());
  world.addPart("block", {box({0.03, 0.03, 0.03})}, Pose::Identity());
  world.attachPart("block", "left", Pose::Identity());
  world.allowCollision("block", "table");
  world.removePart("block");
  EXPECT_FALSE(world.hasPart("block"));
  EXPECT_FALSE(world.inCollision());
  world.addPart("block", {box({0.03, 0.03, 0.03})}, Pose::Identity());
  EXPECT_FALSE(world.isCollisionAllowed("block", "table"));
}

TEST(CollisionWorld, JawWidthMovesTheFingers) {
  CollisionWorld world(cell());
  EXPECT_NEAR(world.jawWidth("left"), cell().arm("left").jaw_max_width, 1e-12);
  // A 6 cm block between the fingertips: free with the jaws open, squeezed when closed to 4 cm.
  world.addPart("block", {box({0.02, 0.06, 0.02})}, Pose::Identity());
  world.attachPart("block", "left", poseAt({0.0, 0.0, 0.0}));
  world.forbidCollision("block", "left/left_finger_link");
  EXPECT_FALSE(world.inCollision());
  world.setJawWidth("left", 0.04);
  EXPECT_NEAR(world.jawWidth("left"), 0.04, 1e-12);
  EXPECT_TRUE(hasPair(world.collidingPairs(), "left/left_finger_link", "block"));
  Eigen::VectorXd q7(7);
  q7 << cell().arm("left").home_q, 0.0425;
  world.setArmPositions("left", q7);
  EXPECT_FALSE(world.inCollision());
}

}  // namespace
}  // namespace twinsert::planning
