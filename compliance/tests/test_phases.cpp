// The phase objects on their own (compliance/src, namespace detail): each owns its state, so its
// law can be checked without the controller that sequences it.
#include <gtest/gtest.h>

#include "insertion_phase.hpp"
#include "paper_spiral.hpp"
#include "retract.hpp"
#include "yaw_command.hpp"

namespace twinsert::compliance::detail {
namespace {

constexpr double kDt = 0.008;
const Eigen::Vector3d kDown = -Eigen::Vector3d::UnitZ();

TEST(YawCommand, SlewsAtItsRateThenCompliesAroundTheNewAngle) {
  InsertionParameters p;
  p.yaw_admittance_radps_per_nm = 1.0;
  p.yaw_dead_band_nm = 0.0;
  p.yaw_max_rad = 0.01;
  YawCommand yaw;
  yaw.slewTo(0.02);
  const Eigen::Vector3d torque = 5.0 * kDown;  // a twist about v: ignored while slewing
  yaw.step(torque, kDown, p, kDt);
  EXPECT_DOUBLE_EQ(yaw.angle(), 0.25 * kDt);  // 0.25 rad/s
  int steps = 1;
  while (yaw.slewing() && steps < 100) {
    yaw.step(torque, kDown, p, kDt);
    ++steps;
  }
  EXPECT_EQ(steps, 10);
  EXPECT_DOUBLE_EQ(yaw.angle(), 0.02);
  // Then the compliance turns with the torque, at most yaw_max_rad from the slew's angle.
  for (int i = 0; i < 100; ++i) yaw.step(torque, kDown, p, kDt);
  EXPECT_DOUBLE_EQ(yaw.angle(), 0.03);
  for (int i = 0; i < 100; ++i) yaw.step(-torque, kDown, p, kDt);
  EXPECT_DOUBLE_EQ(yaw.angle(), 0.01);
}

TEST(Retract, BacksOutAlongTheAxisThenAcrossAndEndsAtTheStart) {
  InsertionParameters p;
  const Eigen::Vector3d start(0.3, 0.0, 0.2);
  Eigen::Vector3d cmd = start + Eigen::Vector3d(0.002, 0.0, -0.004);  // 4 mm in, 2 mm aside
  const Retract r(kDown, start, kDt, p, cmd, 1.0);
  // The bound: the travel out plus the straight distance to the start, twice, at retract speed,
  // plus 10 s.
  EXPECT_NEAR(r.boundS(), 2.0 * (0.004 + std::sqrt(0.002 * 0.002 + 0.004 * 0.004)) / p.retract_speed_mps + 10.0, 1e-12);
  double t = 1.0;
  const Eigen::Vector3d no_force = Eigen::Vector3d::Zero();
  // Out first: x stays where it is until the axial part is done.
  while ((cmd - start).dot(kDown) > 1e-7) {
    t += kDt;
    ASSERT_EQ(r.step(t, cmd, no_force, cmd), Retract::Outcome::Moving);
    EXPECT_DOUBLE_EQ(cmd.x(), start.x() + 0.002);
  }
  Retract::Outcome o = Retract::Outcome::Moving;
  for (int i = 0; i < 1000 && o == Retract::Outcome::Moving; ++i) {
    t += kDt;
    o = r.step(t, cmd, no_force, cmd);  // the arm follows the command exactly
  }
  EXPECT_EQ(o, Retract::Outcome::Back);
  EXPECT_EQ(cmd, start);
}

TEST(Retract, EndsTimedOutPastItsBoundWithTheCommandLeftAsItWas) {
  InsertionParameters p;
  const Eigen::Vector3d start = Eigen::Vector3d::Zero();
  Eigen::Vector3d cmd(0.0, 0.0, -0.004);
  const Retract r(kDown, start, kDt, p, cmd, 0.0);
  const Eigen::Vector3d before = cmd;
  EXPECT_EQ(r.step(r.boundS() + kDt, cmd, Eigen::Vector3d::Zero(), cmd), Retract::Outcome::TimedOut);
  EXPECT_EQ(cmd, before);
}

TEST(Ease, EasesThePushForItsDwellThenEnds) {
  InsertionParameters p;
  p.ease_time_s = 0.1;
  p.ease_push_force_n = 0.5;
  const Ease ease(kDown, kDt, p, 2.0);
  Eigen::Vector3d cmd = Eigen::Vector3d::Zero();
  // Pressed at 12 N against its stop: the command backs off along -v towards the light push.
  EXPECT_FALSE(ease.step(2.0 + kDt, 12.0, cmd));
  EXPECT_NEAR(cmd.z(), p.spiral_admittance_mps_per_n * (12.0 - 0.5) * kDt, 1e-15);
  EXPECT_TRUE(ease.step(2.1, 0.5, cmd));
}

TEST(PaperImpedance, ReachesAtTheMeasuredStopAndRunsOverFromAnAssumedSurface) {
  InsertionParameters p;
  InsertionGoal g;
  g.insertion_depth_m = 0.01;
  const Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  PaperImpedance measured(kDown, kDt, p, g, SurfaceReference::Measured, origin, 0.0, 0.0);
  EXPECT_EQ(measured.check({kDt, 0.0099, 12.0, Eigen::Vector3d::Zero()}).kind, InsertionCheck::Kind::Reached);
  PaperImpedance assumed(kDown, kDt, p, g, SurfaceReference::AssumedInHole, origin, 0.0, 0.0);
  // From an assumed surface the nominal depth alone is not the stop...
  EXPECT_EQ(assumed.check({kDt, 0.0099, 12.0, Eigen::Vector3d::Zero()}).kind, InsertionCheck::Kind::Inserting);
  // ...and past full depth plus the over-travel there was no stop at all.
  EXPECT_EQ(assumed.check({2 * kDt, 0.0141, 0.0, Eigen::Vector3d::Zero()}).kind, InsertionCheck::Kind::Overtravel);
  EXPECT_FALSE(measured.timedOut(p.impedance_timeout_s));
  EXPECT_TRUE(measured.timedOut(p.impedance_timeout_s + kDt));
}

TEST(PaperSpiral, EndsHoleNotFoundAtItsRadiusOrStartsTheNextYawPass) {
  InsertionParameters p;
  p.spiral_max_radius_m = 0.0005;
  const SearchFrame frame{kDown, Eigen::Vector3d::Zero(), Eigen::Vector3d(0.0, 0.0, -0.01), kDt};
  const SearchCycle pressed{0.0, frame.centre, 0.0, p.spiral_push_force_n, p.spiral_push_force_n * -kDown};
  auto runOut = [&](PaperSpiral& s, YawCommand& yaw) {
    Eigen::Vector3d cmd = frame.centre;
    SearchCycle c = pressed;
    for (int i = 0; i < 10000; ++i) {
      c.t += kDt;
      yaw.step(Eigen::Vector3d::Zero(), kDown, p, kDt);
      const SearchStep r = s.step(c, cmd);
      if (r.kind != SearchStep::Kind::Searching) return r;
    }
    return SearchStep{};
  };
  {
    YawCommand yaw;
    PaperSpiral s(frame, p, yaw, 0.0);
    const SearchStep r = runOut(s, yaw);
    EXPECT_EQ(r.kind, SearchStep::Kind::HoleNotFound);
    EXPECT_EQ(r.message, "spiral reached its maximum radius without finding the hole (1 pass)");
  }
  p.spiral_yaw_search_rad = 0.02;
  p.spiral_yaw_step_rad = 0.02;
  YawCommand yaw;
  PaperSpiral s(frame, p, yaw, 0.0);
  const SearchStep r = runOut(s, yaw);
  EXPECT_EQ(r.kind, SearchStep::Kind::HoleNotFound);
  EXPECT_EQ(s.passes(), 3);  // 0, +0.02, -0.02
  EXPECT_DOUBLE_EQ(yaw.centre(), -0.02);
  // A find: the force gone and the part sunk past hole_found_drop_m.
  YawCommand yaw2;
  PaperSpiral found(frame, p, yaw2, 0.0);
  Eigen::Vector3d cmd = frame.centre;
  const SearchStep f = found.step({kDt, frame.centre, 0.001, 0.0, Eigen::Vector3d::Zero()}, cmd);
  EXPECT_EQ(f.kind, SearchStep::Kind::Found);
  EXPECT_DOUBLE_EQ(f.radius_m, p.spiral_start_radius_m);
}

}  // namespace
}  // namespace twinsert::compliance::detail
