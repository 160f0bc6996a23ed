#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "motion_internal.hpp"
#include "twinsert/planning/motion.hpp"

namespace twinsert::planning {

ArmJointLimits armJointLimits(const core::ArmDescription& arm, double max_acceleration) {
  if (!(max_acceleration > 0.0) || !std::isfinite(max_acceleration))
    throw std::invalid_argument("armJointLimits: max_acceleration must be positive and finite, got " +
                                detail::formatNumber(max_acceleration));
  if (!arm.model) throw std::invalid_argument("armJointLimits: arm '" + arm.name + "' has no robot model");
  if (arm.arm_joints.size() != 6)
    throw std::invalid_argument("armJointLimits: arm '" + arm.name + "' must name 6 arm joints");
  ArmJointLimits limits;
  for (int i = 0; i < 6; ++i) {
    const core::Joint& joint = arm.model->joint(arm.arm_joints[static_cast<size_t>(i)]);
    limits.lower[i] = joint.lower;
    limits.upper[i] = joint.upper;
    limits.max_velocity[i] = joint.velocity_limit;
    limits.max_acceleration[i] = max_acceleration;
  }
  return limits;
}

namespace detail {

std::string formatNumber(double x) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.6g", x);
  return buffer;
}

std::string limitViolation(const core::Joint6& q, const ArmJointLimits& limits) {
  for (int i = 0; i < 6; ++i) {
    // Written so that NaN fails the test.
    if (!(q[i] >= limits.lower[i] && q[i] <= limits.upper[i]))
      return "joint " + std::to_string(i + 1) + " = " + formatNumber(q[i]) + " rad (limits [" +
             formatNumber(limits.lower[i]) + ", " + formatNumber(limits.upper[i]) + "])";
  }
  return {};
}

std::string describeCollidingPairs(CollisionWorld& world) {
  std::string out;
  for (const CollisionPair& pair : world.collidingPairs()) {
    if (!out.empty()) out += ", ";
    out += pair.object_a + " with " + pair.object_b;
  }
  return out.empty() ? "unknown pair" : out;
}

}  // namespace detail
}  // namespace twinsert::planning
