// The tool's turn about the insertion axis v: the yaw compliance (beyond the paper, whose search
// and insertion hold the orientation) and the slews the searches ask for (yaw passes, hop probes).
// One owner (the controller); the searches ask it to slew.
#pragma once

#include <Eigen/Core>

#include "twinsert/compliance/insertion.hpp"

namespace twinsert::compliance::detail {

class YawCommand {
 public:
  // The commanded turn about v from the start orientation, rad.
  double angle() const { return angle_; }
  // The angle the compliance is centred on: the search's current angle, rad.
  double centre() const { return target_; }
  bool slewing() const { return slewing_; }
  // Turns to `target_rad` at kYawSlewRadPerS, from the next step() on.
  void slewTo(double target_rad) {
    target_ = target_rad;
    slewing_ = true;
  }
  // One cycle: towards the slew's target while slewing; else, with yaw_admittance_radps_per_nm
  // > 0, turns with the moment `torque_at_tcp_world` (N·m, world frame) about the unit axis `v`
  // beyond yaw_dead_band_nm, at most yaw_max_rad from centre(). `dt_s`: the control period.
  void step(const Eigen::Vector3d& torque_at_tcp_world, const Eigen::Vector3d& v, const InsertionParameters& p,
            double dt_s);

 private:
  double angle_ = 0.0;
  double target_ = 0.0;
  bool slewing_ = false;
};

}  // namespace twinsert::compliance::detail
