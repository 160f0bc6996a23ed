// Mirror mode's motion guard and divergence, on the mock backend as the "real" cell (the guard
// and the divergence do not depend on which cell drives; the UR wiring is in test_ur_server.cpp).
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

#include "emulated_ur_cell.hpp"
#include "twinsert/planning/collision_world.hpp"
#include "twinsert/planning/motion.hpp"
#include "twinsert/planning/plan.hpp"
#include "twinsert/server/mirror_backend.hpp"
#include "twinsert/server/twin_backend.hpp"

namespace twinsert::testing {
namespace {

const std::string kPartsDir = std::string(TWINSERT_ASSETS_DIR) + "/parts";

std::unique_ptr<server::Backend> mirrorOnMock(const core::CellDescription& cell, server::MirrorOptions o = {}) {
  return server::makeMirroredBackend(server::makeBackend("mock", cell), server::makeTwinBackend(cell), kPartsDir, o);
}

// Runs checkMotion to its verdict, one budgeted slice per cycle as the control loop does.
server::Backend::MotionVerdict verdict(server::Backend& b, int index, const planning::PlanStep& step) {
  for (int i = 0; i < 100000; ++i) {
    const server::Backend::MotionVerdict v = b.checkMotion(index, step);
    if (!v.pending) return v;
    b.cell().waitForNextCycle();
  }
  return {false, "never finished"};
}

planning::PlanStep jointMotion(const core::ArmDescription& arm, const std::vector<core::Joint6>& path) {
  planning::PlanStep s;
  s.kind = planning::StepKind::JointMotion;
  s.arm = arm.name;
  s.label = "test motion";
  s.trajectory = planning::timeParameterize(path, planning::armJointLimits(arm));
  return s;
}

TEST(MirrorGuard, RefusesAMotionThroughTheTableNamingThePair) {
  const core::CellDescription cell = core::loadCell(cellFile());
  auto mirror = mirrorOnMock(cell);
  const core::ArmDescription& right = cell.arms[1];
  // A configuration with the TCP 2 cm inside the table top, pointing down (IK), as a planner bug
  // or a wrong part pose could produce; the planner's own world agrees it hits the table.
  core::Pose T = core::Pose::Identity();
  T.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.35, -0.15, cell.table.topHeight() - 0.02);
  const std::vector<core::Joint6> solutions = right.kinematics().solveTcp(T, right.home_q);
  ASSERT_FALSE(solutions.empty());
  const core::Joint6 into = solutions.front();
  planning::CollisionWorld world(cell);
  world.setArmJoints("right", into);
  bool table = false;
  for (const auto& p : world.collidingPairs()) table = table || p.object_a == "table" || p.object_b == "table";
  ASSERT_TRUE(table);
  mirror->cell().waitForNextCycle();  // the twin follows the (mock) cell once
  const server::Backend::MotionVerdict v = verdict(*mirror, 0, jointMotion(right, {right.home_q, into}));
  ASSERT_TRUE(v.refusal.has_value());
  EXPECT_NE(v.refusal->find("table"), std::string::npos) << *v.refusal;
  EXPECT_NE(v.refusal->find("right/"), std::string::npos) << *v.refusal;
  // A small free motion passes, and a linear move is not the guard's.
  core::Joint6 free_q = right.home_q;
  free_q[0] += 0.1;
  EXPECT_FALSE(verdict(*mirror, 1, jointMotion(right, {right.home_q, free_q})).refusal);
  planning::PlanStep linear;
  linear.kind = planning::StepKind::LinearMove;
  EXPECT_FALSE(verdict(*mirror, 2, linear).refusal);
}

TEST(MirrorGuard, SeesTheTwinsPartsAndTheTwinFollowsTheCell) {
  const core::CellDescription cell = core::loadCell(cellFile());
  auto mirror = mirrorOnMock(cell);
  const protocol::Json params{{"scenario", "table"}, {"assembly", "manifold"}, {"seed", 4}};
  mirror->reset(protocol::ParamReader(params));
  EXPECT_EQ(mirror->partNames().size(), 2u);
  // The mock cell moves the right arm; the twin follows it within a cycle or two.
  core::Joint6 q = cell.arms[1].home_q;
  for (int i = 0; i < 100; ++i) {
    q[0] += 0.2 * mirror->cell().controlPeriod();
    ASSERT_TRUE(mirror->cell().write(1, core::ArmCommand::servo(q)).ok());
    mirror->cell().waitForNextCycle();
  }
  for (int i = 0; i < 50; ++i) mirror->cell().waitForNextCycle();
  const protocol::Json extra = mirror->extraState();
  const double tcp = extra["mirror"]["arms"]["right"]["tcp_divergence_m"];
  EXPECT_LT(tcp, 1e-3) << extra.dump();
  // The twin's joint angles, which the viewer draws over the real arm.
  const auto twin_q = extra["mirror"]["arms"]["right"]["twin_q"].get<std::vector<double>>();
  ASSERT_EQ(twin_q.size(), 6u);
  for (int j = 0; j < 6; ++j) EXPECT_NEAR(twin_q[static_cast<std::size_t>(j)], q[j], 1e-3) << "joint " << j;
  EXPECT_FALSE(mirror->jobFault());
}

TEST(MirrorGuard, ADivergenceBeyondTheThresholdIsAJobFault) {
  const core::CellDescription cell = core::loadCell(cellFile());
  server::MirrorOptions o;
  o.max_tcp_divergence_m = 0.002;
  auto mirror = mirrorOnMock(cell, o);
  // The mock jumps 0.1 rad in a cycle (its own law): the twin's servo cannot follow that step at
  // once, so for a moment the TCPs differ by more than 2 mm.
  core::Joint6 q = cell.arms[0].home_q;
  bool fault = false;
  for (int i = 0; i < 20 && !fault; ++i) {
    q[0] += 0.95 * mirror->cell().limits(0).qd_max[0] * mirror->cell().controlPeriod();
    ASSERT_TRUE(mirror->cell().write(0, core::ArmCommand::servo(q)).ok());
    mirror->cell().waitForNextCycle();
    if (auto f = mirror->jobFault()) {
      fault = true;
      EXPECT_EQ(f->reason, "mirror_divergence");
      EXPECT_NE(f->message.find("left TCP"), std::string::npos) << f->message;
    }
  }
  EXPECT_TRUE(fault);
  EXPECT_THROW(mirrorOnMock(cell, server::MirrorOptions{-1.0, 40.0, 0.02}), std::invalid_argument);
}

}  // namespace
}  // namespace twinsert::testing
