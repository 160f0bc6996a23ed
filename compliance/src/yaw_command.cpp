#include "yaw_command.hpp"

#include <algorithm>
#include <cmath>

namespace twinsert::compliance::detail {

namespace {
// A yaw pass's or probe's turn, pressed lightly on the face: slow enough for the servo (a wrist
// joint moves about as fast as this).
constexpr double kYawSlewRadPerS = 0.25;
}  // namespace

void YawCommand::step(const Eigen::Vector3d& torque_at_tcp_world, const Eigen::Vector3d& v,
                      const InsertionParameters& p, double dt_s) {
  if (slewing_) {
    const double step = kYawSlewRadPerS * dt_s;
    const double diff = target_ - angle_;
    angle_ = std::abs(diff) <= step ? target_ : angle_ + std::copysign(step, diff);
    slewing_ = angle_ != target_;
    return;
  }
  if (p.yaw_admittance_radps_per_nm <= 0.0) return;
  const double tau = torque_at_tcp_world.dot(v);
  const double beyond = std::abs(tau) > p.yaw_dead_band_nm ? tau - std::copysign(p.yaw_dead_band_nm, tau) : 0.0;
  // The sensor reads the environment's moment on the tool: turning with it relieves it.
  angle_ = std::clamp(angle_ + p.yaw_admittance_radps_per_nm * beyond * dt_s, target_ - p.yaw_max_rad,
                      target_ + p.yaw_max_rad);
}

}  // namespace twinsert::compliance::detail
