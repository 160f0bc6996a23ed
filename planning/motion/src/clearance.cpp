// Continuous clearance certificate of a joint path by conservative advancement (motion.hpp).
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "motion_internal.hpp"
#include "twinsert/planning/motion.hpp"

namespace twinsert::planning {

namespace {
// Longest step taken at once, rad: keeps the sweep radius's change along a step small, and the
// distance query's reach short.
constexpr double kMaxStepRad = 0.05;
// The sweep radius grows by O(R |dq|) along a step (sweepRadius); 10% covers steps <= kMaxStepRad.
constexpr double kSweepSafety = 1.1;
}  // namespace

ClearanceCertificate certifyClearance(CollisionWorld& world, std::string_view arm,
                                      const std::vector<core::Joint6>& path, double clearance_m, double min_step_rad) {
  if (!(clearance_m >= 0.0) || !std::isfinite(clearance_m))
    throw std::invalid_argument("certifyClearance: clearance_m must be >= 0 and finite");
  if (!(min_step_rad > 0.0) || !(min_step_rad <= kMaxStepRad))
    throw std::invalid_argument("certifyClearance: min_step_rad must lie in (0, 0.05]");
  const detail::ArmConfigurationGuard restore(world, arm);
  ClearanceCertificate out;
  out.min_clearance_m = std::numeric_limits<double>::infinity();
  if (path.empty()) {
    out.failure_reason = "empty path";
    return out;
  }
  // Clearance at q and the step it allows (rad, max-norm); false when q is too close.
  auto advance = [&](const core::Joint6& q, double& step) {
    world.setArmJoints(arm, q);
    const double R = kSweepSafety * world.sweepRadius(arm) + 1e-9;
    const double reach = clearance_m + R * kMaxStepRad;
    const DistanceResult d = world.armClearance(arm, reach);
    const double distance = d.found ? d.distance : reach;
    ++out.states_checked;
    out.min_clearance_m = std::min(out.min_clearance_m, distance);
    step = std::min(kMaxStepRad, (distance - clearance_m) / R);
    if (step >= min_step_rad) return true;
    out.failure_reason = "clearance " + detail::formatNumber(distance * 1e3) + " mm" +
                         (d.found ? " (" + d.object_a + " with " + d.object_b + ")" : std::string()) +
                         " leaves no step above the required " + detail::formatNumber(clearance_m * 1e3) + " mm";
    return false;
  };
  for (size_t k = 0; k + 1 < path.size() || k == 0; ++k) {
    const core::Joint6 a = path[k];
    const core::Joint6 b = path.size() > 1 ? path[k + 1] : path[k];
    const double length = (b - a).cwiseAbs().maxCoeff();
    double s = 0.0;  // rad along the segment, max-norm
    for (;;) {
      const core::Joint6 q = length > 0.0 ? core::Joint6(a + (s / length) * (b - a)) : a;
      double step = 0.0;
      if (!advance(q, step)) {
        std::string where = "segment " + std::to_string(k) + "-" + std::to_string(k + 1) + " at fraction ";
        where += detail::formatNumber(length > 0.0 ? s / length : 0.0);
        out.failure_reason = where + ": " + out.failure_reason;
        return out;
      }
      if (s >= length) break;
      s = std::min(length, s + step);  // the last state, b itself, is checked too
    }
    if (path.size() == 1) break;
  }
  out.certified = true;
  return out;
}

}  // namespace twinsert::planning
