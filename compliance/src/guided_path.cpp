#include "guided_path.hpp"

#include <algorithm>
#include <cmath>

namespace twinsert::compliance::detail {

GuidedPathSearch::GuidedPathSearch(const SearchFrame& frame, const InsertionParameters& params, YawCommand& yaw,
                                   double t)
    : Search(frame, params, yaw, t), u_(planeStartDirection(frame.v)) {}

SearchStep GuidedPathSearch::step(const SearchCycle& c, Eigen::Vector3d& p_cmd) {
  if (holeFound(c)) return {SearchStep::Kind::Found, {}, radius_};
  if (radius_ > params_.spiral_max_radius_m) {
    if (nextYawPass(p_cmd)) {
      startPass();
      return {};
    }
    return {SearchStep::Kind::HoleNotFound,
            "search reached its maximum radius without finding the hole" + passesText()};
  }
  if (c.t - timeoutFrom() > params_.spiral_timeout_s) return {SearchStep::Kind::TimedOut, "search timed out"};
  if (stepOn(c, p_cmd)) return {SearchStep::Kind::Found, {}, radius_};
  return {};
}

bool GuidedPathSearch::resume(double t, const Eigen::Vector3d& p_cmd) {
  const Eigen::Vector3d& v = frame_.v;
  axial_ = (p_cmd - frame_.centre).dot(v);
  lateral_ = p_cmd - frame_.centre - axial_ * v - radius_ * (rodrigues(theta_, v) * u_);
  resumedAt(t);
  return true;
}

Eigen::Vector3d GuidedPathSearch::point() const { return frame_.centre + radius_ * (rodrigues(theta_, frame_.v) * u_); }

void GuidedPathSearch::advance(double ds_m) {
  const double b = params_.guided_pitch_m / (2.0 * M_PI);
  const double r = std::max(radius_, params_.spiral_start_radius_m);
  theta_ += ds_m / std::sqrt(r * r + b * b);
  radius_ = params_.spiral_start_radius_m + b * theta_;
}

}  // namespace twinsert::compliance::detail
