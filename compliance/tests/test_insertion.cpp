#include <gtest/gtest.h>

#include <functional>
#include <nlohmann/json.hpp>
#include <sstream>

#include "twinsert/compliance/insertion.hpp"

namespace twinsert::compliance {
namespace {

using core::ArmCommand;
using core::ArmState;
using core::Joint6;
using core::Pose;

// A UR3 that tracks every servo target exactly, with a scripted wrench: enough to check the
// controller's sequencing and geometry cycle by cycle without physics.
class ScriptedArm {
 public:
  using WrenchFn = std::function<Eigen::Vector3d(const Eigen::Vector3d& p_world_tcp)>;  // world force

  ScriptedArm() : kin_(core::UrKinematics(core::UrDhParameters::ur3()), Pose::Identity(), tcpOffset()) {
    state_.q << 0.0, -1.2, 1.5, -1.9, -M_PI / 2, 0.0;  // gripper pointing down, well inside the workspace
    state_.q_target = state_.q;
    refresh();
  }

  static Pose tcpOffset() {
    Pose T = Pose::Identity();
    T.translation().z() = 0.148;
    return T;
  }

  const core::ArmKinematics& kinematics() const { return kin_; }
  const ArmState& state() const { return state_; }
  ArmState& mutableState() { return state_; }
  void setWrench(WrenchFn f) { wrench_ = std::move(f); }
  void setSensorRotation(const Eigen::Matrix3d& R_tcp_sensor) { R_tcp_sensor_ = R_tcp_sensor; }

  void apply(const ArmCommand& c) {
    if (c.motion == core::MotionCommand::Servo) {
      state_.qd = (c.q_servo - state_.q) / kPeriod;
      state_.q = c.q_servo;
      state_.q_target = c.q_servo;
    } else {
      state_.qd.setZero();
    }
    state_.time_s += kPeriod;
    ++cycles_;
    refresh();
  }

  long cycles() const { return cycles_; }
  static constexpr double kPeriod = 0.008;

 private:
  void refresh() {
    state_.T_world_tcp = kin_.tcpInWorld(state_.q);
    const Eigen::Vector3d f_world = wrench_ ? wrench_(state_.T_world_tcp.translation()) : Eigen::Vector3d::Zero();
    const Eigen::Matrix3d R_world_sensor = state_.T_world_tcp.linear() * R_tcp_sensor_;
    state_.wrench_sensor.head<3>() = R_world_sensor.transpose() * f_world;
    state_.wrench_sensor.tail<3>().setZero();
  }

  core::ArmKinematics kin_;
  ArmState state_;
  WrenchFn wrench_;
  Eigen::Matrix3d R_tcp_sensor_ = Eigen::Matrix3d::Identity();
  long cycles_ = 0;
};

constexpr double kApproach = 0.005;  // start 5 mm above the entry surface
constexpr double kDepth = 0.010;

InsertionGoal goalDown() {
  InsertionGoal g;
  g.insertion_direction_world = -Eigen::Vector3d::UnitZ();
  g.approach_distance_m = kApproach;
  g.insertion_depth_m = kDepth;
  g.depth_tolerance_m = 0.0005;
  return g;
}

// A flat surface kApproach below the start with a hole of `capture` radius centred at `hole_xy`;
// contact stiffness 2e4 N/m; inside the hole the bottom is kDepth deeper.
ScriptedArm::WrenchFn surfaceWithHole(const Eigen::Vector3d& start, const Eigen::Vector2d& hole_xy, double capture) {
  return [=](const Eigen::Vector3d& p) {
    const bool over_hole = (p.head<2>() - hole_xy).norm() < capture;
    const double surface_z = start.z() - kApproach - (over_hole ? kDepth : 0.0);
    const double penetration = surface_z - p.z();
    return Eigen::Vector3d(0, 0, penetration > 0 ? 2e4 * penetration : 0.0);
  };
}

TEST(Insertion, LinearSearchStopsInTheCycleTheThresholdIsCrossed) {
  ScriptedArm arm;
  const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
  InsertionParameters params;
  InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
  arm.setWrench(surfaceWithHole(start, Eigen::Vector2d(5, 5), 0.001));  // no hole nearby
  c.start(arm.state());
  long crossing_cycle = -1;
  while (c.phase() == Phase::LinearSearch && arm.cycles() < 2000) {
    const double axial = arm.state().wrench_sensor.head<3>().norm();
    if (crossing_cycle < 0 && axial > params.contact_force_n) crossing_cycle = arm.cycles();
    const Eigen::Vector3d before = arm.state().T_world_tcp.translation();
    const ArmCommand cmd = c.step(arm.state());
    if (c.phase() != Phase::LinearSearch) {
      // The command issued in the crossing cycle no longer advances along v.
      arm.apply(cmd);
      EXPECT_LE(start.z() - arm.state().T_world_tcp.translation().z(), start.z() - before.z() + 1e-9);
      break;
    }
    arm.apply(cmd);
  }
  ASSERT_EQ(c.phase(), Phase::SpiralSearch);
  EXPECT_EQ(arm.cycles(), crossing_cycle + 1) << "phase changed in the first cycle whose reading crossed";
  // Contact at the surface: 5 mm plus the 8 N / 2e4 N/m spring, reached at the approach speed.
  EXPECT_NEAR(c.result().phase_time_s[0], (kApproach + 8.0 / 2e4) / params.approach_speed_mps, 0.02);
}

TEST(Insertion, SpiralSamplesAreExactlyTheRodriguesPoints) {
  ScriptedArm arm;
  const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
  InsertionParameters params;
  params.spiral_step_time_s = 2 * ScriptedArm::kPeriod;  // a spiral point every second cycle
  InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
  arm.setWrench(surfaceWithHole(start, Eigen::Vector2d(5, 5), 0.001));
  c.start(arm.state());
  while (c.phase() == Phase::LinearSearch) arm.apply(c.step(arm.state()));
  ASSERT_EQ(c.phase(), Phase::SpiralSearch);
  const SpiralPath& s = *c.spiral();
  const Eigen::Vector3d v(0, 0, -1);
  const Eigen::Vector3d u = planeStartDirection(v);
  const Eigen::Vector3d centre = s.point(0) - params.spiral_start_radius_m * u;
  int checked = 0;
  for (int k = 0; k < 400 && c.phase() == Phase::SpiralSearch; ++k) {
    arm.apply(c.step(arm.state()));
    if (k % 2 == 1) {  // at whole spiral steps the command sits on point i exactly (plus axial preload)
      const long i = c.spiralIndex();
      const double theta = static_cast<double>(i) * params.spiral_delta_theta_rad;
      const double r = params.spiral_start_radius_m +
                       static_cast<double>(i) * params.spiral_pitch_m * params.spiral_delta_theta_rad / (2 * M_PI);
      Eigen::Matrix3d K;
      K << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
      const Eigen::Matrix3d R = Eigen::Matrix3d::Identity() + std::sin(theta) * K + (1 - std::cos(theta)) * K * K;
      const Eigen::Vector3d expected = centre + r * R * u;
      const Eigen::Vector3d lateral = arm.state().T_world_tcp.translation();
      ASSERT_NEAR(lateral.x(), expected.x(), 1e-9) << "step " << i;
      ASSERT_NEAR(lateral.y(), expected.y(), 1e-9) << "step " << i;
      ++checked;
    }
  }
  EXPECT_GT(checked, 100);
}

TEST(Insertion, SpiralPathSpeedCapKeepsThePointsAndLimitsTheSpeed) {
  // Without the cap the fixed step time makes the path speed grow with the radius; with it the
  // command never moves faster than the cap between cycles, and the points stay the same.
  auto run = [](double cap, double& max_speed, Eigen::Vector3d& point_40) {
    ScriptedArm arm;
    const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
    InsertionParameters params;
    params.spiral_max_path_speed_mps = cap;
    params.spiral_max_radius_m = 0.003;
    InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
    arm.setWrench(surfaceWithHole(start, Eigen::Vector2d(5, 5), 0.001));
    c.start(arm.state());
    while (c.phase() == Phase::LinearSearch) arm.apply(c.step(arm.state()));
    max_speed = 0.0;
    Eigen::Vector3d before = arm.state().T_world_tcp.translation();
    // The first cycle steps out to the start radius (0.3 mm) in both: the path starts after it.
    for (int skip = 0; skip < 2; ++skip) arm.apply(c.step(arm.state()));
    before = arm.state().T_world_tcp.translation();
    while (c.phase() == Phase::SpiralSearch && arm.cycles() < 100000) {
      arm.apply(c.step(arm.state()));
      const Eigen::Vector3d now = arm.state().T_world_tcp.translation();
      if (c.phase() == Phase::SpiralSearch)
        max_speed = std::max(max_speed, (now - before).head<2>().norm() / ScriptedArm::kPeriod);
      before = now;
    }
    point_40 = c.spiral()->point(40);
  };
  double fast = 0.0, capped = 0.0;
  Eigen::Vector3d p_fast, p_capped;
  run(0.0, fast, p_fast);
  run(0.01, capped, p_capped);
  EXPECT_GT(fast, 0.015);
  EXPECT_LE(capped, 0.01 * 1.05);
  EXPECT_LT((p_fast - p_capped).norm(), 1e-12);
}

TEST(Insertion, FindsAnOffsetHoleAndInsertsToFullDepth) {
  ScriptedArm arm;
  const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
  InsertionParameters params;
  InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
  arm.setWrench(surfaceWithHole(start, start.head<2>() + Eigen::Vector2d(0.0012, -0.0009), 0.0004));
  c.start(arm.state());
  while (!c.finished() && arm.cycles() < 20000) arm.apply(c.step(arm.state()));
  ASSERT_TRUE(c.result().success) << abortReasonName(c.result().reason) << ": " << c.result().message;
  EXPECT_GT(c.result().phase_time_s[1], 0.0);
  EXPECT_NEAR(c.result().spiral_radius_at_find_m, 0.0015, 0.0006);
  EXPECT_GE(c.result().final_depth_m, kDepth - 0.0005);
  EXPECT_LT(c.result().peak_force_n, params.force_limit_n);
  const Eigen::Vector3d end = arm.state().T_world_tcp.translation();
  EXPECT_LT((end.head<2>() - (start.head<2>() + Eigen::Vector2d(0.0012, -0.0009))).norm(), 0.0004);
}

TEST(Insertion, HoleBeyondTheSearchRadiusFailsCleanlyAndRetracts) {
  ScriptedArm arm;
  const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
  InsertionParameters params;
  params.spiral_max_radius_m = 0.002;
  InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
  arm.setWrench(surfaceWithHole(start, start.head<2>() + Eigen::Vector2d(0.004, 0.0), 0.0004));
  c.start(arm.state());
  while (!c.finished() && arm.cycles() < 50000) arm.apply(c.step(arm.state()));
  EXPECT_EQ(c.phase(), Phase::Failed);
  EXPECT_EQ(c.result().reason, AbortReason::HoleNotFound);
  EXPECT_LT(c.result().peak_force_n, params.force_limit_n);
  EXPECT_LT((arm.state().T_world_tcp.translation() - start).norm(), 0.0005) << "retracted to the start pose";
  EXPECT_GT(c.result().retract_time_s, 0.0);
}

TEST(Insertion, ForceLimitAbortsAndRetracts) {
  ScriptedArm arm;
  const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
  InsertionParameters params;
  params.contact_force_n = 8.0;
  InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
  // A lateral 50 N push as soon as the arm has moved 1 mm.
  arm.setWrench([&](const Eigen::Vector3d& p) {
    return (start - p).norm() > 0.001 ? Eigen::Vector3d(50, 0, 0) : Eigen::Vector3d::Zero();
  });
  c.start(arm.state());
  while (!c.finished() && arm.cycles() < 5000) arm.apply(c.step(arm.state()));
  EXPECT_EQ(c.result().reason, AbortReason::ForceLimit);
  EXPECT_EQ(c.phase(), Phase::Failed);
}

TEST(Insertion, StopIsHonouredInTheNextCycle) {
  ScriptedArm arm;
  InsertionController c(arm.kinematics(), Pose::Identity(), InsertionParameters{}, goalDown(), ScriptedArm::kPeriod);
  c.start(arm.state());
  for (int i = 0; i < 10; ++i) arm.apply(c.step(arm.state()));
  c.requestStop();
  const ArmCommand cmd = c.step(arm.state());
  EXPECT_EQ(cmd.motion, core::MotionCommand::Stop);
  EXPECT_EQ(c.phase(), Phase::Stopped);
  EXPECT_EQ(c.result().reason, AbortReason::StopRequested);
}

TEST(Insertion, ProtectiveStopEndsTheInsertion) {
  ScriptedArm arm;
  InsertionController c(arm.kinematics(), Pose::Identity(), InsertionParameters{}, goalDown(), ScriptedArm::kPeriod);
  c.start(arm.state());
  arm.apply(c.step(arm.state()));
  arm.mutableState().safety_mode = core::SafetyMode::ProtectiveStop;
  EXPECT_EQ(c.step(arm.state()).motion, core::MotionCommand::Stop);
  EXPECT_EQ(c.result().reason, AbortReason::RobotFault);
}

TEST(Insertion, WrenchIsRotatedFromTheSensorFrame) {
  // Sensor turned 90 deg about the TCP z axis: the controller must still see the surface's push
  // along -v and stop at the same height as with an aligned sensor.
  double contact_z[2];
  for (int variant = 0; variant < 2; ++variant) {
    ScriptedArm arm;
    const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
    Pose T_tcp_sensor = Pose::Identity();
    if (variant == 1) T_tcp_sensor.linear() = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    arm.setSensorRotation(T_tcp_sensor.linear());
    arm.setWrench(surfaceWithHole(start, Eigen::Vector2d(5, 5), 0.001));
    InsertionController c(arm.kinematics(), T_tcp_sensor, InsertionParameters{}, goalDown(), ScriptedArm::kPeriod);
    c.start(arm.state());
    while (c.phase() == Phase::LinearSearch) arm.apply(c.step(arm.state()));
    contact_z[variant] = arm.state().T_world_tcp.translation().z();
  }
  EXPECT_NEAR(contact_z[0], contact_z[1], 1e-12);
}

TEST(Insertion, RejectsInconsistentParameters) {
  ScriptedArm arm;
  InsertionParameters p;
  p.contact_force_n = 50.0;  // above the force limit
  EXPECT_THROW(InsertionController(arm.kinematics(), Pose::Identity(), p, goalDown(), 0.008), std::invalid_argument);
  InsertionGoal g = goalDown();
  g.insertion_depth_m = 0.0;
  EXPECT_THROW(InsertionController(arm.kinematics(), Pose::Identity(), InsertionParameters{}, g, 0.008),
               std::invalid_argument);
}

TEST(Insertion, TraceExportsEveryCycle) {
  ScriptedArm arm;
  InsertionController c(arm.kinematics(), Pose::Identity(), InsertionParameters{}, goalDown(), ScriptedArm::kPeriod);
  c.start(arm.state());
  for (int i = 0; i < 25; ++i) arm.apply(c.step(arm.state()));
  ASSERT_EQ(c.trace().size(), 25u);
  std::ostringstream csv;
  writeTraceCsv(c.trace(), csv);
  const std::string text = csv.str();
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 26);
  EXPECT_EQ(text.rfind("t_s,phase,x,y,z", 0), 0u);
  const auto json = nlohmann::json::parse(traceToJson(c.trace()));
  EXPECT_EQ(json["t_s"].size(), 25u);
  EXPECT_EQ(json["phase"][0], "linear");
  EXPECT_NEAR(json["t_s"][24].get<double>(), 24 * ScriptedArm::kPeriod, 1e-12);
}

TEST(InsertionGuided, FindsAnOffsetHoleAndInsertsToFullDepthFasterThanThePaper) {
  double total[2];
  for (int k = 0; k < 2; ++k) {
    ScriptedArm arm;
    const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
    InsertionParameters params;
    params.strategy = k == 0 ? Strategy::Paper : Strategy::Guided;
    InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
    const Eigen::Vector2d hole = start.head<2>() + Eigen::Vector2d(0.0012, -0.0009);
    arm.setWrench(surfaceWithHole(start, hole, 0.0004));
    c.start(arm.state());
    while (!c.finished() && arm.cycles() < 20000) arm.apply(c.step(arm.state()));
    ASSERT_TRUE(c.result().success) << strategyName(params.strategy) << ": " << abortReasonName(c.result().reason)
                                    << ": " << c.result().message;
    EXPECT_GT(c.result().phase_time_s[1], 0.0);
    EXPECT_GE(c.result().final_depth_m, kDepth - 0.0005);
    EXPECT_LT(c.result().peak_force_n, params.force_limit_n);
    EXPECT_LT((arm.state().T_world_tcp.translation().head<2>() - hole).norm(), 0.0004);
    total[k] = c.result().total_time_s;
  }
  EXPECT_LT(total[1] * 1.5, total[0]) << "paper " << total[0] << " s, guided " << total[1] << " s";
}

TEST(InsertionGuided, ApproachesFastThenMeetsTheSurfaceAtTheContactSpeed) {
  ScriptedArm arm;
  const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
  InsertionParameters params;
  params.strategy = Strategy::Guided;
  InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
  arm.setWrench(surfaceWithHole(start, Eigen::Vector2d(5, 5), 0.001));
  c.start(arm.state());
  double last_z = start.z(), speed = 0.0, speed_at_contact = 0.0;
  while (c.phase() == Phase::LinearSearch && arm.cycles() < 2000) {
    speed_at_contact = speed;  // of the last cycle that still moved along v
    arm.apply(c.step(arm.state()));
    const double z = arm.state().T_world_tcp.translation().z();
    speed = (last_z - z) / ScriptedArm::kPeriod;
    last_z = z;
  }
  ASSERT_EQ(c.phase(), Phase::SpiralSearch);
  EXPECT_NEAR(speed_at_contact, params.approach_speed_mps, 1e-6);
  const double paper_time = (kApproach + 8.0 / 2e4) / params.approach_speed_mps;
  EXPECT_LT(c.result().phase_time_s[0], 0.6 * paper_time);
}

TEST(InsertionGuided, PartAlreadyOverTheHoleGoesStraightToTheInsertion) {
  ScriptedArm arm;
  const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
  InsertionParameters params;
  params.strategy = Strategy::Guided;
  InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
  arm.setWrench(surfaceWithHole(start, start.head<2>(), 0.001));
  c.start(arm.state());
  while (c.phase() == Phase::LinearSearch && arm.cycles() < 2000) arm.apply(c.step(arm.state()));
  EXPECT_EQ(c.phase(), Phase::Impedance);
  while (!c.finished() && arm.cycles() < 5000) arm.apply(c.step(arm.state()));
  EXPECT_TRUE(c.result().success) << c.result().message;
  EXPECT_EQ(c.result().phase_time_s[1], 0.0);
}

TEST(InsertionGuided, HoleBeyondTheSearchRadiusFailsCleanlyAndRetracts) {
  ScriptedArm arm;
  const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
  InsertionParameters params;
  params.strategy = Strategy::Guided;
  params.spiral_max_radius_m = 0.002;
  InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
  arm.setWrench(surfaceWithHole(start, start.head<2>() + Eigen::Vector2d(0.0, 0.004), 0.0004));
  c.start(arm.state());
  while (!c.finished() && arm.cycles() < 50000) arm.apply(c.step(arm.state()));
  EXPECT_EQ(c.phase(), Phase::Failed);
  EXPECT_EQ(c.result().reason, AbortReason::HoleNotFound);
  EXPECT_LT(c.result().peak_force_n, params.force_limit_n);
  EXPECT_LT((arm.state().T_world_tcp.translation() - start).norm(), 0.0005) << "retracted to the start pose";
  EXPECT_GT(c.result().retract_time_s, 0.0);
}

}  // namespace
}  // namespace twinsert::compliance
