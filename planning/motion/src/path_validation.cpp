#include <stdexcept>
#include <string>

#include "motion_internal.hpp"
#include "twinsert/planning/motion.hpp"

namespace twinsert::planning {

std::string validateJointPath(CollisionWorld& world, std::string_view arm, const std::vector<core::Joint6>& path,
                              const ArmJointLimits& limits, double check_step_rad) {
  if (!(check_step_rad > 0.0)) throw std::invalid_argument("validateJointPath: check_step_rad must be positive");
  const detail::ArmConfigurationGuard restore(world, arm);
  if (path.empty()) return "empty path";
  for (size_t k = 0; k < path.size(); ++k) {
    if (std::string v = detail::limitViolation(path[k], limits); !v.empty())
      return "state " + std::to_string(k) + " out of joint limits: " + v;
  }
  if (path.size() == 1) {
    world.setArmJoints(arm, path[0]);
    if (world.inCollision()) return "state 0 in collision: " + detail::describeCollidingPairs(world);
    return {};
  }
  for (size_t k = 1; k < path.size(); ++k) {
    const SegmentCheckResult r = world.checkArmSegment(arm, path[k - 1], path[k], check_step_rad);
    if (!r.collision_free)
      return "segment " + std::to_string(k - 1) + "-" + std::to_string(k) + " in collision at fraction " +
             detail::formatNumber(r.first_collision_fraction) + ": " + r.pair.object_a + " with " + r.pair.object_b;
  }
  return {};
}

}  // namespace twinsert::planning
