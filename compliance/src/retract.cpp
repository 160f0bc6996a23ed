#include "retract.hpp"

#include <algorithm>

namespace twinsert::compliance::detail {

namespace {
// The axial part of a retract is done below this: a command a rounding error short of the start
// plane would otherwise ask for steps smaller than a double can move it, for ever.
constexpr double kRetractAxialToleranceM = 1e-7;
// Every retract ends: this long beyond the time its path takes at retract_speed_mps, it stops
// where it is and the insertion fails as retract_timeout.
constexpr double kRetractSlackS = 10.0;
// Below this lateral force a retract goes straight out: friction and sensor noise are not a wall.
constexpr double kRetractLateralDeadBandN = 2.0;
// The yield is slower than the retract: faster, the arm's lag carries it past the clearance onto
// the opposite wall.
constexpr double kRetractLateralSpeedShare = 0.25;
// Back at the start: the retract ends once the measured TCP is this close to it, or this long
// after the command got there (the arm holds where it is).
constexpr double kRetractArrivalM = 0.0005;
constexpr double kRetractSettleS = 10.0;
}  // namespace

Retract::Retract(const Eigen::Vector3d& v, const Eigen::Vector3d& p_start, double dt_s,
                 const InsertionParameters& params, const Eigen::Vector3d& p_cmd, double t)
    : v_(v),
      p_start_(p_start),
      dt_s_(dt_s),
      params_(params),
      t0_(t),
      bound_s_(2.0 * (std::max(travel(p_cmd), 0.0) + (p_start - p_cmd).norm()) / params.retract_speed_mps +
               kRetractSlackS) {}

Retract::Outcome Retract::step(double t, const Eigen::Vector3d& p, const Eigen::Vector3d& force,
                               Eigen::Vector3d& p_cmd) const {
  // Straight back out along the insertion axis first, then across to the start: a part still
  // in the opening is not dragged sideways against its walls.
  const double step = params_.retract_speed_mps * dt_s_;
  const double back = travel(p_cmd);
  if (t - t0_ > bound_s_) return Outcome::TimedOut;
  if (back > kRetractAxialToleranceM) {
    p_cmd -= v_ * std::min(back, step);
    // Give way to a wall's push: the force that tripped the abort is relieved, not dragged out.
    Eigen::Vector3d yield = params_.retract_lateral_admittance_mps_per_n *
                            deadBand(force - force.dot(v_) * v_, kRetractLateralDeadBandN) * dt_s_;
    if (yield.norm() > kRetractLateralSpeedShare * step) yield *= kRetractLateralSpeedShare * step / yield.norm();
    p_cmd += yield;
    return Outcome::Moving;
  }
  const Eigen::Vector3d to_start = p_start_ - p_cmd;
  if (to_start.norm() <= step) {
    p_cmd = p_start_;
    if ((p - p_start_).norm() < kRetractArrivalM || t - t0_ > kRetractSettleS) return Outcome::Back;
  } else {
    p_cmd += to_start.normalized() * step;
  }
  return Outcome::Moving;
}

}  // namespace twinsert::compliance::detail
