#include "guided_spiral.hpp"

#include <algorithm>

namespace twinsert::compliance::detail {

bool GuidedSpiral::stepOn(const SearchCycle& c, Eigen::Vector3d& p_cmd) {
  if (pass_transition_) {
    glideStep(frame_.centre + params_.spiral_start_radius_m * u_, c.axial_force, p_cmd);
    return false;
  }
  const Eigen::Vector3d& v = frame_.v;
  const Eigen::Vector3d lateral_force = c.force - c.force.dot(v) * v;
  // The reference waits while the part is caught on an edge (lateral force) or is dropping (the
  // release criterion), so the search never drags a part that has begun to enter. A catch slows
  // the reference to a crawl rather than stopping it, so friction alone cannot hold the search for
  // ever. Friction alone keeps |F_lateral| ≤ μ F_axial; beyond guided_edge_ratio × F_axial (a bound
  // on μ) the contact normal leans over: an edge or a chamfer, the side of the hole.
  const double friction_bound = params_.guided_edge_ratio * std::max(c.axial_force, 0.0);
  const bool caught = lateral_force.norm() > std::max(params_.guided_stall_force_n, friction_bound);
  const bool dip_hold = dipHold(c.t);
  if (c.axial_force >= params_.spiral_release_force_n && !dip_hold)
    advance(params_.guided_search_speed_mps * frame_.dt_s * (caught ? kCaughtPaceShare : 1.0));
  const Eigen::Vector3d reference = point();
  // Wrench guidance: only the part of the lateral force that friction cannot explain is followed
  // (friction drags against the motion, and following it would only slow the search).
  complyAbout(reference, c, params_.guided_lateral_admittance_mps_per_n,
              deadBand(lateral_force, dip_hold ? params_.spiral_lateral_dead_band_n
                                               : std::max(params_.spiral_lateral_dead_band_n, friction_bound)),
              p_cmd);
  return false;
}

}  // namespace twinsert::compliance::detail
