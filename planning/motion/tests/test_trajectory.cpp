#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <stdexcept>
#include <vector>

#include "test_support.hpp"
#include "twinsert/planning/motion.hpp"

namespace twinsert::planning {
namespace {

using core::Joint6;

ArmJointLimits uniformLimits(double v, double a) {
  ArmJointLimits l;
  l.lower = Joint6::Constant(-2.0 * M_PI);
  l.upper = Joint6::Constant(2.0 * M_PI);
  l.max_velocity = Joint6::Constant(v);
  l.max_acceleration = Joint6::Constant(a);
  return l;
}

Joint6 along0(double x) {
  Joint6 q = Joint6::Zero();
  q[0] = x;
  return q;
}

// Samples the trajectory finely and checks the velocity and (finite-difference) acceleration
// limits, continuity, rest at every waypoint and the waypoints themselves.
void checkTrajectory(const JointTrajectory& traj, const std::vector<Joint6>& path, const ArmJointLimits& limits,
                     double v_scale = 1.0, double a_scale = 1.0) {
  const double T = traj.duration();
  const double dt = 1e-4;
  Joint6 prev_q = traj.position(0.0), prev_v = traj.velocity(0.0);
  EXPECT_EQ(prev_v, Joint6::Zero());
  for (double t = dt; t <= T + 0.5 * dt; t += dt) {
    const Joint6 q = traj.position(t), v = traj.velocity(t);
    for (int i = 0; i < 6; ++i) {
      ASSERT_LE(std::abs(v[i]), v_scale * limits.max_velocity[i] * (1.0 + 1e-9)) << "t = " << t << " joint " << i;
      const double acc = (v[i] - prev_v[i]) / dt;
      ASSERT_LE(std::abs(acc), a_scale * limits.max_acceleration[i] * (1.0 + 1e-6) + 1e-9) << "t = " << t;
      // Position changes no faster than the velocity limit allows (continuity).
      ASSERT_LE(std::abs(q[i] - prev_q[i]), v_scale * limits.max_velocity[i] * dt * (1.0 + 1e-6) + 1e-12);
    }
    prev_q = q;
    prev_v = v;
  }
  EXPECT_EQ(traj.velocity(T), Joint6::Zero());
  EXPECT_EQ(traj.start(), path.front());
  EXPECT_EQ(traj.end(), path.back());
  EXPECT_EQ(traj.position(T), path.back());
  // Segment ends are the waypoints, reached at rest.
  const auto& segs = traj.segments();
  ASSERT_EQ(segs.size() + 1, path.size());
  for (size_t k = 0; k < segs.size(); ++k) {
    EXPECT_EQ(segs[k].q_from, path[k]);
    EXPECT_EQ(segs[k].q_to, path[k + 1]);
    EXPECT_LT((traj.position(segs[k].t_start) - path[k]).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LT((traj.position(segs[k].t_start + segs[k].duration) - path[k + 1]).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LT(traj.velocity(segs[k].t_start + segs[k].duration).norm(), 1e-12);
  }
}

TEST(TimeParameterize, TrapezoidDurationByHand) {
  // 2 rad at 1 rad/s and 2 rad/s^2: 0.5 s up (0.25 rad), 1.5 s cruise (1.5 rad), 0.5 s down.
  const ArmJointLimits l = uniformLimits(1.0, 2.0);
  const std::vector<Joint6> path{along0(0.0), along0(2.0)};
  const JointTrajectory traj = timeParameterize(path, l);
  ASSERT_EQ(traj.segments().size(), 1u);
  EXPECT_NEAR(traj.duration(), 2.5, 1e-12);
  EXPECT_NEAR(traj.segments()[0].t_accel, 0.5, 1e-12);
  EXPECT_NEAR(traj.velocity(1.0)[0], 1.0, 1e-12);
  EXPECT_NEAR(traj.position(0.5)[0], 0.25, 1e-12);
  EXPECT_NEAR(traj.position(1.25)[0], 1.0, 1e-12);
  checkTrajectory(traj, path, l);
}

TEST(TimeParameterize, TriangleDurationByHand) {
  // 0.2 rad at 2 rad/s^2 never reaches 1 rad/s: t = 2 sqrt(d / a) = 2 sqrt(0.1).
  const ArmJointLimits l = uniformLimits(1.0, 2.0);
  const std::vector<Joint6> path{along0(0.3), along0(0.1)};
  const JointTrajectory traj = timeParameterize(path, l);
  EXPECT_NEAR(traj.duration(), 2.0 * std::sqrt(0.1), 1e-12);
  EXPECT_NEAR(traj.segments()[0].t_accel, std::sqrt(0.1), 1e-12);
  EXPECT_NEAR(traj.velocity(std::sqrt(0.1))[0], -2.0 * std::sqrt(0.1), 1e-12);  // peak a t
  checkTrajectory(traj, path, l);
}

TEST(TimeParameterize, SlowestJointSetsTheProfile) {
  // Joint 0 moves 1 rad at 1 rad/s; joint 5 moves 3 rad at 2 rad/s: joint 5 needs longer.
  ArmJointLimits l = uniformLimits(1.0, 10.0);
  l.max_velocity[5] = 2.0;
  Joint6 b = Joint6::Zero();
  b[0] = 1.0;
  b[5] = 3.0;
  const std::vector<Joint6> path{Joint6::Zero(), b};
  const JointTrajectory traj = timeParameterize(path, l);
  // Joint 5 alone: V = 2/3, A = 10/3 per unit s; T = 1/V + V/A = 1.5 + 0.2.
  EXPECT_NEAR(traj.duration(), 1.7, 1e-12);
  const Joint6 v = traj.velocity(0.85);
  EXPECT_NEAR(v[5], 2.0, 1e-12);
  EXPECT_NEAR(v[0], 2.0 / 3.0, 1e-12);  // in sync: same fraction of its distance
  checkTrajectory(traj, path, l);
}

TEST(TimeParameterize, RandomPathWithinUrLimits) {
  const ArmJointLimits& l = test::leftLimits();
  std::mt19937_64 rng(3);
  std::vector<Joint6> path;
  for (int k = 0; k < 6; ++k) path.push_back(test::randomInLimits(rng, l) * 0.3);
  const JointTrajectory traj = timeParameterize(path, l);
  checkTrajectory(traj, path, l);
  const JointTrajectory slow = timeParameterize(path, l, 0.5, 0.25);
  checkTrajectory(slow, path, l, 0.5, 0.25);
  EXPECT_GT(slow.duration(), traj.duration() * 1.9);
}

TEST(TimeParameterize, SingleAndRepeatedStates) {
  const ArmJointLimits l = uniformLimits(1.0, 2.0);
  const JointTrajectory one = timeParameterize({along0(0.4)}, l);
  EXPECT_FALSE(one.empty());
  EXPECT_EQ(one.duration(), 0.0);
  EXPECT_EQ(one.position(1.0), along0(0.4));
  EXPECT_EQ(one.velocity(0.0), Joint6::Zero());
  EXPECT_EQ(timeParameterize({along0(0.4), along0(0.4), along0(0.4)}, l).duration(), 0.0);
  const JointTrajectory repeated = timeParameterize({along0(0.0), along0(0.0), along0(2.0), along0(2.0)}, l);
  EXPECT_EQ(repeated.segments().size(), 1u);
  EXPECT_NEAR(repeated.duration(), 2.5, 1e-12);
}

TEST(TimeParameterize, RejectsBadArguments) {
  const ArmJointLimits l = uniformLimits(1.0, 2.0);
  EXPECT_THROW(timeParameterize({}, l), std::invalid_argument);
  EXPECT_THROW(timeParameterize({along0(0.0), along0(1.0)}, l, 0.0), std::invalid_argument);
  EXPECT_THROW(timeParameterize({along0(0.0), along0(1.0)}, l, 1.5), std::invalid_argument);
  EXPECT_THROW(timeParameterize({along0(0.0), along0(1.0)}, l, 1.0, -0.1), std::invalid_argument);
  EXPECT_THROW(timeParameterize({along0(0.0), along0(1.0)}, uniformLimits(0.0, 2.0)), std::invalid_argument);
}

TEST(JointTrajectory, ReconstructsFromItsSegments) {
  const ArmJointLimits& l = test::leftLimits();
  std::mt19937_64 rng(4);
  std::vector<Joint6> path;
  for (int k = 0; k < 4; ++k) path.push_back(test::randomInLimits(rng, l) * 0.2);
  const JointTrajectory a = timeParameterize(path, l);
  const JointTrajectory b(a.segments());
  for (double t = -0.1; t < a.duration() + 0.1; t += 0.013) {
    EXPECT_EQ(a.position(t), b.position(t));
    EXPECT_EQ(a.velocity(t), b.velocity(t));
  }
  EXPECT_EQ(a.position(-1.0), path.front());  // clamped
  EXPECT_EQ(a.position(1e9), path.back());
}

TEST(JointTrajectory, RejectsInconsistentSegments) {
  TrajectorySegment s;
  s.q_from = along0(0.0);
  s.q_to = along0(1.0);
  s.duration = 2.0;
  s.t_accel = 0.5;
  EXPECT_NO_THROW(JointTrajectory({s}));
  TrajectorySegment gap = s;
  gap.q_from = along0(1.1);
  gap.q_to = along0(2.0);
  gap.t_start = 2.0;
  EXPECT_THROW(JointTrajectory({s, gap}), std::invalid_argument);  // position jump
  TrajectorySegment late = s;
  late.q_from = along0(1.0);
  late.q_to = along0(2.0);
  late.t_start = 2.5;
  EXPECT_THROW(JointTrajectory({s, late}), std::invalid_argument);  // time gap
  TrajectorySegment bad = s;
  bad.t_accel = 1.5;
  EXPECT_THROW(JointTrajectory({bad}), std::invalid_argument);  // t_accel > duration / 2
  bad = s;
  bad.duration = 0.0;
  bad.t_accel = 0.0;
  EXPECT_THROW(JointTrajectory({bad}), std::invalid_argument);  // moves in no time
  bad = s;
  bad.t_start = 1.0;
  EXPECT_THROW(JointTrajectory({bad}), std::invalid_argument);  // must start at 0
  EXPECT_TRUE(JointTrajectory(std::vector<TrajectorySegment>{}).empty());
  EXPECT_THROW(JointTrajectory().start(), std::out_of_range);
}

}  // namespace
}  // namespace twinsert::planning
