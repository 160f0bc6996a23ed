#include "search.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "guided_spiral.hpp"
#include "hop_search.hpp"
#include "paper_spiral.hpp"

namespace twinsert::compliance::detail {

namespace {
// The search's running height (the face's tilt, the grasp's compression) follows the measured
// depth with this time constant; a dip is a sink below it.
constexpr double kSearchHeightTimeConstantS = 0.3;
// The axial admittance keeps its offset within these bounds of the contact height, m (above;
// below: beyond the find's drop), so a lost contact cannot run the command away.
constexpr double kPreloadTravelM = 0.002;
// After a wedge back-off the next one waits until the force has fallen below this share of the
// back-off force.
constexpr double kBackoffRearmShare = 0.5;
}  // namespace

Search::Search(const SearchFrame& frame, const InsertionParameters& params, YawCommand& yaw, double t)
    : frame_(frame), params_(params), yaw_(yaw), entered_t_(t), height_(std::numeric_limits<double>::quiet_NaN()) {}

void Search::trackHeight(double t, double depth) {
  // The search's height drifts with the surface's tilt and the preload's grasp compression; a
  // dip is a sudden sink below that running height.
  if (std::isnan(height_)) height_ = depth;
  dipped_ = depth - height_ > params_.spiral_dip_depth_m;
  if (!dipped_) {
    height_ += (depth - height_) * std::min(1.0, frame_.dt_s / kSearchHeightTimeConstantS);
    dip_since_ = -1.0;
  } else if (dip_since_ < 0.0) {
    dip_since_ = t;
  }
}

bool Search::holeFound(const SearchCycle& c) const {
  return (c.axial_force < params_.spiral_release_force_n && c.depth > params_.hole_found_drop_m) ||
         (params_.hole_found_depth_m > 0.0 && c.depth > params_.hole_found_depth_m);
}

bool Search::dipHold(double t) const {
  return params_.spiral_dip_hold_s > 0.0 && dipped_ && t - dip_since_ < params_.spiral_dip_hold_s;
}

void Search::holdPreload(double axial_force) {
  axial_ += params_.spiral_admittance_mps_per_n * (params_.spiral_push_force_n - axial_force) * frame_.dt_s;
  axial_ = std::clamp(axial_, -kPreloadTravelM, params_.hole_found_drop_m + kPreloadTravelM);
}

void Search::followLateralForce(double gain_mps_per_n, const Eigen::Vector3d& force_beyond_band) {
  // With the part in a chamfer or bore the lateral contact is stiff (about 10^5 N/m), and an
  // admittance step of gain × force × dt then overshoots: at 2 mm/s per N and 8 ms the loop gain is
  // above 2 and the offset swings ±0.5 mm a cycle, the force ±30 N. The speed cap bounds the step.
  Eigen::Vector3d step = gain_mps_per_n * force_beyond_band * frame_.dt_s;
  const double max_step = params_.spiral_lateral_max_speed_mps * frame_.dt_s;
  if (max_step > 0.0 && step.norm() > max_step) step *= max_step / step.norm();
  lateral_ += step;
}

void Search::clampLateralOffset(const Eigen::Vector3d& reference) {
  // The admittance may carry the part anywhere inside the search radius (a wall's push is the best
  // hint there is), but not beyond it: the reference and the offset together stay in the circle.
  // Bounding the offset alone let the two add up to twice the radius, where a D-sub's pins hang
  // over the edge of its boss and catch on it.
  const double radius = params_.spiral_max_radius_m;
  Eigen::Vector3d from_centre = reference - frame_.centre;
  from_centre -= from_centre.dot(frame_.v) * frame_.v;
  const Eigen::Vector3d total = from_centre + lateral_;
  if (total.norm() > radius) lateral_ = total * (radius / total.norm()) - from_centre;
}

void Search::backOffIfWedged(double force_norm) {
  // Wedged in the opening (a rim caught at a wrong yaw): lift out of it before the force limit,
  // once per wedge (again only after the part has pressed back down to the contact force).
  if (params_.spiral_backoff_force_n <= 0.0) return;
  if (force_norm > params_.spiral_backoff_force_n && !backed_off_) {
    axial_ -= params_.spiral_backoff_m;
    backed_off_ = true;
    ++backoffs_;
  } else if (backed_off_ && force_norm < params_.spiral_backoff_force_n * kBackoffRearmShare) {
    backed_off_ = false;
  }
}

void Search::complyAbout(const Eigen::Vector3d& reference, const SearchCycle& c, double gain_mps_per_n,
                         const Eigen::Vector3d& force_beyond_band, Eigen::Vector3d& p_cmd) {
  backOffIfWedged(c.force.norm());
  holdPreload(c.axial_force);
  followLateralForce(gain_mps_per_n, force_beyond_band);
  clampLateralOffset(reference);
  p_cmd = reference + lateral_ + frame_.v * axial_;
}

bool Search::nextYawPass(const Eigen::Vector3d& p_cmd) {
  // Angles 0, +step, -step, +2 step, ...: pass k (from 0) turns to ceil(k/2) steps, signed.
  const int k = passes_;
  const double angle = std::ceil(k / 2.0) * params_.spiral_yaw_step_rad * (k % 2 == 1 ? 1.0 : -1.0);
  if (params_.spiral_yaw_search_rad <= 0.0 || params_.spiral_yaw_step_rad <= 0.0 ||
      std::abs(angle) > params_.spiral_yaw_search_rad + 1e-12)
    return false;
  ++passes_;
  // A fresh pass from the centre: what the admittance learnt belonged to the last angle. The
  // command glides there from where it is.
  transition_point_ = p_cmd - frame_.v * frame_.v.dot(p_cmd - frame_.p_start);
  pass_transition_ = true;
  lateral_.setZero();
  yaw_.slewTo(angle);
  return true;
}

bool Search::glideTowards(const Eigen::Vector3d& target) {
  const Eigen::Vector3d d = target - transition_point_;
  const double step = kPassReturnSpeed * frame_.dt_s;
  transition_point_ = d.norm() <= step ? target : Eigen::Vector3d(transition_point_ + d.normalized() * step);
  return transition_point_ == target;
}

void Search::glideStep(const Eigen::Vector3d& pass_start, double axial_force, Eigen::Vector3d& p_cmd) {
  // In the plane through the start pose: the glide is lateral, the preload's admittance axial.
  const double height = frame_.v.dot(pass_start - frame_.p_start);
  const Eigen::Vector3d target = pass_start - frame_.v * height;
  if (glideTowards(target) && !yaw_.slewing()) pass_transition_ = false;
  holdPreload(axial_force);
  p_cmd = transition_point_ + frame_.v * (height + axial_);
}

std::string Search::passesText() const {
  return " (" + std::to_string(passes_) + (passes_ == 1 ? " pass)" : " passes)");
}

std::unique_ptr<Search> makeSearch(SearchKind kind, const SearchFrame& frame, const InsertionParameters& params,
                                   YawCommand& yaw, double t) {
  switch (kind) {
    case SearchKind::Hop:
      return std::make_unique<HopSearch>(frame, params, yaw, t);
    case SearchKind::GuidedSpiral:
      return std::make_unique<GuidedSpiral>(frame, params, yaw, t);
    case SearchKind::PaperSpiral:
    case SearchKind::Auto:  // resolved by the controller; the paper's as a last resort
      break;
  }
  return std::make_unique<PaperSpiral>(frame, params, yaw, t);
}

}  // namespace twinsert::compliance::detail
