// The retract after an abort: straight back out along the insertion axis first (giving way to a
// wall's lateral push, retract_lateral_admittance_mps_per_n), then across to the start pose, at
// retract_speed_mps. Bounded: past its bound it ends as retract_timeout with the arm stopped.
#pragma once

#include <Eigen/Core>

#include "twinsert/compliance/insertion.hpp"

namespace twinsert::compliance::detail {

class Retract {
 public:
  enum class Outcome { Moving, Back, TimedOut };

  // From the command `p_cmd` at `t` towards `p_start` (world, m), v the unit insertion direction.
  // The bound: the path (out, then across) at retract speed, twice, plus kRetractSlackS.
  Retract(const Eigen::Vector3d& v, const Eigen::Vector3d& p_start, double dt_s, const InsertionParameters& params,
          const Eigen::Vector3d& p_cmd, double t);
  // One cycle, with the measured TCP `p` and contact force `force` (world): the command in `p_cmd`.
  // Back: at the start (measured within kRetractArrivalM, or kRetractSettleS after the command got
  // there). TimedOut: past the bound, the command left as it was.
  Outcome step(double t, const Eigen::Vector3d& p, const Eigen::Vector3d& force, Eigen::Vector3d& p_cmd) const;
  double boundS() const { return bound_s_; }

 private:
  double travel(const Eigen::Vector3d& x) const { return (x - p_start_).dot(v_); }

  const Eigen::Vector3d v_, p_start_;
  const double dt_s_;
  const InsertionParameters& params_;
  const double t0_;
  const double bound_s_;
};

}  // namespace twinsert::compliance::detail
