// Physical validation of the twin: each test is a real simulation of the cell with assertions on
// what a physical cell would show (drift, slip, wrist force, insertion). Figures are printed so the
// report can quote them.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <numbers>

#include "twin_test_util.hpp"
#include "twinsert/twin/builtin_parts.hpp"
#include "twinsert/twin/part_spec.hpp"

namespace twinsert::twin {
namespace {

using core::Pose;
using testing::ArmDriver;
using testing::downPose;
using testing::loadTestCell;

constexpr double kMaxPenetration = 1e-4;  // 0.1 mm

double tableTop(const TwinCell& cell) { return cell.cellDescription().table.topHeight(); }

// The peg, a hole block and the right arm above the peg, ready to grasp.
struct PegScene {
  SquarePegHole dims;
  Eigen::Vector3d peg_xy{0.30, -0.30, 0.0};
  Eigen::Vector3d hole_xy{0.36, -0.24, 0.0};
  double grasp_height = 0.042;  // TCP above the peg tip when grasping
  std::unique_ptr<TwinCell> cell;
  std::unique_ptr<ArmDriver> drv;
  int arm = -1, peg = -1, block = -1;

  explicit PegScene(const TwinConfig& cfg = {}, const Eigen::Vector2d& hole_offset = Eigen::Vector2d::Zero()) {
    dims.peg_length = 0.050;
    dims.hole_depth = 0.015;
    cell = std::make_unique<TwinCell>(loadTestCell(), cfg);
    arm = cell->armIndex("right");
    const double z0 = tableTop(*cell);
    peg = cell->addPart(makeSquarePeg("peg", dims), Pose(Eigen::Translation3d(peg_xy.x(), peg_xy.y(), z0)));
    block = cell->addPart(makeSquareHoleBlock("block", dims),
                          Pose(Eigen::Translation3d(hole_xy.x() + hole_offset.x(), hole_xy.y() + hole_offset.y(), z0)));
    const core::ArmDescription& desc = cell->cellDescription().arm("right");
    ArmDriver probe(*cell, arm, desc);
    const core::Joint6 q_above =
        probe.solve(downPose(Eigen::Vector3d(peg_xy.x(), peg_xy.y(), z0 + grasp_height + 0.06)), desc.home_q);
    cell->resetArm(arm, q_above);
    drv = std::make_unique<ArmDriver>(*cell, arm, desc);
  }

  double z0() const { return tableTop(*cell); }

  // Opens to 30 mm, descends, closes on the peg; returns the gripper status.
  core::GripperStatus grasp() {
    drv->gripper(0.03, 0.1);
    drv->moveTo(downPose(Eigen::Vector3d(peg_xy.x(), peg_xy.y(), z0() + grasp_height)), 0.05);
    drv->hold(0.1);
    return drv->gripper(0.0, 0.05, 60.0);
  }

  Pose tcpToPart() const { return cell->trueTcpPose(arm).inverse() * cell->truePartPose(peg); }

  // Wrist force in world axes from the sensor reading and the robot's own kinematics.
  Eigen::Vector3d forceWorld() const {
    const core::ArmState s = cell->read(arm);
    const core::ArmDescription& d = cell->cellDescription().arm("right");
    const Pose T_world_sensor = s.T_world_tcp * d.T_flange_tcp.inverse() * d.T_flange_sensor;
    return T_world_sensor.linear() * s.wrench_sensor.head<3>();
  }

  // Pushes straight down with a simple admittance loop on the wrist force until the measured
  // upward force holds at f_cmd; returns the mean measured force over the last half second.
  double pushDown(double f_cmd, double seconds) {
    const double T = cell->controlPeriod();
    const double gain = 0.05 / cell->config().grasp.k[2];  // a twentieth of the grasp stiffness per cycle
    Pose target = drv->kinematics().tcpInWorld(drv->commanded());
    double sum = 0.0;
    int count = 0;
    const int n = static_cast<int>(seconds / T);
    for (int i = 0; i < n; ++i) {
      const double f_up = forceWorld().z();
      const double dz = std::clamp(gain * (f_cmd - f_up), -0.002 * T, 0.002 * T);
      target.translation().z() -= dz;
      drv->servo(drv->solve(target, drv->commanded()));
      if (i >= n - static_cast<int>(0.5 / T)) {
        sum += forceWorld().z();
        ++count;
      }
    }
    return sum / count;
  }
};

TEST(TwinPhysics, RestingPartsDoNotDrift) {
  TwinCell cell(loadTestCell());
  const double z0 = tableTop(cell);
  const int box =
      cell.addPart(makeBoxPart("box", {0.04, 0.03, 0.02}, 0.05), Pose(Eigen::Translation3d(0.40, 0.0, z0 + 0.01)));
  SquarePegHole d;
  const int peg = cell.addPart(makeSquarePeg("peg", d), Pose(Eigen::Translation3d(0.30, 0.1, z0)));
  cell.waitForNextCycle();  // let the contacts form
  const Pose box0 = cell.truePartPose(box), peg0 = cell.truePartPose(peg);
  cell.resetMaxPenetration();
  for (int i = 0; i < static_cast<int>(10.0 / cell.controlPeriod()); ++i) cell.waitForNextCycle();
  const auto eb = core::poseError(box0, cell.truePartPose(box));
  const auto ep = core::poseError(peg0, cell.truePartPose(peg));
  std::printf("[figures] drift 10 s: box %.3g mm %.3g deg, peg %.3g mm %.3g deg, max penetration %.3g mm\n",
              eb.translation_m * 1e3, eb.rotation_rad * 180 / std::numbers::pi, ep.translation_m * 1e3,
              ep.rotation_rad * 180 / std::numbers::pi, cell.maxPenetrationSinceReset() * 1e3);
  EXPECT_LT(eb.translation_m, 1e-4);
  EXPECT_LT(eb.rotation_rad, core::degToRad(0.1));
  EXPECT_LT(ep.translation_m, 1e-4);
  EXPECT_LT(ep.rotation_rad, core::degToRad(0.1));
  EXPECT_LT(cell.maxPenetrationSinceReset(), kMaxPenetration);
  EXPECT_GT(cell.contactNormalForce("box", "table"), 0.0);  // it really rests on the table
}

TEST(TwinPhysics, PartOnAnInclineSticksBelowTheFrictionAngleAndSlidesAbove) {
  // Two bodies of friction 0.5 touch at 0.5 (friction angle 26.6 deg): a block on a ramp tilted
  // 20 deg stays; on 33 deg it slides down with a = g (sin 33 - 0.5 cos 33) = 1.23 m/s^2. Bullet's
  // own product rule (0.25) slid on both and at 3.3 m/s^2.
  for (const double tilt_deg : {20.0, 33.0}) {
    TwinCell cell(loadTestCell());
    const double z0 = tableTop(cell);
    const double tilt = core::degToRad(tilt_deg);
    const Eigen::Matrix3d R(Eigen::AngleAxisd(tilt, Eigen::Vector3d::UnitY()));
    Pose T_ramp = Pose::Identity();
    T_ramp.linear() = R;
    T_ramp.translation() = Eigen::Vector3d(0.40, 0.0, z0 + 0.06);
    PartSpec ramp = makeBoxPart("ramp", {0.20, 0.06, 0.01}, 0.0);
    ramp.friction = 0.5;
    cell.addPart(ramp, T_ramp);
    PartSpec block = makeBoxPart("block", {0.03, 0.03, 0.02}, 0.05);
    block.friction = 0.5;
    Pose T_block = T_ramp;
    T_block.translation() += R * Eigen::Vector3d(0.05, 0.0, 0.005 + 0.01);
    const int b = cell.addPart(block, T_block);
    const double t = 0.2;
    for (int i = 0; i < static_cast<int>(t / cell.controlPeriod()); ++i) cell.waitForNextCycle();
    const double moved = (cell.truePartPose(b).translation() - T_block.translation()).norm();
    const double a = 9.81 * (std::sin(tilt) - 0.5 * std::cos(tilt));
    std::printf("[figures] block on a %.0f deg ramp (friction 0.5 on 0.5): moved %.3g mm in %.1f s (expected %.3g)\n",
                tilt_deg, moved * 1e3, t, a > 0 ? 0.5 * a * t * t * 1e3 : 0.0);
    if (a < 0)
      EXPECT_LT(moved, 1e-4) << "sticks below the friction angle";
    else
      EXPECT_NEAR(moved, 0.5 * a * t * t, 0.15 * 0.5 * a * t * t) << "slides with friction 0.5";
  }
}

TEST(TwinPhysics, GraspLiftHoldWithoutSlip) {
  PegScene s;
  s.cell->resetMaxPenetration();
  ASSERT_EQ(s.grasp(), core::GripperStatus::StoppedOnObjectClosing);
  ASSERT_EQ(s.cell->heldPart(s.arm), std::optional<int>(s.peg));
  EXPECT_NEAR(s.cell->read(s.arm).gripper_width_m, s.dims.peg_side, 1e-4);
  const Pose rel_grasp = s.tcpToPart();
  const Pose lift = downPose(Eigen::Vector3d(s.peg_xy.x(), s.peg_xy.y(), s.z0() + s.grasp_height + 0.1));
  s.drv->moveTo(lift, 0.05);
  s.drv->hold(0.3);
  const Pose rel_lifted = s.tcpToPart();
  EXPECT_GT(s.cell->truePartPose(s.peg).translation().z(), s.z0() + 0.099);
  s.drv->hold(5.0);
  const auto slip = core::poseError(rel_lifted, s.tcpToPart());
  // Static sag under the part's weight along the approach axis (TCP z points down): m g / k_z.
  const double sag = (rel_lifted.translation() - rel_grasp.translation()).z();
  const double expected_sag = s.dims.peg_mass * 9.81 / s.cell->config().grasp.k[2];
  std::printf("[figures] hold 5 s: slip %.3g mm %.3g deg; sag %.3g um (expected %.3g um); max penetration %.3g mm\n",
              slip.translation_m * 1e3, slip.rotation_rad * 180 / std::numbers::pi, sag * 1e6, expected_sag * 1e6,
              s.cell->maxPenetrationSinceReset() * 1e3);
  EXPECT_LT(slip.translation_m, 5e-4);
  EXPECT_NEAR(sag, expected_sag, 0.25 * expected_sag);
  EXPECT_EQ(s.cell->read(s.arm).gripper_status, core::GripperStatus::StoppedOnObjectClosing);
  EXPECT_LT(s.cell->maxPenetrationSinceReset(), kMaxPenetration);
  // Opening lets go: the peg falls back to the table.
  s.drv->gripper(0.03, 0.1);
  EXPECT_FALSE(s.cell->heldPart(s.arm).has_value());
  s.drv->hold(1.0);
  EXPECT_LT(s.cell->truePartPose(s.peg).translation().z(), s.z0() + 0.01);
}

TEST(TwinPhysics, WristSensorReadsAStaticPushOnTheRightAxis) {
  PegScene s;
  ASSERT_EQ(s.grasp(), core::GripperStatus::StoppedOnObjectClosing);
  const Eigen::Vector3d xy(s.peg_xy.x(), s.peg_xy.y(), 0.0);
  s.drv->moveTo(downPose(xy + Eigen::Vector3d(0, 0, s.z0() + s.grasp_height + 0.010)), 0.05);
  s.drv->hold(0.5);
  // Hanging, the sensor reads tool + peg weight along gravity (before zeroing, bias aside).
  const core::Vector6d hanging = s.cell->trueWristWrench(s.arm);
  const double tool_mass = 0.805 + 0.12;              // gripper base and fingers below the sensor (URDF)
  const Pose T_ws = s.cell->read(s.arm).T_world_tcp;  // sensor z is along the TCP z (down)
  EXPECT_NEAR((T_ws.linear() * hanging.head<3>()).z(), -(tool_mass + s.dims.peg_mass) * 9.81, 0.05);
  s.drv->zeroSensor();  // gravity compensation as on the real cell: zero with the part held
  s.drv->moveTo(downPose(xy + Eigen::Vector3d(0, 0, s.z0() + s.grasp_height + 0.002)), 0.02);
  s.cell->resetMaxPenetration();
  s.drv->moveTo(downPose(xy + Eigen::Vector3d(0, 0, s.z0() + s.grasp_height - 0.002)), 0.002,
                [&] { return s.forceWorld().z() > 3.0; });
  const double f_cmd = 20.0;
  const double measured = s.pushDown(f_cmd, 3.0);
  const double truth = s.cell->contactNormalForce("peg", "table");
  const core::Vector6d w = s.cell->read(s.arm).wrench_sensor;
  std::printf(
      "[figures] static push: commanded %.2f N, sensor %.3f N (%.2f%%), table contact %.3f N (%.2f%%), "
      "sensor frame [%.2f %.2f %.2f] N, max penetration %.3g mm\n",
      f_cmd, measured, 100 * (measured - f_cmd) / f_cmd, truth, 100 * (measured - truth) / truth, w[0], w[1], w[2],
      s.cell->maxPenetrationSinceReset() * 1e3);
  EXPECT_NEAR(measured, f_cmd, 0.05 * f_cmd);
  EXPECT_NEAR(measured, truth, 0.05 * truth);
  // Right axis and sign: the table pushes up, i.e. along −z of the sensor (which points down). The
  // small lateral part is real: the peg sits slightly tilted in the compliant grasp, loads one edge
  // of its tip and table friction holds that edge in place.
  EXPECT_NEAR(w[2], -f_cmd, 0.05 * f_cmd);
  EXPECT_LT(w.head<2>().norm(), 0.2 * f_cmd);
  EXPECT_LT(s.cell->maxPenetrationSinceReset(), kMaxPenetration);
}

// Carries the grasped peg over the hole, tip 5 mm above the block top.
void carryOverHole(PegScene& s) {
  ASSERT_EQ(s.grasp(), core::GripperStatus::StoppedOnObjectClosing);
  const double carry_z = s.z0() + s.dims.blockHeight() + 0.005 + s.grasp_height;
  s.drv->moveTo(downPose(Eigen::Vector3d(s.peg_xy.x(), s.peg_xy.y(), carry_z + 0.01)), 0.05);
  s.drv->moveTo(downPose(Eigen::Vector3d(s.hole_xy.x(), s.hole_xy.y(), carry_z + 0.01)), 0.05);
  s.drv->moveTo(downPose(Eigen::Vector3d(s.hole_xy.x(), s.hole_xy.y(), carry_z)), 0.02);
  s.drv->hold(0.5);
  s.drv->zeroSensor();
}

TEST(TwinPhysics, AlignedPegReachesFullDepthWithLowForce) {
  PegScene s;
  carryOverHole(s);
  s.cell->resetMaxPenetration();
  const double floor_z = s.z0() + s.dims.floor_thickness;
  double peak_axial = 0.0;
  const bool done = s.drv->moveTo(
      downPose(Eigen::Vector3d(s.hole_xy.x(), s.hole_xy.y(), floor_z + 0.0005 + s.grasp_height)), 0.005, [&] {
        peak_axial = std::max(peak_axial, std::abs(s.forceWorld().z()));
        return peak_axial > 25.0;  // guard: a jam ends the motion
      });
  s.drv->hold(0.3);
  const double tip_z = s.cell->truePartPose(s.peg).translation().z();
  const Eigen::Vector3d tip_rel =
      s.cell->truePartPose(s.peg).translation() - Eigen::Vector3d(s.hole_xy.x(), s.hole_xy.y(), 0);
  std::printf(
      "[figures] aligned insertion: depth %.3f of %.3f mm, peak axial %.2f N, lateral offset %.3f mm, "
      "max penetration %.3g mm\n",
      (s.z0() + s.dims.blockHeight() - tip_z) * 1e3, s.dims.hole_depth * 1e3, peak_axial,
      tip_rel.head<2>().norm() * 1e3, s.cell->maxPenetrationSinceReset() * 1e3);
  EXPECT_TRUE(done);
  EXPECT_LT(tip_z - floor_z, 0.001);  // full depth (within 1 mm of the floor)
  EXPECT_LT(peak_axial, 20.0);
  EXPECT_LT(tip_rel.head<2>().norm(), s.dims.radial_clearance + 1e-4);
  EXPECT_LT(s.cell->maxPenetrationSinceReset(), kMaxPenetration);
}

TEST(TwinPhysics, MisalignedPegDoesNotEnterAndForceRisesToThePush) {
  TwinConfig cfg;
  SquarePegHole d;
  const double offset = 2.0 * d.radial_clearance + d.peg_chamfer;
  PegScene s(cfg, Eigen::Vector2d(offset, 0.0));
  carryOverHole(s);
  s.cell->resetMaxPenetration();
  const Eigen::Vector3d xy(s.hole_xy.x(), s.hole_xy.y(), 0.0);
  const double top_z = s.z0() + s.dims.blockHeight();
  s.drv->moveTo(downPose(xy + Eigen::Vector3d(0, 0, top_z + 0.002 + s.grasp_height)), 0.02);
  s.drv->moveTo(downPose(xy + Eigen::Vector3d(0, 0, top_z - 0.003 + s.grasp_height)), 0.002,
                [&] { return s.forceWorld().z() > 3.0; });
  const double f_cmd = 15.0;
  const double measured = s.pushDown(f_cmd, 3.0);
  const double tip_z = s.cell->truePartPose(s.peg).translation().z();
  std::printf(
      "[figures] misaligned by %.2f mm: tip %.3f mm above the hole top, force %.2f N of %.1f N, "
      "max penetration %.3g mm\n",
      offset * 1e3, (tip_z - top_z) * 1e3, measured, f_cmd, s.cell->maxPenetrationSinceReset() * 1e3);
  EXPECT_GT(tip_z, top_z - 2e-4);  // resting on the rim, not in the hole
  EXPECT_NEAR(measured, f_cmd, 0.05 * f_cmd);
  EXPECT_GT(s.cell->contactNormalForce("peg", "block"), 0.9 * f_cmd);
  EXPECT_LT(s.cell->maxPenetrationSinceReset(), kMaxPenetration);
}

TEST(TwinPhysics, HardPushTriggersAProtectiveStopOrSlipsTheGrasp) {
  // Driving the held peg 6 mm into the block top by position: the grasp alone (k_z 5e4 N/m) would
  // need 300 N. With a firm grip (200 N, slips at ~320 N) the UR force limit (150 N) stops the
  // arm first; with a weak grip (20 N, slips at ~32 N) the peg slides up in the hand instead.
  for (const double grip : {200.0, 20.0}) {
    SquarePegHole d;
    PegScene s(TwinConfig{}, Eigen::Vector2d(0.01, 0.0));  // hole well away: the peg lands on the top
    s.drv->gripper(0.03, 0.1);
    s.drv->moveTo(downPose(Eigen::Vector3d(s.peg_xy.x(), s.peg_xy.y(), s.z0() + s.grasp_height)), 0.05);
    ASSERT_EQ(s.drv->gripper(0.0, 0.05, grip), core::GripperStatus::StoppedOnObjectClosing);
    const Eigen::Vector3d xy(s.hole_xy.x(), s.hole_xy.y(), 0.0);
    const double top_z = s.z0() + s.dims.blockHeight();
    s.drv->moveTo(downPose(Eigen::Vector3d(s.peg_xy.x(), s.peg_xy.y(), top_z + 0.005 + s.grasp_height)), 0.05);
    s.drv->moveTo(downPose(xy + Eigen::Vector3d(0, 0, top_z + 0.005 + s.grasp_height)), 0.05);
    const Pose rel0 = s.tcpToPart();
    bool refused = false;
    try {
      s.drv->moveTo(downPose(xy + Eigen::Vector3d(0, 0, top_z - 0.006 + s.grasp_height)), 0.01);
    } catch (const std::runtime_error&) {
      refused = true;  // the driver throws when a servo target is refused
    }
    const core::ArmState st = s.cell->read(s.arm);
    if (grip > 100.0) {
      EXPECT_TRUE(refused);
      EXPECT_EQ(st.safety_mode, core::SafetyMode::ProtectiveStop);
      EXPECT_EQ(s.cell->write(s.arm, core::ArmCommand::servo(st.q)).error, core::CommandError::NotReady);
      EXPECT_TRUE(s.cell->heldPart(s.arm).has_value());
      s.drv->hold(1.0);
      EXPECT_TRUE(s.cell->unlockProtectiveStop(s.arm).ok());
      EXPECT_EQ(s.cell->read(s.arm).safety_mode, core::SafetyMode::Normal);
      EXPECT_TRUE(s.cell->write(s.arm, core::ArmCommand::servo(s.cell->read(s.arm).q)).ok());
    } else {
      EXPECT_FALSE(refused);
      EXPECT_EQ(st.safety_mode, core::SafetyMode::Normal);
      EXPECT_TRUE(s.cell->heldPart(s.arm).has_value());
      EXPECT_GT(s.cell->graspSlipEvents(s.arm), 0);
      // Slid towards the palm (TCP −z) by most of the 6 mm overtravel.
      EXPECT_LT((s.tcpToPart().translation() - rel0.translation()).z(), -0.004);
    }
  }
}

// The fingers are kinematic, the table static: Bullet gives the pair contact points but no response.
// The twin turns the overlap into a wrist load (TwinConfig::tool_contact_stiffness_n_per_m), so a
// hand driven down into the table reads the table's push (upwards) and the arm protective-stops.
TEST(TwinPhysics, FingersDrivenIntoTheTableLoadTheWristAndStopTheArm) {
  TwinCell cell(loadTestCell());
  const double z0 = tableTop(cell);
  const int arm = cell.armIndex("right");
  const core::ArmDescription& desc = cell.cellDescription().arm("right");
  const Eigen::Vector3d xy(0.30, -0.30, 0.0);
  ArmDriver probe(cell, arm, desc);
  cell.resetArm(arm, probe.solve(downPose(xy + Eigen::Vector3d(0, 0, z0 + 0.06)), desc.home_q));
  ArmDriver drv(cell, arm, desc);
  drv.gripper(0.0, 0.1);  // closed on nothing
  drv.hold(0.2);
  drv.zeroSensor();
  drv.hold(0.1);
  auto worldForce = [&] {
    const core::ArmState st = cell.read(arm);
    const Pose T_world_sensor = st.T_world_tcp * desc.T_flange_tcp.inverse() * desc.T_flange_sensor;
    return Eigen::Vector3d(T_world_sensor.linear() * st.wrench_sensor.head<3>());
  };
  EXPECT_LT(worldForce().norm(), 1.0);  // in the air
  double tcp_z_at_touch = std::nan("");
  Eigen::Vector3d before_stop = Eigen::Vector3d::Zero();
  bool refused = false;
  try {
    drv.moveTo(downPose(xy + Eigen::Vector3d(0, 0, z0 - 0.005)), 0.01, [&] {
      bool touching = false;
      for (const ContactInfo& c : cell.contacts())
        touching |= (c.body_a == "table" || c.body_b == "table") && c.normal_force_n > 0.0;
      if (touching && std::isnan(tcp_z_at_touch)) tcp_z_at_touch = cell.trueTcpPose(arm).translation().z() - z0;
      if (cell.read(arm).safety_mode == core::SafetyMode::Normal) before_stop = worldForce();
      return false;
    });
  } catch (const std::runtime_error&) {
    refused = true;  // servo targets are refused once the protective stop is on
  }
  drv.hold(0.3);
  const core::ArmState st = cell.read(arm);
  const Eigen::Vector3d f = worldForce();
  std::printf(
      "[figures] closed fingers down into the table at 10 mm/s: first contact at TCP %.3f mm above the top, sensor "
      "before the stop "
      "[%.1f %.1f %.1f] N, after [%.1f %.1f %.1f] N, TCP %.3f mm, stop %d\n",
      tcp_z_at_touch * 1e3, before_stop.x(), before_stop.y(), before_stop.z(), f.x(), f.y(), f.z(),
      (cell.trueTcpPose(arm).translation().z() - z0) * 1e3, st.safety_mode == core::SafetyMode::ProtectiveStop);
  EXPECT_FALSE(std::isnan(tcp_z_at_touch));
  EXPECT_TRUE(refused);
  EXPECT_EQ(st.safety_mode, core::SafetyMode::ProtectiveStop);
  EXPECT_GT(before_stop.z(), 100.0);  // the table pushes the hand up
  EXPECT_LT(before_stop.head<2>().norm(), 0.1 * before_stop.z());
  EXPECT_GT(f.z(), cell.config().protective_stop_force_n);   // still pressed after braking
  EXPECT_LT(cell.currentMaxPenetration(), kMaxPenetration);  // the arm's overlap is not a physics error
}

// A part on the table between open fingers whose tips rest on the table: the table load reaches
// the wrist, the part is untouched and nothing stops.
TEST(TwinPhysics, PartBetweenOpenFingersTouchingTheTableIsUnaffected) {
  TwinCell cell(loadTestCell());
  const double z0 = tableTop(cell);
  const Eigen::Vector3d xy(0.30, -0.30, 0.0);
  const int box = cell.addPart(makeBoxPart("box", {0.02, 0.02, 0.03}, 0.05),
                               Pose(Eigen::Translation3d(xy.x(), xy.y(), z0 + 0.015)));
  const int arm = cell.armIndex("right");
  const core::ArmDescription& desc = cell.cellDescription().arm("right");
  ArmDriver probe(cell, arm, desc);
  cell.resetArm(arm, probe.solve(downPose(xy + Eigen::Vector3d(0, 0, z0 + 0.06)), desc.home_q));
  ArmDriver drv(cell, arm, desc);
  drv.gripper(0.06, 0.1);
  drv.hold(0.2);
  drv.zeroSensor();
  cell.waitForNextCycle();
  const Pose box0 = cell.truePartPose(box);
  // Down until the first table contact, then 0.3 mm further.
  double z_touch = std::nan("");
  drv.moveTo(downPose(xy + Eigen::Vector3d(0, 0, z0 - 0.01)), 0.01, [&] {
    for (const ContactInfo& c : cell.contacts())
      if ((c.body_a == "table" || c.body_b == "table") && c.body_a != "box" && c.body_b != "box") {
        z_touch = cell.trueTcpPose(arm).translation().z();
        return true;
      }
    return false;
  });
  ASSERT_FALSE(std::isnan(z_touch));
  drv.moveTo(downPose(Eigen::Vector3d(xy.x(), xy.y(), z_touch - 0.0003)), 0.002);
  drv.hold(0.5);
  const core::ArmState st = cell.read(arm);
  const Pose T_world_sensor = st.T_world_tcp * desc.T_flange_tcp.inverse() * desc.T_flange_sensor;
  const Eigen::Vector3d f = T_world_sensor.linear() * st.wrench_sensor.head<3>();
  const auto e = core::poseError(box0, cell.truePartPose(box));
  std::printf(
      "[figures] open fingers 0.3 mm into the table around a part (first contact at TCP %.3f mm above the top): "
      "wrist [%.1f %.1f %.1f] N, part moved %.3g mm\n",
      (z_touch - z0) * 1e3, f.x(), f.y(), f.z(), e.translation_m * 1e3);
  EXPECT_EQ(st.safety_mode, core::SafetyMode::Normal);
  EXPECT_GT(f.z(), 5.0);
  EXPECT_LT(f.z(), cell.config().protective_stop_force_n);
  EXPECT_LT(e.translation_m, 1e-6);
  EXPECT_LT(e.rotation_rad, 1e-5);
  EXPECT_FALSE(cell.heldPart(arm).has_value());
}

// Everything a trace records, as raw bytes, for bit-exact comparison.
std::vector<double> traceScenario(std::uint64_t seed) {
  TwinConfig cfg;
  cfg.seed = seed;
  cfg.errors.part_position_sigma_m = 0.001;
  cfg.errors.part_yaw_sigma_rad = 0.01;
  cfg.errors.grasp_offset_sigma_m = 0.0005;
  cfg.errors.grasp_rotation_sigma_rad = 0.005;
  cfg.errors.base_position_sigma_m = 0.0005;
  cfg.errors.base_rotation_sigma_rad = 0.001;
  TwinCell cell(loadTestCell(), cfg);
  const double z0 = tableTop(cell);
  SquarePegHole d;
  d.peg_length = 0.05;
  const int peg = cell.addPart(makeSquarePeg("peg", d), Pose(Eigen::Translation3d(0.30, -0.30, z0)), true);
  const int arm = cell.armIndex("right");
  const core::ArmDescription& desc = cell.cellDescription().arm("right");
  ArmDriver drv(cell, arm, desc);
  cell.resetArm(arm, drv.solve(downPose(Eigen::Vector3d(0.30, -0.30, z0 + 0.1)), desc.home_q));
  drv.setCommanded(cell.read(arm).q);
  std::vector<double> trace;
  auto record = [&] {
    const core::ArmState st = cell.read(arm);
    trace.insert(trace.end(), st.q.data(), st.q.data() + 6);
    trace.insert(trace.end(), st.wrench_sensor.data(), st.wrench_sensor.data() + 6);
    trace.push_back(st.gripper_width_m);
    const Pose p = cell.truePartPose(peg);
    trace.insert(trace.end(), p.data(), p.data() + 16);
  };
  drv.gripper(0.03, 0.1);
  const double dt = cell.controlPeriod();
  for (int i = 0; i < static_cast<int>(1.0 / dt); ++i) {
    const double z = z0 + 0.1 - 0.058 * std::min(1.0, i * dt / 0.8);
    drv.servo(drv.solve(downPose(Eigen::Vector3d(0.30, -0.30, z)), drv.commanded()));
    record();
  }
  if (!cell.write(arm, core::ArmCommand::gripperTo(0.0, 0.05, 60.0)).ok()) return {};
  for (int i = 0; i < static_cast<int>(0.6 / dt); ++i) {
    cell.waitForNextCycle();
    record();
  }
  return trace;
}

TEST(TwinPhysics, SameSeedAndCommandsGiveBitIdenticalTraces) {
  const std::vector<double> a = traceScenario(42), b = traceScenario(42), c = traceScenario(43);
  ASSERT_FALSE(a.empty());
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(double)), 0);
  ASSERT_EQ(a.size(), c.size());
  EXPECT_NE(std::memcmp(a.data(), c.data(), a.size() * sizeof(double)), 0);  // the seed matters
}

TEST(TwinPhysics, LibraryPartModelBecomesATwinBody) {
  // A part-library model (here built by hand: a 30 × 20 × 10 mm box, off-centre mass) goes into
  // the twin with its own compound and mass properties, and settles on the table on its face.
  core::PartModel m;
  m.name = "library_box";
  core::CollisionGeometry g;
  g.type = core::GeometryType::Box;
  g.box_size = {0.03, 0.02, 0.01};
  g.T_link_geometry = Pose(Eigen::Translation3d(0.0, 0.0, 0.005));
  m.compound = {g};
  m.mass.mass = 0.02;
  m.mass.center_of_mass = {0.002, 0.0, 0.004};
  m.mass.inertia = Eigen::Vector3d(0.8e-6, 1.6e-6, 2.2e-6).asDiagonal();
  TwinCell cell(loadTestCell());
  const double z0 = tableTop(cell);
  const int p = cell.addPart(partSpecFromModel(m, false), Pose(Eigen::Translation3d(0.4, 0.0, z0 + 0.002)));
  for (int i = 0; i < static_cast<int>(1.0 / cell.controlPeriod()); ++i) cell.waitForNextCycle();
  const Pose T = cell.truePartPose(p);
  EXPECT_NEAR(T.translation().z(), z0, 5e-5);  // fell 2 mm and rests on its bottom face
  EXPECT_GT(T.linear()(2, 2), std::cos(core::degToRad(0.1)));
  EXPECT_NEAR(cell.contactNormalForce("library_box", "table"), 0.02 * 9.81, 0.02);
  // Fixed: a static body that does not fall.
  m.name = "library_box_fixed";
  const int fixed = cell.addPart(partSpecFromModel(m, true), Pose(Eigen::Translation3d(0.4, 0.1, z0 + 0.01)));
  cell.waitForNextCycle();
  EXPECT_NEAR(cell.truePartPose(fixed).translation().z(), z0 + 0.01, 1e-12);
  m.name = "library_box";
  EXPECT_THROW(cell.addPart(partSpecFromModel(m, false), Pose::Identity()), std::invalid_argument)
      << "same part name twice";
}

// The protective stop's averaging window (TwinConfig::protective_stop_window_s) is checked; zero
// means one physics step, as before the window existed.
TEST(TwinPhysics, ProtectiveStopWindowIsValidated) {
  TwinConfig bad;
  bad.protective_stop_window_s = 0.5;
  EXPECT_THROW(TwinCell(loadTestCell(), bad), std::invalid_argument);
  bad.protective_stop_window_s = -0.001;
  EXPECT_THROW(TwinCell(loadTestCell(), bad), std::invalid_argument);
  TwinConfig single;
  single.protective_stop_window_s = 0.0;
  EXPECT_NO_THROW(TwinCell(loadTestCell(), single));
}

// A given base calibration error moves the arm's true base (the physics) and not what read()'s
// joints give through the calibrated kinematics: the true TCP is off by exactly that motion.
TEST(TwinPhysics, GivenBaseErrorMovesTheTrueArmNotItsCalibratedKinematics) {
  TwinConfig cfg;
  const Pose delta = Eigen::Translation3d(0.001, -0.0005, 0.0008) *
                     Eigen::AngleAxisd(0.2 * M_PI / 180.0, Eigen::Vector3d(1.0, 2.0, -1.0).normalized());
  cfg.errors.base_error_by_arm["right"] = delta;
  TwinCell cell(loadTestCell(), cfg);
  const int arm = cell.armIndex("right");
  const core::ArmDescription& desc = cell.cellDescription().arm("right");
  EXPECT_TRUE(cell.trueBasePose(arm).isApprox(desc.T_world_base * delta, 1e-12));
  const Pose believed = desc.kinematics().tcpInWorld(cell.read(arm).q);
  const Pose expected_true = desc.T_world_base * delta * desc.T_world_base.inverse() * believed;
  EXPECT_LT((cell.trueTcpPose(arm).translation() - expected_true.translation()).norm(), 1e-9);
  EXPECT_GT((cell.trueTcpPose(arm).translation() - believed.translation()).norm(), 5e-4);
  const int left = cell.armIndex("left");
  EXPECT_TRUE(cell.trueBasePose(left).isApprox(cell.cellDescription().arm("left").T_world_base, 1e-15))
      << "the other arm keeps its calibrated base";

  TwinConfig unknown;
  unknown.errors.base_error_by_arm["middle"] = delta;
  EXPECT_THROW(TwinCell(loadTestCell(), unknown), std::invalid_argument);
  TwinConfig nan;
  nan.errors.base_error_by_arm["right"] = Pose(Eigen::Translation3d(std::nan(""), 0.0, 0.0));
  EXPECT_THROW(TwinCell(loadTestCell(), nan), std::invalid_argument);
}

}  // namespace
}  // namespace twinsert::twin
