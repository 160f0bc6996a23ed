// Motion planning for one arm of the cell: collision-free joint-space paths (RRT-Connect from OMPL)
// in the CollisionWorld, an independent path validator, straight-line Cartesian TCP moves (approach
// and retreat) and time parameterization of joint paths. docs/motion.md describes the models.
//
// Joint vectors are in the cell's arm_joints order (base to wrist 3); "joint N" in messages counts
// from 1 (joint 1 = shoulder pan, joint 6 = wrist 3).
//
// Thread safety: the functions use only their arguments (the CollisionWorld is not thread safe: one
// per thread, see collision_world.hpp). OMPL's log level is the one process-wide thing touched:
// planArmMotion() lowers OMPL's console output to warnings and errors if it was more verbose.
#pragma once

#include <atomic>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "twinsert/core/cell.hpp"
#include "twinsert/core/frames.hpp"
#include "twinsert/core/ur_kinematics.hpp"
#include "twinsert/planning/collision_world.hpp"

namespace twinsert::planning {

// Joint limits used by motion planning and time parameterization.
struct ArmJointLimits {
  core::Joint6 lower, upper;      // rad
  core::Joint6 max_velocity;      // rad/s
  core::Joint6 max_acceleration;  // rad/s^2
};

// From the arm's URDF (position and velocity limits of arm.arm_joints) and a uniform acceleration
// limit. The default 3.0 rad/s^2 is about twice UR movej's default (1.4 rad/s^2) and well inside
// what a UR3 reaches with a light payload, so planned motions are brisk but not aggressive; pass
// 1.4 to match movej. Throws std::invalid_argument for a non-positive or non-finite acceleration.
ArmJointLimits armJointLimits(const core::ArmDescription& arm, double max_acceleration = 3.0);

struct RrtConnectOptions {
  double time_budget_s = 0.5;    // wall time for RRTConnect's solve (not counting simplification)
  double range_rad = 0.2;        // RRTConnect step (the authors' newer code uses 0.2 rad)
  double check_step_rad = 0.02;  // state validity resolution along edges, on every joint (max-norm)
  // Clearance the path keeps from everything the arm may not touch, m (0: touching is the only
  // failure). What execution adds to a plan (servo tracking at the waypoints, parts settling where
  // they were placed, calibration) must fit in it. The search keeps c = min(clearance_m, half the
  // clearance of the start and of the goal) at its sampled states, and the returned path is then
  // certified continuously (certifyClearance) to keep c / 2 on every configuration of it.
  double clearance_m = 0.0;
  bool simplify = true;  // OMPL PathSimplifier (reduce vertices, shortcuts, reduce vertices), checked again after
  double simplify_budget_s = 0.1;
  std::uint64_t seed = 1;  // OMPL RNG seed: same seed + same world => same path
  // Cooperative cancellation (server shutdown): when set and true, the solve ends at its next
  // check and the motion fails. Not owned; must outlive the call.
  const std::atomic<bool>* cancel = nullptr;
};

struct MotionPlanResult {
  bool success = false;
  // Empty on success; else e.g. "start configuration in collision: left/wrist_3_link with table",
  // "goal configuration out of joint limits: joint 3 = 6.5 rad", "no path found within 0.5 s".
  std::string failure_reason;
  // Start first, goal last; consecutive states' straight segments are collision free at
  // check_step_rad. Empty on failure.
  std::vector<core::Joint6> path;
  double planning_time_s = 0.0;  // wall, checks + RRT + simplification
  double simplify_time_s = 0.0;
  // With clearance_m > 0: the clearance certified on every configuration of the path (m).
  double certified_clearance_m = 0.0;
};

// Plans a collision-free joint-space path for `arm` from start to goal in `world` as it is now (the
// other arm, fixtures, table, free and attached parts are obstacles; an attached part moves with its
// arm). The world's configuration of `arm` is restored before returning. If the straight segment
// start→goal is already free it is returned directly, without running RRT. Deterministic for a seed
// as long as neither time budget runs out. Throws std::invalid_argument for an unknown arm or
// options out of range (non-positive budgets, range or step).
MotionPlanResult planArmMotion(CollisionWorld& world, std::string_view arm, const core::Joint6& start,
                               const core::Joint6& goal, const ArmJointLimits& limits,
                               const RrtConnectOptions& options = {});

// Independent validation (for tests and for checking plans): every state within limits and every
// segment collision free at check_step_rad (max-norm, CollisionWorld::checkArmSegment). Returns an
// empty string when valid, else what is wrong (state or segment index, joint or colliding pair).
// An empty path is invalid. The world's configuration of `arm` is restored.
std::string validateJointPath(CollisionWorld& world, std::string_view arm, const std::vector<core::Joint6>& path,
                              const ArmJointLimits& limits, double check_step_rad = 0.02);

// Conservative advancement along the path's straight joint-space segments: from a configuration
// at clearance d (CollisionWorld::armClearance) no configuration within (d - clearance_m) / R on
// every joint comes closer than clearance_m, R being the arm's sweep radius
// (CollisionWorld::sweepRadius, with a 10% margin for its change along the step). Steps of that
// length cover each segment end to end, so the certificate holds for every configuration on the
// path, not only for sampled ones. A configuration closer than clearance_m + R * min_step_rad
// fails it. The world's configuration of `arm` is restored.
struct ClearanceCertificate {
  bool certified = false;
  double min_clearance_m = 0.0;  // smallest clearance met at a checked configuration
  int states_checked = 0;
  std::string failure_reason;  // empty when certified: the segment, fraction and pair otherwise
};
ClearanceCertificate certifyClearance(CollisionWorld& world, std::string_view arm,
                                      const std::vector<core::Joint6>& path, double clearance_m,
                                      double min_step_rad = 5e-4);

// Time parameterization: the path is followed segment by segment along straight joint-space lines;
// on each segment all joints move in sync with one trapezoidal (or triangular) velocity profile of
// the path parameter, starting and ending at rest, the slowest joint within its velocity and
// acceleration limit setting the profile. Exact and simple to reconstruct from the data below (so
// it serialises to JSON losslessly): on a segment with path parameter s in [0, 1], the peak rate is
// v = 1 / (duration - t_accel) and the acceleration a = v / t_accel.
struct TrajectorySegment {
  core::Joint6 q_from, q_to;
  double t_start = 0.0;   // s from the trajectory start
  double duration = 0.0;  // s
  double t_accel = 0.0;   // s of acceleration (= of deceleration); duration - 2 t_accel at cruise (0 if triangular)
};

class JointTrajectory {
 public:
  JointTrajectory() = default;
  // Checks continuity and times and throws std::invalid_argument naming the segment: the first
  // segment starts at 0, each starts where (q_to) and when (t_start + duration) the previous one
  // ends (within 1e-9), durations are finite and >= 0, 0 <= t_accel <= duration / 2, and a segment
  // that moves has duration > 0 and t_accel > 0. An empty list gives an empty trajectory.
  explicit JointTrajectory(std::vector<TrajectorySegment> segments);

  double duration() const;
  core::Joint6 position(double t) const;  // clamps t to [0, duration]
  core::Joint6 velocity(double t) const;  // 0 outside [0, duration]
  const std::vector<TrajectorySegment>& segments() const { return segments_; }
  // The first and last positions; throw std::out_of_range on an empty trajectory.
  core::Joint6 start() const;
  core::Joint6 end() const;
  bool empty() const { return segments_.empty(); }

 private:
  const TrajectorySegment& segmentAt(double t) const;
  std::vector<TrajectorySegment> segments_;
};

// velocity_scale, acceleration_scale in (0, 1] scale every joint's limits. Consecutive repeated
// states are merged (no zero-length segments); a path of one state (or only repeated states) gives
// one zero-duration segment at that state. Throws std::invalid_argument for an empty path or scales
// out of range.
JointTrajectory timeParameterize(const std::vector<core::Joint6>& path, const ArmJointLimits& limits,
                                 double velocity_scale = 1.0, double acceleration_scale = 1.0);

// Straight-line Cartesian move of the TCP (approach/retreat for grasp and place): from FK(q_start)
// to T_world_tcp_goal, position interpolated linearly and orientation by slerp, at steps of at most
// max_step_m (and 2 degrees of rotation), each step solved by the analytic IK
// (core::ArmKinematics::solveTcp) choosing the solution nearest the previous state. Fails when no
// solution exists or a joint jumps more than max_joint_jump_rad between steps (IK branch change or
// singularity), when a state leaves the limits, or (when world != nullptr) when a segment between
// consecutive states is in collision for `arm` in world (check step 0.02 rad). The last state
// solves T_world_tcp_goal exactly. Throws std::invalid_argument for non-positive steps or a world
// without an arm name.
struct LinearMoveResult {
  bool success = false;
  std::string failure_reason;
  std::vector<core::Joint6> path;  // q_start first; empty on failure
};
LinearMoveResult planLinearMove(const core::ArmKinematics& kinematics, const core::Joint6& q_start,
                                const core::Pose& T_world_tcp_goal, const ArmJointLimits& limits,
                                CollisionWorld* world = nullptr, std::string_view arm = {}, double max_step_m = 0.002,
                                double max_joint_jump_rad = 0.1);

}  // namespace twinsert::planning
