#include <gtest/gtest.h>

#include <functional>
#include <nlohmann/json.hpp>
#include <sstream>

#include "twinsert/compliance/insertion.hpp"
#include "twinsert/compliance/parameters.hpp"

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
  // World torque on the tool about the TCP (the scripted sensor sits at the TCP).
  using TorqueFn = std::function<Eigen::Vector3d(const Pose& T_world_tcp)>;
  void setTorque(TorqueFn f) { torque_ = std::move(f); }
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
    state_.wrench_sensor.tail<3>() =
        torque_ ? Eigen::Vector3d(R_world_sensor.transpose() * torque_(state_.T_world_tcp)) : Eigen::Vector3d::Zero();
  }

  core::ArmKinematics kin_;
  ArmState state_;
  WrenchFn wrench_;
  TorqueFn torque_;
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

// The push of a floor at height floor_z on a TCP at p (the contact stiffness of surfaceWithHole).
Eigen::Vector3d floorPush(const Eigen::Vector3d& p, double floor_z) {
  return Eigen::Vector3d(0, 0, p.z() < floor_z ? 2e4 * (floor_z - p.z()) : 0.0);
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

// A strategy is a recipe of pieces: Auto takes the strategy's own, a set piece replaces it, and
// the parameter table reads and writes them by name (as they run).
TEST(InsertionRecipe, AutoPiecesAreTheStrategysAndSetPiecesReplaceThem) {
  InsertionParameters p;
  Recipe r = resolvedRecipe(p);
  EXPECT_EQ(r.approach, ApproachKind::Linear);
  EXPECT_EQ(r.search, SearchKind::PaperSpiral);
  EXPECT_EQ(r.insertion, InsertionKind::Impedance);
  p.strategy = Strategy::Guided;
  r = resolvedRecipe(p);
  EXPECT_EQ(r.approach, ApproachKind::Guarded);
  EXPECT_EQ(r.search, SearchKind::GuidedSpiral);
  EXPECT_EQ(r.insertion, InsertionKind::GuidedSeating);
  setInsertionParameter(p, "search", "hop");
  setInsertionParameter(p, "insertion", "impedance");
  EXPECT_EQ(resolvedRecipe(p).search, SearchKind::Hop);
  EXPECT_EQ(choiceInsertionParameter(p, "search"), "hop");
  EXPECT_EQ(choiceInsertionParameter(p, "insertion"), "impedance");
  EXPECT_EQ(choiceInsertionParameter(p, "approach"), "guarded") << "auto reads as the strategy's piece";
  setInsertionParameter(p, "search", "auto");
  EXPECT_EQ(resolvedRecipe(p).search, SearchKind::GuidedSpiral);
  for (const char* name : {"approach", "search", "insertion"}) {
    try {
      setInsertionParameter(p, name, "spiral");
      ADD_FAILURE() << name << " took 'spiral'";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  }
  EXPECT_EQ(resolvedRecipe(p).insertion, InsertionKind::Impedance) << "a refused value changes nothing";
}

TEST(InsertionRecipe, EachPieceChecksItsOwnParameters) {
  ScriptedArm arm;
  InsertionParameters hop;
  hop.recipe.search = SearchKind::Hop;  // with the paper strategy: a piece needs no strategy
  try {
    const InsertionController refused(arm.kinematics(), Pose::Identity(), hop, goalDown(), 0.008);
    ADD_FAILURE() << "a hop search without a lift was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("hop_lift_m"), std::string::npos) << e.what();
  }
  InsertionParameters seating;
  seating.recipe.insertion = InsertionKind::GuidedSeating;
  seating.guided_insert_speed_mps = 0.0;
  EXPECT_THROW(InsertionController(arm.kinematics(), Pose::Identity(), seating, goalDown(), 0.008),
               std::invalid_argument);
  InsertionParameters paper_with_guided_zeroes;  // the paper's pieces do not need the guided ones
  paper_with_guided_zeroes.guided_insert_speed_mps = 0.0;
  paper_with_guided_zeroes.fast_approach_speed_mps = 0.0;
  EXPECT_NO_THROW(InsertionController(arm.kinematics(), Pose::Identity(), paper_with_guided_zeroes, goalDown(), 0.008));
}

// Pieces of the two strategies combined without code: the paper's spiral behind the guarded
// approach, then the guided seating. It finds the offset hole and inserts, and each piece shows:
// the approach is faster than the paper's, the search follows the Rodrigues points.
TEST(InsertionRecipe, PiecesOfBothStrategiesCombine) {
  double linear_s[2], impedance_s[2];
  for (int k = 0; k < 2; ++k) {
    ScriptedArm arm;
    const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
    InsertionParameters params;
    if (k == 1) {
      params.recipe.approach = ApproachKind::Guarded;
      params.recipe.insertion = InsertionKind::GuidedSeating;
    }
    InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
    const Eigen::Vector2d hole = start.head<2>() + Eigen::Vector2d(0.0012, -0.0009);
    arm.setWrench(surfaceWithHole(start, hole, 0.0004));
    c.start(arm.state());
    bool paper_spiral = false;
    while (!c.finished() && arm.cycles() < 20000) {
      arm.apply(c.step(arm.state()));
      paper_spiral = paper_spiral || c.spiral() != nullptr;
    }
    ASSERT_TRUE(c.result().success) << k << ": " << abortReasonName(c.result().reason) << ": " << c.result().message;
    EXPECT_TRUE(paper_spiral) << "the paper's spiral searched";
    EXPECT_GE(c.result().final_depth_m, kDepth - 0.0005);
    EXPECT_LT((arm.state().T_world_tcp.translation().head<2>() - hole).norm(), 0.0004);
    linear_s[k] = c.result().phase_time_s[0];
    impedance_s[k] = c.result().phase_time_s[2];
  }
  EXPECT_LT(linear_s[1], 0.6 * linear_s[0]) << "the guarded approach";
  EXPECT_LT(impedance_s[1], impedance_s[0]) << "the guided seating";
}

TEST(Insertion, TraceExportsEveryCycle) {
  ScriptedArm arm;
  InsertionController c(arm.kinematics(), Pose::Identity(), InsertionParameters{}, goalDown(), ScriptedArm::kPeriod);
  c.start(arm.state());
  for (int i = 0; i < 25; ++i) arm.apply(c.step(arm.state()));
  ASSERT_EQ(c.trace().size(), 25u);
  EXPECT_EQ(c.trace().front().phase, Phase::LinearSearch);
  EXPECT_NEAR(c.trace()[24].t_s, 24 * ScriptedArm::kPeriod, 1e-12);
  // Every sample survives its wire form exactly.
  for (const TraceSample& s : c.trace()) {
    const TraceSample back = traceSampleFromJson(nlohmann::json::parse(traceSampleToJson(s).dump()));
    EXPECT_EQ(back.t_s, s.t_s);
    EXPECT_EQ(back.p_world_command, s.p_world_command);
  }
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

// The tool's turn about v = -z since `R_start` (positive: counter-clockwise seen along v).
double yawAboutV(const Pose& T_world_tcp, const Eigen::Matrix3d& R_start) {
  const Eigen::AngleAxisd aa(T_world_tcp.linear() * R_start.transpose());
  return aa.angle() * aa.axis().dot(Eigen::Vector3d(0, 0, -1));
}

// A hole turned by `hole_yaw` about v whose walls, once the peg is in (below the surface), twist
// the tool towards that yaw with `k` N·m/rad.
struct YawedHole {
  double hole_yaw = 0.0, k = 2.0;
  double surface_z = 0.0;
  Eigen::Matrix3d R_start = Eigen::Matrix3d::Identity();
  Eigen::Vector3d operator()(const Pose& T) const {
    if (T.translation().z() > surface_z) return Eigen::Vector3d::Zero();
    return Eigen::Vector3d(0, 0, -1) * k * (hole_yaw - yawAboutV(T, R_start));
  }
};

// A hole right under the start whose fit is tight from 3 to 7 mm in (10 N of sliding resistance,
// above the contact threshold): the linear search meets it below the surface and the insertion
// pushes through it for a couple of seconds; the bottom is kDepth in.
ScriptedArm::WrenchFn tightHole(const Eigen::Vector3d& start) {
  return [=](const Eigen::Vector3d& p) {
    const double in = start.z() - kApproach - p.z();
    if (in >= kDepth) return Eigen::Vector3d(0, 0, 2e4 * (in - kDepth));
    return Eigen::Vector3d(0, 0, in > 0.003 && in < 0.007 ? 10.0 : 0.0);
  };
}

TEST(InsertionYaw, ComplianceTurnsTheToolWithTheWallsTwistAndIsOffByDefault) {
  for (const double admittance : {0.0, 1.0}) {
    ScriptedArm arm;
    const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
    YawedHole hole;
    hole.hole_yaw = 0.026;  // 1.5 deg
    hole.surface_z = start.z() - kApproach;
    hole.R_start = arm.state().T_world_tcp.linear();
    arm.setWrench(tightHole(start));
    arm.setTorque(hole);
    InsertionParameters params;
    params.yaw_admittance_radps_per_nm = admittance;
    InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
    c.start(arm.state());
    while (!c.finished() && arm.cycles() < 20000) arm.apply(c.step(arm.state()));
    ASSERT_TRUE(c.result().success) << abortReasonName(c.result().reason);
    const double yaw = yawAboutV(arm.state().T_world_tcp, hole.R_start);
    if (admittance == 0.0) {
      EXPECT_NEAR(yaw, 0.0, 1e-9) << "the paper's insertion holds the orientation";
      EXPECT_EQ(c.result().final_yaw_rad, 0.0);
    } else {
      // Turns until the twist is inside the dead band: k (yaw_hole - yaw) <= dead band.
      EXPECT_NEAR(yaw, hole.hole_yaw - params.yaw_dead_band_nm / hole.k, 0.002);
      EXPECT_NEAR(c.result().final_yaw_rad, yaw, 1e-4) << "the last command, one cycle ahead of the arm";
    }
  }
}

TEST(InsertionYaw, TurnStopsAtItsLimit) {
  ScriptedArm arm;
  const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
  YawedHole hole;
  hole.hole_yaw = 0.3;
  hole.surface_z = start.z() - kApproach;
  hole.R_start = arm.state().T_world_tcp.linear();
  arm.setWrench(tightHole(start));
  arm.setTorque(hole);
  InsertionParameters params;
  params.yaw_admittance_radps_per_nm = 5.0;
  params.yaw_max_rad = 0.04;
  InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
  c.start(arm.state());
  double most = 0.0;
  while (!c.finished() && arm.cycles() < 20000) {
    arm.apply(c.step(arm.state()));
    most = std::max(most, std::abs(yawAboutV(arm.state().T_world_tcp, hole.R_start)));
  }
  EXPECT_NEAR(most, 0.04, 1e-6);
}

TEST(InsertionYaw, SearchOverAFlatFaceDoesNotTurn) {
  // Friction twists the tool while it slides over the face; the turn waits for a dip, which a
  // flat face never gives, so the search ends without a turn.
  ScriptedArm arm;
  const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
  arm.setWrench(surfaceWithHole(start, start.head<2>() + Eigen::Vector2d(0.008, 0.0), 0.0004));
  arm.setTorque([&](const Pose& T) {
    return T.translation().z() < start.z() - kApproach ? Eigen::Vector3d(0, 0, -0.2) : Eigen::Vector3d::Zero();
  });
  InsertionParameters params;
  params.yaw_admittance_radps_per_nm = 1.0;
  params.spiral_max_radius_m = 0.002;
  InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
  const Eigen::Matrix3d R_start = arm.state().T_world_tcp.linear();
  c.start(arm.state());
  while (!c.finished() && arm.cycles() < 50000) arm.apply(c.step(arm.state()));
  EXPECT_EQ(c.result().reason, AbortReason::HoleNotFound);
  EXPECT_NEAR(yawAboutV(arm.state().T_world_tcp, R_start), 0.0, 1e-9);
}

// A conical dimple (no hole) `depth` deep and `radius` wide at `centre`: its wall pushes the tool
// towards the centre as hard as it pushes it up (45 degrees).
ScriptedArm::WrenchFn surfaceWithDimple(const Eigen::Vector3d& start, const Eigen::Vector2d& centre, double radius,
                                        double depth) {
  return [=](const Eigen::Vector3d& p) {
    const Eigen::Vector2d d = p.head<2>() - centre;
    const double sink = d.norm() < radius ? std::min(depth, radius - d.norm()) : 0.0;
    const double surface_z = start.z() - kApproach - sink;
    const double penetration = surface_z - p.z();
    if (penetration <= 0) return Eigen::Vector3d(Eigen::Vector3d::Zero());
    Eigen::Vector3d f(0, 0, 2e4 * penetration);
    if (sink > 0.0 && sink < depth && d.norm() > 1e-9) f.head<2>() = -2e4 * penetration * d.normalized();
    return f;
  };
}

TEST(InsertionDip, HoldWaitsInTheDipThenResumes) {
  // The spiral passes over a dimple: with the dip hold the reference waits there for the hold
  // time (a chamfer would centre the part meanwhile), then the search goes on; without it, the
  // spiral never waits more than a few cycles on one point.
  auto longest_wait = [](double hold_s, AbortReason& reason) {
    ScriptedArm arm;
    const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
    arm.setWrench(surfaceWithDimple(start, start.head<2>() + Eigen::Vector2d(0.0015, 0.0), 0.0005, 0.00035));
    InsertionParameters params;
    params.spiral_dip_hold_s = hold_s;
    params.spiral_max_radius_m = 0.003;
    params.spiral_step_time_s = 0.1;  // the paper's robot's pace: slow enough to sink into the dimple
    InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
    c.start(arm.state());
    long longest = 0, run = 0, index = -1;
    while (!c.finished() && arm.cycles() < 50000) {
      arm.apply(c.step(arm.state()));
      if (c.phase() != Phase::SpiralSearch) continue;
      run = c.spiralIndex() == index ? run + 1 : 0;
      index = c.spiralIndex();
      longest = std::max(longest, run);
    }
    reason = c.result().reason;
    return longest;
  };
  AbortReason with_hold = AbortReason::None, without = AbortReason::None;
  EXPECT_GE(longest_wait(0.5, with_hold), static_cast<long>(0.45 / ScriptedArm::kPeriod));
  EXPECT_EQ(with_hold, AbortReason::HoleNotFound) << "the hold ends and the search goes on to its radius";
  EXPECT_LT(longest_wait(0.0, without), static_cast<long>(0.2 / ScriptedArm::kPeriod));
  EXPECT_EQ(without, AbortReason::HoleNotFound);
}

TEST(Insertion, LateralAdmittanceStaysInsideTheSearchRadius) {
  // A steady sideways push (a wall the search keeps meeting) cannot carry the search further than
  // its radius from where it began: the path and the admittance's offset together, in both
  // strategies (bounding the offset alone allowed twice the radius).
  for (const Strategy strategy : {Strategy::Paper, Strategy::Guided}) {
    ScriptedArm arm;
    const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
    auto surface = surfaceWithHole(start, start.head<2>() + Eigen::Vector2d(0.05, 0.0), 0.0004);
    arm.setWrench([&](const Eigen::Vector3d& p) {
      Eigen::Vector3d f = surface(p);
      if (f.z() > 0) f.x() = -12.0;
      return f;
    });
    InsertionParameters params;
    params.strategy = strategy;
    params.spiral_max_radius_m = 0.002;
    params.spiral_timeout_s = 5.0;
    InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
    c.start(arm.state());
    double farthest = 0.0;
    while (!c.finished() && arm.cycles() < 50000) {
      arm.apply(c.step(arm.state()));
      if (c.phase() == Phase::SpiralSearch)
        farthest = std::max(farthest, (arm.state().T_world_tcp.translation() - start).head<2>().norm());
    }
    EXPECT_GT(farthest, 0.9 * params.spiral_max_radius_m) << strategyName(strategy) << ": the push reached the edge";
    EXPECT_LE(farthest, params.spiral_max_radius_m + 1e-6) << strategyName(strategy);
  }
}

TEST(Insertion, LateralSpeedCapStopsTheAdmittanceOscillatingInAStiffBore) {
  // The part in a bore: a lateral wall of 2e5 N/m round a centre 0.1 mm from the start, with the
  // spiral's reference all but still, so what moves is the admittance. At the files' 2 mm/s per N
  // and 8 ms its loop gain is 3.2, beyond the 2 at which a discrete integrator overshoots (in the
  // twin: the manifold's and rj45's guided force-limit aborts, the offset swinging ±0.5 mm a cycle).
  // Uncapped, the swing grows until the force limit trips; capped at 10 mm/s, the wall centres
  // the part and the force settles inside the dead band.
  struct Outcome {
    AbortReason reason;
    double settled_lateral_n;  // largest lateral force from 0.2 s into the search
  };
  auto run = [](double cap_mps) {
    ScriptedArm arm;
    const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
    auto surface = surfaceWithHole(start, start.head<2>() + Eigen::Vector2d(0.05, 0.0), 0.0004);
    const Eigen::Vector2d centre = start.head<2>() + Eigen::Vector2d(0.0001, 0.0);
    arm.setWrench([&](const Eigen::Vector3d& p) {
      Eigen::Vector3d f = surface(p);
      if (f.z() > 0) f.head<2>() = -2e5 * (p.head<2>() - centre);
      return f;
    });
    InsertionParameters params;
    params.spiral_lateral_admittance_mps_per_n = 0.002;
    params.spiral_lateral_max_speed_mps = cap_mps;
    params.spiral_step_time_s = 100.0;
    params.spiral_timeout_s = 1.5;
    params.force_limit_n = 300.0;  // the wall's first push is 60 N (the reference starts 0.3 mm off)
    InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
    c.start(arm.state());
    double search_t0 = -1.0, settled = 0.0;
    while (!c.finished() && arm.cycles() < 50000) {
      arm.apply(c.step(arm.state()));
      const TraceSample& s = c.trace().back();
      if (s.phase != Phase::SpiralSearch) continue;
      if (search_t0 < 0.0) search_t0 = s.t_s;
      if (s.t_s - search_t0 > 0.2) settled = std::max(settled, s.force_world.head<2>().norm());
    }
    return Outcome{c.result().reason, settled};
  };
  const Outcome uncapped = run(0.0), capped = run(0.01);
  EXPECT_EQ(uncapped.reason, AbortReason::ForceLimit) << "uncapped, the admittance overshoots";
  EXPECT_EQ(capped.reason, AbortReason::PhaseTimeout) << "capped, the search goes on until its timeout";
  EXPECT_LT(capped.settled_lateral_n, InsertionParameters{}.spiral_lateral_dead_band_n + 0.1);
}

TEST(Insertion, RetractGivesWayToTheWallThatTrippedTheAbort) {
  // A sideways push growing with the depth (50 N at 1 mm) trips the force limit. Straight out, the
  // retract keeps its line under that load; with the lateral admittance it also moves along the
  // push, no faster than a quarter of the retract speed, until the wall lets go.
  double yielded[2] = {0.0, 0.0};
  for (int k = 0; k < 2; ++k) {
    ScriptedArm arm;
    const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
    InsertionParameters params;
    params.retract_lateral_admittance_mps_per_n = k == 0 ? 0.0 : 0.0005;
    InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
    arm.setWrench([&](const Eigen::Vector3d& p) {
      return Eigen::Vector3d(50.0 * std::clamp((start.z() - p.z()) / 0.001, 0.0, 1.0), 0, 0);
    });
    c.start(arm.state());
    double x_abort = std::nan(""), largest_step = 0.0, x_prev = 0.0;
    while (!c.finished() && arm.cycles() < 5000) {
      arm.apply(c.step(arm.state()));
      const Eigen::Vector3d p = arm.state().T_world_tcp.translation();
      if (c.phase() != Phase::Retract) continue;
      if (std::isnan(x_abort)) x_abort = x_prev = p.x();
      if (start.z() - p.z() > 1e-6) {  // still on the way out
        largest_step = std::max(largest_step, std::abs(p.x() - x_prev));
        yielded[k] = p.x() - x_abort;
      }
      x_prev = p.x();
    }
    EXPECT_EQ(c.result().reason, AbortReason::ForceLimit);
    EXPECT_EQ(c.phase(), Phase::Failed);
    EXPECT_LT((arm.state().T_world_tcp.translation() - start).norm(), 0.0005) << "back at the start";
    EXPECT_LE(largest_step, 0.25 * params.retract_speed_mps * ScriptedArm::kPeriod + 1e-7);
  }
  EXPECT_NEAR(yielded[0], 0.0, 1e-6) << "straight out without the admittance";
  EXPECT_GT(yielded[1], 0.0001) << "along the push with it";
}

TEST(InsertionYaw, YawSearchTurnsToTheNextAngleAfterAFailedPass) {
  // A hole that only takes the part within 0.5 deg of +1.3 deg: the first pass (start orientation)
  // misses it, the second, turned one step, finds it. The turn and the return to the spiral's
  // start are gradual (no joint moves more than 0.01 rad a cycle); without the yaw search the
  // search ends after one pass.
  for (const double search : {0.0, 0.035}) {
    ScriptedArm arm;
    const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
    const Eigen::Matrix3d R_start = arm.state().T_world_tcp.linear();
    const auto flat = surfaceWithHole(start, start.head<2>() + Eigen::Vector2d(0.0008, 0.0), 0.0004);
    const auto blocked = surfaceWithHole(start, start.head<2>() + Eigen::Vector2d(0.05, 0.0), 0.0004);
    arm.setWrench([&](const Eigen::Vector3d& p) {
      const bool aligned = std::abs(yawAboutV(arm.state().T_world_tcp, R_start) - 0.023) < 0.009;
      return aligned ? flat(p) : blocked(p);
    });
    InsertionParameters params;
    params.spiral_max_radius_m = 0.0015;
    params.spiral_yaw_search_rad = search;
    params.spiral_yaw_step_rad = 0.023;
    params.spiral_timeout_s = 60.0;
    InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
    c.start(arm.state());
    double largest_joint_step = 0.0;
    while (!c.finished() && arm.cycles() < 50000) {
      const Joint6 before = arm.state().q;
      arm.apply(c.step(arm.state()));
      if (c.phase() == Phase::SpiralSearch)
        largest_joint_step = std::max(largest_joint_step, (arm.state().q - before).cwiseAbs().maxCoeff());
    }
    if (search == 0.0) {
      EXPECT_EQ(c.result().reason, AbortReason::HoleNotFound);
      EXPECT_EQ(c.result().search_passes, 1);
      EXPECT_NE(c.result().message.find("1 pass"), std::string::npos) << c.result().message;
    } else {
      ASSERT_TRUE(c.result().success) << abortReasonName(c.result().reason) << ": " << c.result().message;
      EXPECT_EQ(c.result().search_passes, 2);
      EXPECT_NEAR(yawAboutV(arm.state().T_world_tcp, R_start), 0.023, 0.002);
      EXPECT_LT(largest_joint_step, 0.01);
    }
  }
}

TEST(Insertion, DeepSinkCountsAsFoundWhateverTheForce) {
  // Tight pegs carry the search's preload as friction: the force never falls below the release
  // threshold. Sunk beyond hole_found_depth_m the search ends found; without it, it goes on.
  for (const double found_depth : {0.0, 0.0008}) {
    ScriptedArm arm;
    const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
    const Eigen::Vector2d hole = start.head<2>() + Eigen::Vector2d(0.0008, 0.0);
    arm.setWrench([=](const Eigen::Vector3d& p) {
      const double entry = start.z() - kApproach;
      const bool over = (p.head<2>() - hole).norm() < 0.0004;
      if (!over) return Eigen::Vector3d(0, 0, p.z() < entry ? 2e4 * (entry - p.z()) : 0.0);
      if (entry - p.z() >= kDepth) return Eigen::Vector3d(0, 0, 2e4 * (entry - p.z() - kDepth));
      return Eigen::Vector3d(0, 0, p.z() < entry ? 6.0 : 0.0);  // friction in the hole, above the release force
    });
    InsertionParameters params;
    params.hole_found_depth_m = found_depth;
    params.spiral_dip_hold_s = 3.0;   // the search waits over the hole while the part sinks
    params.spiral_step_time_s = 0.1;  // the paper's robot's pace: over the hole long enough to dip
    params.spiral_max_radius_m = 0.0015;
    InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
    c.start(arm.state());
    while (c.phase() == Phase::LinearSearch) arm.apply(c.step(arm.state()));
    while (c.phase() == Phase::SpiralSearch && arm.cycles() < 50000) arm.apply(c.step(arm.state()));
    if (found_depth > 0.0)
      EXPECT_EQ(c.phase(), Phase::Impedance);
    else
      EXPECT_NE(c.phase(), Phase::Impedance) << "never found by the force criterion";
  }
}

TEST(Insertion, FalseFindResumesTheSpiral) {
  // A 1.2 mm deep pocket on the way (the part drops in and the force goes: a find) before the
  // real hole: the insertion stalls on the pocket's floor near the surface. With the resume the
  // spiral goes on from where it was and finds the hole; without it the insertion times out.
  for (const double resume_s : {0.0, 0.5}) {
    ScriptedArm arm;
    const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
    // The pocket under the spiral's first points, the hole further out on the other side.
    const Eigen::Vector2d u = planeStartDirection(Eigen::Vector3d(0, 0, -1)).head<2>();
    const Eigen::Vector2d pocket = start.head<2>() + 0.0005 * u;
    const Eigen::Vector2d hole = start.head<2>() - 0.0018 * u;
    arm.setWrench([=](const Eigen::Vector3d& p) {
      double floor_z = start.z() - kApproach;
      if ((p.head<2>() - pocket).norm() < 0.0004) floor_z -= 0.0012;
      if ((p.head<2>() - hole).norm() < 0.0004) floor_z -= kDepth;
      return floorPush(p, floor_z);
    });
    InsertionParameters params;
    params.spiral_resume_time_s = resume_s;
    params.impedance_timeout_s = 3.0;
    InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
    c.start(arm.state());
    while (!c.finished() && arm.cycles() < 50000) arm.apply(c.step(arm.state()));
    if (resume_s == 0.0) {
      EXPECT_EQ(c.result().reason, AbortReason::Jammed)
          << c.result().message << " success " << c.result().success << " depth " << c.result().final_depth_m
          << " radius at find " << c.result().spiral_radius_at_find_m << " spiral " << c.result().phase_time_s[1];
    } else {
      ASSERT_TRUE(c.result().success) << abortReasonName(c.result().reason) << ": " << c.result().message;
      const Eigen::Vector3d end = arm.state().T_world_tcp.translation();
      EXPECT_LT((end.head<2>() - hole).norm(), 0.0004) << "in the real hole";
    }
  }
}

TEST(InsertionEase, PushEasesForTheSetTimeBeforeSuccessAndIsOffByDefault) {
  // The hole right under the start: the part meets the bottom with the linear search's push, below
  // the nominal surface, so the depth counts from that assumed surface and the insertion waits
  // for the seat (no progress under the push for seat_time_s: a part handed over short would
  // otherwise be let go short of its stop). Off, it then succeeds with the push still on; on, the
  // push eases to ease_push_force_n for ease_time_s first, still at depth.
  for (const double ease_s : {0.0, 0.4}) {
    ScriptedArm arm;
    const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
    arm.setWrench(surfaceWithHole(start, start.head<2>(), 0.002));
    InsertionParameters params;
    params.ease_time_s = ease_s;
    params.ease_push_force_n = 0.5;
    InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
    c.start(arm.state());
    double in_at = -1.0;
    while (!c.finished() && arm.cycles() < 5000) {
      arm.apply(c.step(arm.state()));
      // In: on the bottom with the contact force (the controller sees it in its next step).
      if (in_at < 0.0 && -arm.state().wrench_sensor.z() > params.contact_force_n) {
        in_at = arm.state().time_s;
      }
    }
    ASSERT_TRUE(c.result().success) << abortReasonName(c.result().reason) << ": " << c.result().message;
    ASSERT_GE(in_at, 0.0);
    const double axial_end = -arm.state().wrench_sensor.z();
    const double end_depth = start.z() - kApproach - arm.state().T_world_tcp.translation().z();
    if (ease_s == 0.0) {
      // Seated: the push builds to the impedance's and the soft bottom stops giving (about 0.13 s),
      // then seat_time_s without progress.
      EXPECT_GE(arm.state().time_s - in_at, params.seat_time_s) << "success only once seated";
      EXPECT_LE(arm.state().time_s - in_at, params.seat_time_s + 0.2) << "success once seated";
      EXPECT_GT(axial_end, params.contact_force_n) << "let go with the push on";
    } else {
      // The search's admittance eases it (time constant about 0.13 s on this 2e4 N/m bottom).
      EXPECT_GE(arm.state().time_s - in_at, params.seat_time_s + ease_s);
      EXPECT_LE(arm.state().time_s - in_at, params.seat_time_s + 0.2 + ease_s);
      // From the seated push (12 N) rather than the contact force: e^-3 of it is left.
      EXPECT_LE(axial_end, params.ease_push_force_n + 0.75) << "eased";
      EXPECT_GT(axial_end, 0.0) << "let go resting on the bottom";
      EXPECT_GT(end_depth, kDepth - goalDown().depth_tolerance_m) << "still at depth";
    }
  }
}

TEST(InsertionHop, SearchMovesOnlyInTheAirAndFindsTheHole) {
  // The hop search never moves the part sideways while it presses on the face (no drag at any
  // friction); the sliding guided search does. Both find the offset hole and insert.
  for (const double lift : {0.0, 0.001}) {
    ScriptedArm arm;
    const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
    const Eigen::Vector2d hole = start.head<2>() + Eigen::Vector2d(0.0012, -0.0009);
    arm.setWrench(surfaceWithHole(start, hole, 0.0004));
    InsertionParameters params;
    params.strategy = Strategy::Guided;
    params.hop_lift_m = lift;
    if (lift > 0.0) params.recipe.search = SearchKind::Hop;
    params.guided_pitch_m = 0.0004;
    InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
    c.start(arm.state());
    double dragged_m = 0.0;  // lateral travel while pressing on the face
    int hops = 0;
    bool pressing_before = false;
    while (!c.finished() && arm.cycles() < 50000) {
      const Eigen::Vector2d before = arm.state().T_world_tcp.translation().head<2>();
      const bool searching = c.phase() == Phase::SpiralSearch;
      arm.apply(c.step(arm.state()));
      const bool pressing = -arm.state().wrench_sensor.z() > params.spiral_release_force_n;
      if (searching && pressing && pressing_before)
        dragged_m += (arm.state().T_world_tcp.translation().head<2>() - before).norm();
      if (searching && pressing && !pressing_before) ++hops;
      pressing_before = pressing;
    }
    ASSERT_TRUE(c.result().success) << "lift " << lift << ": " << abortReasonName(c.result().reason) << ": "
                                    << c.result().message;
    EXPECT_LT((arm.state().T_world_tcp.translation().head<2>() - hole).norm(), 0.0004);
    if (lift > 0.0) {
      EXPECT_LT(dragged_m, 1e-6) << "hopped, not dragged";
      EXPECT_GT(hops, 10) << "one landing per pitch along the spiral";
    } else {
      EXPECT_GT(dragged_m, 0.001) << "the sliding search drags the part over the face";
    }
  }
}

// The guided hop search over a small area: 1 mm lift, 0.4 mm pitch, 1.5 mm radius.
InsertionParameters hopSearchParams() {
  InsertionParameters params;
  params.strategy = Strategy::Guided;
  params.recipe.search = SearchKind::Hop;
  params.hop_lift_m = 0.001;
  params.guided_pitch_m = 0.0004;
  params.spiral_max_radius_m = 0.0015;
  return params;
}

TEST(InsertionHop, LandingBelowTheFaceIsAFind) {
  // A 0.3 mm deep recess (a sleeve dropping over its boss, a chamfer) in a face the part cannot
  // sink into further: a landing that much below the face's contact depth ends the search there.
  for (const double found_drop : {0.00015, 0.0005}) {
    ScriptedArm arm;
    const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
    const Eigen::Vector2d recess = start.head<2>() + Eigen::Vector2d(-0.0008, 0.0006);
    arm.setWrench([=](const Eigen::Vector3d& p) {
      double floor_z = start.z() - kApproach;
      if ((p.head<2>() - recess).norm() < 0.0005) floor_z -= 0.0003;
      return floorPush(p, floor_z);
    });
    InsertionParameters params = hopSearchParams();
    params.hop_found_drop_m = found_drop;
    InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
    c.start(arm.state());
    while (c.phase() == Phase::LinearSearch) arm.apply(c.step(arm.state()));
    while (c.phase() == Phase::SpiralSearch && arm.cycles() < 50000) arm.apply(c.step(arm.state()));
    if (found_drop < 0.0003) {
      ASSERT_EQ(c.phase(), Phase::Impedance) << "found the recess";
      EXPECT_LT((arm.state().T_world_tcp.translation().head<2>() - recess).norm(), 0.0005);
    } else {
      EXPECT_NE(c.phase(), Phase::Impedance) << "a 0.3 mm recess is not a 0.5 mm find";
      EXPECT_EQ(c.result().reason, AbortReason::HoleNotFound) << c.result().message;
    }
  }
}

TEST(InsertionHop, YawProbesTurnAtAFalseFindUntilThePinsLineUp) {
  // A sleeve's recess (0.3 mm) that the part drops into at any yaw, with the pins' bores below it
  // open only within 0.3 deg of +0.57 deg: the first find stalls on the recess floor. With the
  // yaw probes the search lands there again turned +0.57 deg and goes in; without them it hops on
  // along the spiral and never gets in.
  for (const double probe : {0.0, 0.01}) {
    ScriptedArm arm;
    const Eigen::Vector3d start = arm.state().T_world_tcp.translation();
    const Eigen::Matrix3d R_start = arm.state().T_world_tcp.linear();
    const Eigen::Vector2d spot = start.head<2>() + Eigen::Vector2d(0.0008, 0.0);
    arm.setWrench([&](const Eigen::Vector3d& p) {
      double floor_z = start.z() - kApproach;
      if ((p.head<2>() - spot).norm() < 0.0005) {
        const bool lined_up = std::abs(yawAboutV(arm.state().T_world_tcp, R_start) - 0.01) < 0.005;
        floor_z -= lined_up ? kDepth : 0.0003;
      }
      return floorPush(p, floor_z);
    });
    InsertionParameters params = hopSearchParams();
    params.hop_yaw_probe_rad = probe;
    params.impedance_timeout_s = 3.0;
    InsertionController c(arm.kinematics(), Pose::Identity(), params, goalDown(), ScriptedArm::kPeriod);
    c.start(arm.state());
    while (!c.finished() && arm.cycles() < 50000) arm.apply(c.step(arm.state()));
    if (probe > 0.0) {
      ASSERT_TRUE(c.result().success) << abortReasonName(c.result().reason) << ": " << c.result().message;
      EXPECT_NEAR(c.result().final_yaw_rad, 0.01, 0.005);
      EXPECT_LT((arm.state().T_world_tcp.translation().head<2>() - spot).norm(), 0.0005);
    } else {
      EXPECT_FALSE(c.result().success) << "never turned, never in";
    }
  }
}

}  // namespace
}  // namespace twinsert::compliance
