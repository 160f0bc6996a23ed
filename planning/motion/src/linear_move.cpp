// Straight-line Cartesian TCP moves by stepping the analytic IK along the line.
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <stdexcept>
#include <string>

#include "motion_internal.hpp"
#include "twinsert/planning/motion.hpp"

namespace twinsert::planning {
namespace {

constexpr double kMaxStepRotationRad = 2.0 * 3.14159265358979323846 / 180.0;
constexpr double kCollisionCheckStepRad = 0.02;

}  // namespace

LinearMoveResult planLinearMove(const core::ArmKinematics& kinematics, const core::Joint6& q_start,
                                const core::Pose& T_world_tcp_goal, const ArmJointLimits& limits, CollisionWorld* world,
                                std::string_view arm, double max_step_m, double max_joint_jump_rad) {
  if (!(max_step_m > 0.0) || !std::isfinite(max_step_m))
    throw std::invalid_argument("planLinearMove: max_step_m must be positive");
  if (!(max_joint_jump_rad > 0.0) || !std::isfinite(max_joint_jump_rad))
    throw std::invalid_argument("planLinearMove: max_joint_jump_rad must be positive");
  if (world != nullptr && arm.empty()) throw std::invalid_argument("planLinearMove: a world needs an arm name");
  std::optional<detail::ArmConfigurationGuard> restore;
  if (world != nullptr) restore.emplace(*world, arm);

  LinearMoveResult result;
  auto fail = [&](std::string reason) {
    result.failure_reason = std::move(reason);
    result.path.clear();
    return result;
  };
  if (std::string v = detail::limitViolation(q_start, limits); !v.empty())
    return fail("start configuration out of joint limits: " + v);
  if (world != nullptr) {
    world->setArmJoints(arm, q_start);
    if (world->inCollision())
      return fail("start configuration in collision: " + detail::describeCollidingPairs(*world));
  }

  const core::Pose T_start = kinematics.tcpInWorld(q_start);
  const Eigen::Vector3d p0 = T_start.translation();
  const Eigen::Vector3d dp = T_world_tcp_goal.translation() - p0;
  const Eigen::Quaterniond r0(T_start.linear());
  const Eigen::Quaterniond r1(T_world_tcp_goal.linear());
  const double length = dp.norm();
  const double angle = r0.angularDistance(r1);
  // The slack keeps 0.1 m / 0.002 m at 50 steps despite rounding (a step longer by 1e-12 relative).
  const int steps = std::max({1, static_cast<int>(std::ceil(length / max_step_m * (1.0 - 1e-12))),
                              static_cast<int>(std::ceil(angle / kMaxStepRotationRad * (1.0 - 1e-12)))});

  result.path.reserve(static_cast<size_t>(steps) + 1);
  result.path.push_back(q_start);
  std::array<core::Joint6, core::UrKinematics::kMaxSolutions> solutions;
  for (int k = 1; k <= steps; ++k) {
    const double s = static_cast<double>(k) / steps;
    core::Pose T = T_world_tcp_goal;  // the last step is the goal itself, not a rounded interpolation
    if (k < steps) {
      T.linear() = r0.slerp(s, r1).toRotationMatrix();
      T.translation() = p0 + s * dp;
    }
    const std::string where = "step " + std::to_string(k) + " of " + std::to_string(steps) + " (" +
                              detail::formatNumber(s * length) + " m along the line)";
    const core::Joint6 q_prev = result.path.back();
    // Solutions come nearest to the seed first, so [0] continues the current IK branch if any does.
    if (kinematics.solveTcp(T, q_prev, solutions) == 0) return fail("no IK solution at " + where);
    const core::Joint6 q = solutions[0];
    Eigen::Index joint = 0;
    const double jump = (q - q_prev).cwiseAbs().maxCoeff(&joint);
    if (jump > max_joint_jump_rad)
      return fail("joint " + std::to_string(joint + 1) + " jumps " + detail::formatNumber(jump) + " rad at " + where +
                  " (IK branch change or singularity)");
    if (std::string v = detail::limitViolation(q, limits); !v.empty())
      return fail("state out of joint limits at " + where + ": " + v);
    if (world != nullptr) {
      const SegmentCheckResult r = world->checkArmSegment(arm, q_prev, q, kCollisionCheckStepRad);
      if (!r.collision_free) return fail("collision at " + where + ": " + r.pair.object_a + " with " + r.pair.object_b);
    }
    result.path.push_back(q);
  }
  result.success = true;
  return result;
}

}  // namespace twinsert::planning
