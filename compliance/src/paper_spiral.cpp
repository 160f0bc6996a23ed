#include "paper_spiral.hpp"

#include <algorithm>
#include <limits>

namespace twinsert::compliance::detail {

PaperSpiral::PaperSpiral(const SearchFrame& frame, const InsertionParameters& params, YawCommand& yaw, double t)
    : Search(frame, params, yaw, t),
      spiral_(frame.centre, frame.v, params.spiral_start_radius_m, params.spiral_pitch_m,
              params.spiral_delta_theta_rad) {}

double PaperSpiral::stepTime(long i) const {
  const double capped = params_.spiral_max_path_speed_mps > 0.0
                            ? (spiral_.point(i + 1) - spiral_.point(i)).norm() / params_.spiral_max_path_speed_mps
                            : 0.0;
  return std::max(params_.spiral_step_time_s, capped);
}

SearchStep PaperSpiral::step(const SearchCycle& c, Eigen::Vector3d& p_cmd) {
  // Found only when the force has gone and the peg has sunk: the grasp's compliance alone lets the
  // TCP creep past the contact height while the peg is still on the surface.
  if (holeFound(c)) return {SearchStep::Kind::Found, {}, spiral_.radius(index_)};
  if (spiral_.radius(index_ + 1) > params_.spiral_max_radius_m) {
    if (nextYawPass(p_cmd)) {
      index_ = 0;
      clock_ = 0.0;
      return {};
    }
    return {SearchStep::Kind::HoleNotFound,
            "spiral reached its maximum radius without finding the hole" + passesText()};
  }
  if (c.t - entered_t_ > params_.spiral_timeout_s) return {SearchStep::Kind::TimedOut, "spiral search timed out"};
  if (pass_transition_) {
    glideStep(spiral_.point(0), c.axial_force, p_cmd);
    return {};
  }
  const Eigen::Vector3d& v = frame_.v;
  const Eigen::Vector3d lateral_force = c.force - c.force.dot(v) * v;
  // Edge hold: a lateral force beyond spiral_edge_ratio × the axial one (more than friction can
  // give) means the part rests on the hole's edge or chamfer.
  const double edge_bound =
      params_.spiral_edge_ratio > 0.0 ? params_.spiral_edge_ratio * std::max(c.axial_force, 0.0) : 0.0;
  const bool on_edge = params_.spiral_edge_ratio > 0.0 &&
                       lateral_force.norm() > std::max(params_.spiral_lateral_dead_band_n, edge_bound);
  // In a dip the reference waits (up to spiral_dip_hold_s) while the chamfer centres the part.
  const bool dip_hold = dipHold(c.t);
  if (c.axial_force >= params_.spiral_release_force_n && !dip_hold)
    clock_ += on_edge ? kCaughtPaceShare * frame_.dt_s : frame_.dt_s;
  while (clock_ >= stepTime(index_)) {
    clock_ -= stepTime(index_);
    ++index_;
  }
  // Between spiral points move linearly, so the arm sees a smooth path through the exact points.
  const double a = clock_ / stepTime(index_);
  const Eigen::Vector3d reference = (1.0 - a) * spiral_.point(index_) + a * spiral_.point(index_ + 1);
  // Axial admittance keeps a light preload, so the peg drops when it passes over the hole.
  complyAbout(reference, c, params_.spiral_lateral_admittance_mps_per_n,
              deadBand(lateral_force, dip_hold ? params_.spiral_lateral_dead_band_n
                                               : std::max(params_.spiral_lateral_dead_band_n, edge_bound)),
              p_cmd);
  return {};
}

bool PaperSpiral::resume(double t, const Eigen::Vector3d& p_cmd) {
  // The spiral takes over at its current point, its offsets set to where the insertion left the
  // command (no jump), only where it may go on without one (its admittance offset stays in the
  // radius); the running height starts again from here.
  const Eigen::Vector3d ref = spiral_.point(index_);
  const double axial = (p_cmd - ref).dot(frame_.v);
  const Eigen::Vector3d lateral = p_cmd - ref - axial * frame_.v;
  if (lateral.norm() > params_.spiral_max_radius_m) return false;
  clock_ = 0.0;
  axial_ = axial;
  lateral_ = lateral;
  height_ = std::numeric_limits<double>::quiet_NaN();
  dip_since_ = -1.0;
  resumedAt(t);
  return true;
}

}  // namespace twinsert::compliance::detail
