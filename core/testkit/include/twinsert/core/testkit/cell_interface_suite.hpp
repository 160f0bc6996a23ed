// Conformance suite for any backend of the Cell interface (target twinsert::core_testkit). It only
// uses core::Cell, so the same tests run on the twin (twin/tests), the mock (server/tests) and,
// over its protocols, the physical-cell backend against its emulator: instantiate with a factory
// type that has `static std::unique_ptr<core::Cell> make();`
//
//   INSTANTIATE_TYPED_TEST_SUITE_P(MyBackend, CellInterfaceSuite, MyFactory);
//
// Two optional members of the factory state what a backend's protocol allows:
// - `static constexpr int kCommandLatencyCycles` (default 1): the cycles within which a command
//   shows in the state. The UR protocols carry no sequence number, so a PC can be one package
//   behind its controller (docs/ur.md): 2 there.
// - `static constexpr bool kGripperOnWallClock` (default false): the gripper is driven on its own
//   link in wall time (UR's URCap socket), so its motion is bounded in wall seconds, not in
//   controller cycles (a lock-step controller clock runs tens of times faster than the wall).
//
// Motions are small (≤ 0.1 rad from where the arm stands) so they are safe on a real cell.
#pragma once

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <numbers>

#include "twinsert/core/cell_interface.hpp"

namespace twinsert::core::testing {

template <typename Factory>
constexpr int commandLatencyCycles() {
  if constexpr (requires { Factory::kCommandLatencyCycles; })
    return Factory::kCommandLatencyCycles;
  else
    return 1;
}

template <typename Factory>
constexpr bool gripperOnWallClock() {
  if constexpr (requires { Factory::kGripperOnWallClock; })
    return Factory::kGripperOnWallClock;
  else
    return false;
}

template <typename Factory>
class CellInterfaceSuite : public ::testing::Test {
 protected:
  void SetUp() override {
    cell = Factory::make();
    ASSERT_TRUE(cell);
    ASSERT_FALSE(cell->armNames().empty());
    period = cell->controlPeriod();
  }
  void steps(int n) {
    for (int i = 0; i < n; ++i) cell->waitForNextCycle();
  }
  // Steps until the arm's gripper stops Moving, from two cycles after a command (when every
  // backend reports Moving). False if it still moves after `limit_s`: of controller time, or of
  // wall time where the factory puts the gripper on the wall clock.
  bool stepUntilGripperSettles(int arm, double limit_s) {
    const auto wall0 = std::chrono::steady_clock::now();
    const double t0 = cell->read(arm).time_s;
    steps(2);
    for (;;) {
      cell->waitForNextCycle();
      const ArmState st = cell->read(arm);
      if (st.gripper_status != GripperStatus::Moving) return true;
      const double elapsed_s = gripperOnWallClock<Factory>()
                                   ? std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count()
                                   : st.time_s - t0;
      if (elapsed_s > limit_s) return false;
    }
  }
  std::unique_ptr<Cell> cell;
  double period = 0.0;
};

TYPED_TEST_SUITE_P(CellInterfaceSuite);

TYPED_TEST_P(CellInterfaceSuite, ReportsARunningCellAtAFixedRate) {
  Cell& c = *this->cell;
  EXPECT_TRUE(std::abs(this->period - 0.008) < 1e-12 || std::abs(this->period - 0.002) < 1e-12)
      << "control period " << this->period;
  for (size_t a = 0; a < c.armNames().size(); ++a) {
    const int arm = static_cast<int>(a);
    EXPECT_EQ(c.armIndex(c.armNames()[a]), arm);
    const ArmState s = c.read(arm);
    const ArmLimits lim = c.limits(arm);
    EXPECT_EQ(s.robot_mode, RobotMode::Running);
    EXPECT_EQ(s.safety_mode, SafetyMode::Normal);
    EXPECT_TRUE(s.q.allFinite() && s.wrench_sensor.allFinite());
    EXPECT_TRUE((s.q.array() >= lim.q_lower.array()).all() && (s.q.array() <= lim.q_upper.array()).all());
    EXPECT_GE(s.gripper_width_m, 0.0);
    EXPECT_LE(s.gripper_width_m, lim.gripper_width_max_m + 1e-9);
  }
  EXPECT_EQ(c.armIndex("no such arm"), -1);
  const double t0 = c.read(0).time_s;
  this->steps(10);
  EXPECT_NEAR(c.read(0).time_s - t0, 10 * this->period, 1e-9);
}

TYPED_TEST_P(CellInterfaceSuite, ServoTracksASmoothTrajectoryWithinLimits) {
  Cell& c = *this->cell;
  const int arm = 0;
  const ArmLimits lim = c.limits(arm);
  const Joint6 q0 = c.read(arm).q;
  // Raised-cosine moves of 0.1 rad on the base and the last wrist joint, 1.5 s each way.
  const double amplitude = 0.1, duration = 1.5;
  const int n = static_cast<int>(std::round(duration / this->period));
  double worst_error = 0.0;
  for (int i = 1; i <= n; ++i) {
    const double s = 0.5 * (1.0 - std::cos(std::numbers::pi * i / n));
    Joint6 q = q0;
    q[0] += amplitude * s;
    q[5] -= amplitude * s;
    const WriteResult w = c.write(arm, ArmCommand::servo(q));
    ASSERT_TRUE(w.ok()) << "cycle " << i << ": " << w.message;
    c.waitForNextCycle();
    const ArmState st = c.read(arm);
    for (int j = 0; j < 6; ++j) ASSERT_LE(std::abs(st.qd[j]), lim.qd_max[j] * 1.001) << "joint " << j;
    worst_error = std::max(worst_error, (st.q - q).cwiseAbs().maxCoeff());
  }
  // A UR servo lags its target by a few cycles: at this speed that is ≪ 0.02 rad.
  EXPECT_LT(worst_error, 0.02);
  this->steps(static_cast<int>(0.5 / this->period));
  Joint6 goal = q0;
  goal[0] += amplitude;
  goal[5] -= amplitude;
  EXPECT_LT((c.read(arm).q - goal).cwiseAbs().maxCoeff(), 1e-3);
  EXPECT_LT(c.read(arm).qd.cwiseAbs().maxCoeff(), 1e-3);
}

TYPED_TEST_P(CellInterfaceSuite, StopIsHonouredWithinOneCycle) {
  Cell& c = *this->cell;
  const int arm = 0;
  Joint6 q = c.read(arm).q;
  const double speed = 0.3;  // rad/s on the base joint
  for (int i = 0; i < static_cast<int>(0.3 / this->period); ++i) {
    q[0] += speed * this->period;
    const WriteResult w = c.write(arm, ArmCommand::servo(q));
    ASSERT_TRUE(w.ok()) << "cycle " << i << ": " << w.message;
    c.waitForNextCycle();
  }
  const ArmState before = c.read(arm);
  ASSERT_GT(std::abs(before.qd[0]), 0.5 * speed);
  ASSERT_TRUE(c.write(arm, ArmCommand::stop()).ok());
  // Within the backend's command latency the arm is braking: slower than before and no longer
  // heading for the old target.
  const int latency = commandLatencyCycles<TypeParam>();
  ArmState after = before;
  for (int i = 0; i < latency && std::abs(after.qd[0]) >= std::abs(before.qd[0]); ++i) {
    c.waitForNextCycle();
    after = c.read(arm);
  }
  EXPECT_LT(std::abs(after.qd[0]), std::abs(before.qd[0])) << "not braking within " << latency << " cycles";
  // Braking ends well within half a second and never reverses.
  double prev = std::abs(after.qd[0]);
  for (int i = 0; i < static_cast<int>(0.5 / this->period); ++i) {
    c.waitForNextCycle();
    const double v = std::abs(c.read(arm).qd[0]);
    EXPECT_LE(v, prev + 1e-9);
    prev = v;
  }
  EXPECT_LT(prev, 1e-6);
  EXPECT_GE(c.read(arm).q[0] * (speed > 0 ? 1.0 : -1.0), before.q[0] - 1e-9);
  // After a stop, a target is judged from where the arm stands: the old trajectory's next point is
  // too far for one cycle only if it is; the current position is always fine.
  EXPECT_TRUE(c.write(arm, ArmCommand::servo(c.read(arm).q)).ok());
}

TYPED_TEST_P(CellInterfaceSuite, GripperClosesAndOpens) {
  Cell& c = *this->cell;
  const int arm = 0;
  const ArmLimits lim = c.limits(arm);
  // At 0.1 m/s the full stroke takes about 0.85 s.
  ASSERT_TRUE(c.write(arm, ArmCommand::gripperTo(lim.gripper_width_max_m, 0.1, 50.0)).ok());
  EXPECT_TRUE(this->stepUntilGripperSettles(arm, 1.5));
  EXPECT_NEAR(c.read(arm).gripper_width_m, lim.gripper_width_max_m, 1e-3);
  ASSERT_TRUE(c.write(arm, ArmCommand::gripperTo(0.0, 0.1, 50.0)).ok());
  this->steps(2);
  EXPECT_EQ(c.read(arm).gripper_status, GripperStatus::Moving);
  EXPECT_TRUE(this->stepUntilGripperSettles(arm, 1.5 - 2 * this->period));
  EXPECT_NEAR(c.read(arm).gripper_width_m, 0.0, 1e-3);
  EXPECT_EQ(c.read(arm).gripper_status, GripperStatus::AtTarget);  // nothing between the fingers
  ASSERT_TRUE(c.write(arm, ArmCommand::gripperTo(0.04, 0.1, 50.0)).ok());
  EXPECT_TRUE(this->stepUntilGripperSettles(arm, 1.0));
  EXPECT_NEAR(c.read(arm).gripper_width_m, 0.04, 1e-3);
  EXPECT_EQ(c.read(arm).gripper_status, GripperStatus::AtTarget);
}

TYPED_TEST_P(CellInterfaceSuite, InvalidCommandsAreRejectedWithoutEffect) {
  Cell& c = *this->cell;
  const int arm = 0;
  const ArmLimits lim = c.limits(arm);
  this->steps(2);
  const ArmState s0 = c.read(arm);
  struct Case {
    const char* what;
    ArmCommand cmd;
    CommandError expected;
  };
  std::vector<Case> cases;
  cases.push_back({"five joints", ArmCommand::servo(s0.q.head<5>()), CommandError::WrongSize});
  Eigen::VectorXd seven(7);
  seven << s0.q, 0.0;
  cases.push_back({"seven joints", ArmCommand::servo(seven), CommandError::WrongSize});
  Joint6 q = s0.q;
  q[2] = std::numeric_limits<double>::quiet_NaN();
  cases.push_back({"NaN", ArmCommand::servo(q), CommandError::NotFinite});
  q = s0.q;
  q[1] = std::numeric_limits<double>::infinity();
  cases.push_back({"infinity", ArmCommand::servo(q), CommandError::NotFinite});
  q = s0.q;
  q[2] = lim.q_upper[2] + 0.01;
  cases.push_back({"beyond the elbow limit", ArmCommand::servo(q), CommandError::BeyondJointLimits});
  q = s0.q;
  q[0] += 2.0 * lim.qd_max[0] * this->period;  // twice the speed limit for one cycle
  cases.push_back({"too fast", ArmCommand::servo(q), CommandError::BeyondJointSpeed});
  cases.push_back(
      {"jaw too wide", ArmCommand::gripperTo(lim.gripper_width_max_m + 0.01), CommandError::GripperOutOfRange});
  cases.push_back({"jaw speed", ArmCommand::gripperTo(0.02, 1.0), CommandError::GripperOutOfRange});
  cases.push_back({"grip force", ArmCommand::gripperTo(0.02, 0.05, 1000.0), CommandError::GripperOutOfRange});
  // A good servo target with a bad gripper part: the whole command goes.
  ArmCommand mixed = ArmCommand::servo(s0.q);
  mixed.gripper = GripperCommand{-0.01, 0.05, 50.0};
  cases.push_back({"good servo, bad gripper", mixed, CommandError::GripperOutOfRange});
  for (const Case& k : cases) {
    const WriteResult r = c.write(arm, k.cmd);
    EXPECT_FALSE(r.ok()) << k.what;
    EXPECT_EQ(r.error, k.expected) << k.what << ": " << r.message;
    EXPECT_FALSE(r.message.empty()) << k.what;
  }
  EXPECT_EQ(c.write(-1, ArmCommand::stop()).error, CommandError::UnknownArm);
  EXPECT_EQ(c.write(static_cast<int>(c.armNames().size()), ArmCommand::stop()).error, CommandError::UnknownArm);
  this->steps(5);
  const ArmState s1 = c.read(arm);
  EXPECT_LT((s1.q - s0.q).cwiseAbs().maxCoeff(), 1e-4);
  EXPECT_LT((s1.q_target - s0.q_target).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_NEAR(s1.gripper_width_m, s0.gripper_width_m, 1e-6);
  EXPECT_EQ(s1.gripper_status, s0.gripper_status);
  // A rejection does not latch: a valid command right after is accepted.
  EXPECT_TRUE(c.write(arm, ArmCommand::servo(s1.q)).ok());
}

REGISTER_TYPED_TEST_SUITE_P(CellInterfaceSuite, ReportsARunningCellAtAFixedRate,
                            ServoTracksASmoothTrajectoryWithinLimits, StopIsHonouredWithinOneCycle,
                            GripperClosesAndOpens, InvalidCommandsAreRejectedWithoutEffect);

}  // namespace twinsert::core::testing
