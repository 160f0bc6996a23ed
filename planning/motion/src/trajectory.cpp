// Trapezoidal time parameterization of joint paths, stopping at every waypoint.
//
// On a segment the joints follow q(s) = q_from + s (q_to - q_from), s in [0, 1], and s(t) is a
// trapezoid (or triangle) starting and ending at rest: rate v = 1 / (duration - t_accel) and
// acceleration a = v / t_accel. Stopping at the waypoints keeps every segment on the straight
// joint-space line that the planner checked for collisions (blending would cut corners through
// unchecked space) and makes the whole trajectory exact from four numbers per segment.
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "motion_internal.hpp"
#include "twinsert/planning/motion.hpp"

namespace twinsert::planning {
namespace {

constexpr double kTolerance = 1e-9;  // continuity of times and positions, s and rad

bool moves(const TrajectorySegment& s) { return s.q_from != s.q_to; }

// Path parameter and its rate at time tau into the segment.
struct ProfilePoint {
  double s;       // measured from the nearer end: from q_from in the first half, else from q_to
  bool from_end;  // s counts back from q_to (deceleration phase), so q_to is hit exactly
  double s_dot;
};

ProfilePoint profileAt(const TrajectorySegment& seg, double tau) {
  const double T = seg.duration, ta = seg.t_accel;
  if (T <= 0.0 || ta <= 0.0) return {0.0, false, 0.0};  // the constructor rules this out for moving segments
  tau = std::clamp(tau, 0.0, T);
  const double v = 1.0 / (T - ta);
  const double a = v / ta;
  if (tau < ta) return {0.5 * a * tau * tau, false, a * tau};
  const double back = T - tau;
  if (back < ta) return {0.5 * a * back * back, true, a * back};
  // Cruise: measure from the nearer end so both halves stay exact at their ends.
  if (tau <= 0.5 * T) return {0.5 * a * ta * ta + v * (tau - ta), false, v};
  return {0.5 * a * ta * ta + v * (back - ta), true, v};
}

void requireSegment(bool ok, size_t k, const std::string& what) {
  if (!ok) throw std::invalid_argument("JointTrajectory: segment " + std::to_string(k) + " " + what);
}

}  // namespace

JointTrajectory::JointTrajectory(std::vector<TrajectorySegment> segments) : segments_(std::move(segments)) {
  for (size_t k = 0; k < segments_.size(); ++k) {
    const TrajectorySegment& s = segments_[k];
    requireSegment(s.q_from.allFinite() && s.q_to.allFinite(), k, "has non-finite positions");
    requireSegment(std::isfinite(s.t_start) && std::isfinite(s.duration) && std::isfinite(s.t_accel), k,
                   "has non-finite times");
    requireSegment(s.duration >= 0.0, k, "has a negative duration");
    requireSegment(s.t_accel >= 0.0 && s.t_accel <= 0.5 * s.duration + kTolerance, k,
                   "needs 0 <= t_accel <= duration / 2");
    if (moves(s)) requireSegment(s.duration > 0.0 && s.t_accel > 0.0, k, "moves but has no duration or acceleration");
    if (k == 0) {
      requireSegment(std::abs(s.t_start) <= kTolerance, k, "must start at t = 0");
    } else {
      const TrajectorySegment& p = segments_[k - 1];
      requireSegment(std::abs(s.t_start - (p.t_start + p.duration)) <= kTolerance, k,
                     "does not start when the previous one ends");
      requireSegment((s.q_from - p.q_to).cwiseAbs().maxCoeff() <= kTolerance, k,
                     "does not start where the previous one ends");
    }
  }
}

double JointTrajectory::duration() const {
  return segments_.empty() ? 0.0 : segments_.back().t_start + segments_.back().duration;
}

const TrajectorySegment& JointTrajectory::segmentAt(double t) const {
  // The last segment starting at or before t; zero-duration segments never hide a later one.
  auto it = std::upper_bound(segments_.begin(), segments_.end(), t,
                             [](double time, const TrajectorySegment& s) { return time < s.t_start; });
  return it == segments_.begin() ? segments_.front() : *(it - 1);
}

core::Joint6 JointTrajectory::position(double t) const {
  if (segments_.empty()) throw std::out_of_range("JointTrajectory::position: empty trajectory");
  t = std::clamp(t, 0.0, duration());
  const TrajectorySegment& seg = segmentAt(t);
  if (!moves(seg)) return seg.q_from;
  const ProfilePoint p = profileAt(seg, t - seg.t_start);
  const core::Joint6 d = seg.q_to - seg.q_from;
  return p.from_end ? core::Joint6(seg.q_to - p.s * d) : core::Joint6(seg.q_from + p.s * d);
}

core::Joint6 JointTrajectory::velocity(double t) const {
  if (segments_.empty() || t <= 0.0 || t >= duration()) return core::Joint6::Zero();
  const TrajectorySegment& seg = segmentAt(t);
  if (!moves(seg)) return core::Joint6::Zero();
  return profileAt(seg, t - seg.t_start).s_dot * (seg.q_to - seg.q_from);
}

core::Joint6 JointTrajectory::start() const {
  if (segments_.empty()) throw std::out_of_range("JointTrajectory::start: empty trajectory");
  return segments_.front().q_from;
}

core::Joint6 JointTrajectory::end() const {
  if (segments_.empty()) throw std::out_of_range("JointTrajectory::end: empty trajectory");
  return segments_.back().q_to;
}

JointTrajectory timeParameterize(const std::vector<core::Joint6>& path, const ArmJointLimits& limits,
                                 double velocity_scale, double acceleration_scale) {
  if (path.empty()) throw std::invalid_argument("timeParameterize: empty path");
  if (!(velocity_scale > 0.0 && velocity_scale <= 1.0))
    throw std::invalid_argument("timeParameterize: velocity_scale must lie in (0, 1], got " +
                                detail::formatNumber(velocity_scale));
  if (!(acceleration_scale > 0.0 && acceleration_scale <= 1.0))
    throw std::invalid_argument("timeParameterize: acceleration_scale must lie in (0, 1], got " +
                                detail::formatNumber(acceleration_scale));
  for (int i = 0; i < 6; ++i) {
    if (!(limits.max_velocity[i] > 0.0) || !std::isfinite(limits.max_velocity[i]) ||
        !(limits.max_acceleration[i] > 0.0) || !std::isfinite(limits.max_acceleration[i]))
      throw std::invalid_argument("timeParameterize: velocity and acceleration limits of joint " +
                                  std::to_string(i + 1) + " must be positive and finite");
  }
  for (size_t k = 0; k < path.size(); ++k)
    if (!path[k].allFinite())
      throw std::invalid_argument("timeParameterize: state " + std::to_string(k) + " is not finite");

  const core::Joint6 v_max = velocity_scale * limits.max_velocity;
  const core::Joint6 a_max = acceleration_scale * limits.max_acceleration;
  std::vector<TrajectorySegment> segments;
  double t = 0.0;
  for (size_t k = 1; k < path.size(); ++k) {
    const core::Joint6 d = path[k] - path[k - 1];
    if (d.isZero(0.0)) continue;  // repeated state: no segment
    // Largest rate and acceleration of the path parameter that keep every joint within its limit.
    double V = std::numeric_limits<double>::infinity(), A = V;
    for (int i = 0; i < 6; ++i) {
      const double di = std::abs(d[i]);
      if (di == 0.0) continue;
      V = std::min(V, v_max[i] / di);
      A = std::min(A, a_max[i] / di);
    }
    TrajectorySegment seg;
    seg.q_from = path[k - 1];
    seg.q_to = path[k];
    seg.t_start = t;
    if (V * V >= A) {  // the rate limit is never reached over a unit distance: triangle
      seg.t_accel = std::sqrt(1.0 / A);
      seg.duration = 2.0 * seg.t_accel;
    } else {
      seg.t_accel = V / A;
      seg.duration = 1.0 / V + V / A;
    }
    t += seg.duration;
    segments.push_back(seg);
  }
  if (segments.empty()) {
    TrajectorySegment rest;
    rest.q_from = rest.q_to = path.front();
    segments.push_back(rest);
  }
  return JointTrajectory(std::move(segments));
}

}  // namespace twinsert::planning
