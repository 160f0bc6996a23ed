// UrCell's lifecycle and faults against the emulator: start-up from power-off, and each fault the
// emulator injects. Each fault test checks that the arm stopped, that the reason is named, that
// the other arm was not disturbed, and that recovery brings the arm back.
#include <gtest/gtest.h>

#include <string>
#include <utility>

#include "emulated_ur_cell.hpp"

namespace twinsert::testing {
namespace {

using protocol::Json;

// Cycles until `done()` or `max_cycles`; true when done.
template <class Done>
bool cycleUntil(EmulatedUrCell& c, Done done, int max_cycles) {
  for (int i = 0; i < max_cycles; ++i) {
    if (done()) return true;
    c.waitForNextCycle();
  }
  return done();
}

// Holds both arms where they are for n cycles (a servo target each cycle, as a controller does).
void hold(EmulatedUrCell& c, int n) {
  for (int i = 0; i < n; ++i) {
    for (int a = 0; a < 2; ++a)
      if (c.ur().status(a).phase == ur::UrArmPhase::Ready)
        (void)c.write(a, core::ArmCommand::servo(c.read(a).q_target));
    c.waitForNextCycle();
  }
}

Json emulatorArm(EmulatedUrCell& c, int arm) {
  const Json s = c.emulator().control({{"method", "state"}});
  return s.at("arms").at(arm);
}

bool ready(EmulatedUrCell& c, int arm) { return c.ur().status(arm).phase == ur::UrArmPhase::Ready; }

TEST(UrCellLifecycle, StartsUpFromPowerOffAndRefusesMotionUntilThen) {
  EmulatedUrCell c(emulatorOptions(ur::ControllerGeneration::Cb3, ursim::InitialRobotState::PowerOff));
  // Connected, not started: state streams, motion is refused with the reason.
  // RTDE comes up first, then the other links: wait for both.
  ASSERT_TRUE(cycleUntil(
      c,
      [&] {
        return c.read(0).robot_mode == core::RobotMode::PowerOff && c.ur().status(0).phase == ur::UrArmPhase::Connected;
      },
      1000));
  const core::WriteResult w = c.write(0, core::ArmCommand::servo(c.read(0).q));
  EXPECT_EQ(w.error, core::CommandError::NotReady);
  EXPECT_NE(w.message.find("POWER_OFF"), std::string::npos) << w.message;
  c.startup();
  for (int a = 0; a < 2; ++a) {
    const ur::UrArmStatus s = c.ur().status(a);
    EXPECT_EQ(s.phase, ur::UrArmPhase::Ready) << s.reason;
    EXPECT_TRUE(s.rtde && s.dashboard && s.gripper && s.ft300 && s.program);
    EXPECT_EQ(s.controller_version.rfind("3.", 0), 0u) << s.controller_version;
    EXPECT_EQ(c.read(a).robot_mode, core::RobotMode::Running);
    EXPECT_EQ(emulatorArm(c, a)["program_running"], true);
  }
}

TEST(UrCellFaults, ALostRtdeSocketMakesTheArmNotReadyAndItRecovers) {
  EmulatedUrCell c(emulatorOptions(ur::ControllerGeneration::Cb3));
  c.startup();
  hold(c, 10);
  const core::Joint6 q_before = c.read(0).q;
  ASSERT_EQ(c.emulator().control({{"method", "drop"}, {"params", {{"arm", "left"}, {"socket", "rtde"}}}})["ok"], true);
  ASSERT_TRUE(cycleUntil(
      c, [&] { return !ready(c, 0); }, 100));
  const core::WriteResult w = c.write(0, core::ArmCommand::servo(q_before));
  EXPECT_EQ(w.error, core::CommandError::NotReady);
  EXPECT_NE(w.message.find("RTDE"), std::string::npos) << w.message;
  EXPECT_TRUE(ready(c, 1)) << c.ur().status(1).reason;  // the other arm goes on
  // Nothing is sent to an arm whose state is unknown: its program stops itself (watchdog).
  ASSERT_TRUE(cycleUntil(
      c, [&] { return emulatorArm(c, 0)["program_running"] == false; }, 400));
  // The supervisor reconnects with back-off; start-up brings the arm back where it stood.
  c.startup();
  EXPECT_TRUE(ready(c, 0));
  EXPECT_LT((c.read(0).q - q_before).cwiseAbs().maxCoeff(), 1e-3);
}

TEST(UrCellFaults, AProtectiveStopIsAStateUnlockedAfterFiveSeconds) {
  EmulatedUrCell c(emulatorOptions(ur::ControllerGeneration::Cb3));
  c.startup();
  hold(c, 5);
  ASSERT_EQ(c.emulator().control({{"method", "protective_stop"}, {"params", {{"arm", "right"}}}})["ok"], true);
  ASSERT_TRUE(cycleUntil(
      c, [&] { return c.read(1).safety_mode == core::SafetyMode::ProtectiveStop; }, 100));
  const core::WriteResult w = c.write(1, core::ArmCommand::servo(c.read(1).q));
  EXPECT_EQ(w.error, core::CommandError::NotReady);
  EXPECT_NE(w.message.find("PROTECTIVE_STOP"), std::string::npos) << w.message;
  EXPECT_TRUE(ready(c, 0));
  // The controller's 5 s rule, in controller time.
  const core::WriteResult early = c.unlockProtectiveStop(1);
  EXPECT_FALSE(early.ok());
  EXPECT_NE(early.message.find("Cannot unlock protective stop"), std::string::npos) << early.message;
  const double stopped_at = c.read(1).time_s;
  ASSERT_TRUE(cycleUntil(
      c, [&] { return c.read(1).time_s > stopped_at + 5.2; }, 2000));
  const core::WriteResult late = c.unlockProtectiveStop(1);
  ASSERT_TRUE(late.ok()) << late.message;
  ASSERT_TRUE(cycleUntil(
      c, [&] { return ready(c, 1); }, 3000))
      << c.ur().status(1).reason;
  EXPECT_EQ(c.read(1).safety_mode, core::SafetyMode::Normal);
}

TEST(UrCellFaults, TheProgramHaltsTheArmWhenThePcStallsPastItsWatchdog) {
  ursim::EmulatorOptions o = emulatorOptions(ur::ControllerGeneration::Cb3);
  o.lockstep_grace_s = 0.02;  // a missed cycle costs 20 ms of wall time here
  EmulatedUrCell c(std::move(o));
  c.startup();
  // Moving, then silence: the PC sends nothing for 20 controller cycles (4 are the watchdog).
  core::Joint6 q = c.read(0).q;
  for (int i = 0; i < 40; ++i) {
    q[0] += 0.2 * c.controlPeriod();
    ASSERT_TRUE(c.write(0, core::ArmCommand::servo(q)).ok());
    c.waitForNextCycle();
  }
  const std::int64_t at = c.emulator().cycleCount();
  ASSERT_TRUE(c.emulator().waitForCycle(at + 20, 10.0));
  const Json arm = emulatorArm(c, 0);
  EXPECT_EQ(arm["program_running"], false);
  EXPECT_LT(std::abs(arm["qd"][0].get<double>()), 0.05);  // braking or stopped, not servoing on
  // The backend sees it at its next cycle and names it.
  ASSERT_TRUE(cycleUntil(
      c, [&] { return !ready(c, 0); }, 50));
  EXPECT_NE(c.ur().status(0).reason.find("not running"), std::string::npos) << c.ur().status(0).reason;
  c.startup();
  EXPECT_TRUE(ready(c, 0));
}

TEST(UrCellFaults, AStalledFtStreamIsNotReadyUntilItFlowsAgain) {
  EmulatedUrCell c(emulatorOptions(ur::ControllerGeneration::Cb3));
  c.startup();
  ASSERT_EQ(c.emulator().control({{"method", "ft.stall"}, {"params", {{"arm", "left"}, {"on", true}}}})["ok"], true);
  ASSERT_TRUE(cycleUntil(
      c, [&] { return !ready(c, 0); }, 200));
  EXPECT_NE(c.ur().status(0).reason.find("FT300"), std::string::npos) << c.ur().status(0).reason;
  EXPECT_TRUE(ready(c, 1));
  ASSERT_EQ(c.emulator().control({{"method", "ft.stall"}, {"params", {{"arm", "left"}, {"on", false}}}})["ok"], true);
  EXPECT_TRUE(cycleUntil(
      c, [&] { return ready(c, 0); }, 200))
      << c.ur().status(0).reason;
}

TEST(UrCellFaults, FramesSplitAtEveryByteChangeNothing) {
  // No cycle may be missed here, so a loaded machine that keeps the PC from answering for a while
  // must not let a lock-step cycle give up on it (as in the conformance suite).
  ursim::EmulatorOptions o = emulatorOptions(ur::ControllerGeneration::Cb3);
  o.lockstep_grace_s = 5.0;
  EmulatedUrCell c(std::move(o));
  c.startup();
  ASSERT_EQ(c.emulator().control({{"method", "split"}, {"params", {{"on", true}}}})["ok"], true);
  ASSERT_EQ(c.emulator().control({{"method", "stats.reset"}})["ok"], true);
  const core::Joint6 q0 = c.read(0).q;
  core::Joint6 q = q0;
  constexpr int kCycles = 100;
  for (int i = 0; i < kCycles; ++i) {
    q[5] += 0.1 * c.controlPeriod();
    ASSERT_TRUE(c.write(0, core::ArmCommand::servo(q)).ok()) << c.ur().status(0).reason;
    c.waitForNextCycle();
  }
  EXPECT_TRUE(ready(c, 0));
  // Every servo message of the PC reached the controller and every cycle had one. (The PC's own
  // missed-package count is not checked: a lock-step emulator cannot tell a late answer to the last
  // state from an answer to this one, since reverse messages carry no sequence number, so a PC that
  // fell a package behind before lock-step began may skip one package, split frames or not.)
  const Json stats = c.emulator().control({{"method", "stats"}});
  EXPECT_GE(stats["arms"][0]["messages"].get<int>(), kCycles) << stats.dump();
  EXPECT_EQ(stats["arms"][0]["missed_cycles"], 0) << stats.dump();
  // The arm followed the stream it was read back over: it moved and trails its target by a few
  // cycles at most.
  const double moved = c.read(0).q[5] - q0[5];
  EXPECT_NEAR(moved, q[5] - q0[5], 10 * 0.1 * c.controlPeriod()) << moved;
  ASSERT_TRUE(c.write(0, core::ArmCommand::gripperTo(0.03, 0.1, 50.0)).ok());
  ASSERT_TRUE(cycleUntil(
      c, [&] { return c.read(0).gripper_status == core::GripperStatus::AtTarget; }, 1000));
  EXPECT_NEAR(c.read(0).gripper_width_m, 0.03, 1e-3);
}

TEST(UrCellFaults, GarbageOnEverySocketNeverKillsTheBackend) {
  EmulatedUrCell c(emulatorOptions(ur::ControllerGeneration::Cb3));
  c.startup();
  for (const char* socket : {"ft300", "gripper", "dashboard", "reverse", "rtde"}) {
    SCOPED_TRACE(socket);
    const Json r = c.emulator().control(
        {{"method", "garbage"}, {"params", {{"arm", "left"}, {"socket", socket}, {"bytes", 300}}}});
    ASSERT_EQ(r["ok"], true) << r.dump();
    hold(c, 50);
    if (!ready(c, 0)) c.startup();  // a broken RTDE stream is dropped and reconnected
    EXPECT_TRUE(ready(c, 0)) << c.ur().status(0).reason;
    EXPECT_TRUE(ready(c, 1)) << c.ur().status(1).reason;
  }
}

}  // namespace
}  // namespace twinsert::testing
