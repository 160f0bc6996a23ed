#include "insertion_phase.hpp"

#include <algorithm>
#include <cmath>

namespace twinsert::compliance::detail {

namespace {
// Seat detector: no progress is less than this much depth, m, while the push holds at least this
// share of impedance_push_force_n.
constexpr double kSeatProgressM = 0.0001;
constexpr double kSeatPushShare = 0.7;
// The guided feed-forward, meeting an obstacle at speed, takes back this many cycles of its speed
// (the servo lag's worth), once.
constexpr double kFeedBackoffCycles = 4.0;
}  // namespace

Insertion::Insertion(const Eigen::Vector3d& v, double dt_s, const InsertionParameters& params,
                     const InsertionGoal& goal, SurfaceReference surface, const Eigen::Vector3d& origin, double t,
                     double depth)
    : v_(v),
      dt_s_(dt_s),
      params_(params),
      goal_(goal),
      surface_(surface),
      origin_(origin),
      entered_t_(t),
      impedance_(params.impedance_mass, params.impedance_damping, params.impedance_stiffness, dt_s,
                 params.impedance_law),
      seat_depth_(depth),
      seat_since_(t) {
  impedance_.reset(Eigen::Vector3d::Zero());
}

InsertionCheck Insertion::check(const InsertionCycle& c) {
  // Depth from an assumed (nominal) surface is only as good as the pre-assembly pose: a part
  // handed over 0.5 mm short reached the nominal depth and was released up to 1 mm out of its
  // socket (issue 19, power_plug and vacuum_tube through the server). Then the depth counts only
  // at the part's stop: met in free space (guided, no contact before), the first resistance;
  // contact already inside the hole (the part slides in against friction or a step), only the
  // seat below (no progress under the push).
  const bool at_stop = surface_ == SurfaceReference::Measured ||
                       (surface_ == SurfaceReference::AssumedFree && c.axial_force >= params_.contact_force_n);
  if (c.depth >= goal_.insertion_depth_m - goal_.depth_tolerance_m && at_stop)
    return {InsertionCheck::Kind::Reached, {}};
  if (surface_ != SurfaceReference::Measured && c.depth > goal_.insertion_depth_m + params_.approach_overtravel_m)
    return {InsertionCheck::Kind::Overtravel, "travelled past the full depth without meeting the stop"};
  // Seated against the bottom: no progress while the push is held.
  if (std::abs(c.depth - seat_depth_) > kSeatProgressM ||
      c.axial_force < kSeatPushShare * params_.impedance_push_force_n) {
    seat_depth_ = c.depth;
    seat_since_ = c.t;
  } else if (c.t - seat_since_ >= seatTime() && c.depth >= goal_.insertion_depth_m - params_.seat_tolerance_m) {
    return {InsertionCheck::Kind::Reached, {}};
  }
  return {};
}

void Insertion::command(const InsertionCycle& c, Eigen::Vector3d& p_cmd) {
  const Eigen::Vector3d f_in = lawInput(c);
  const Eigen::Vector3d previous = impedance_.position();
  Eigen::Vector3d next = impedance_.update(f_in);
  const double max_step = params_.impedance_max_speed_mps * dt_s_;
  if ((next - previous).norm() > max_step) {
    next = previous + (next - previous).normalized() * max_step;
    impedance_.reset(next);  // keep the law's history consistent with what was commanded
  }
  p_cmd = origin_ + next + v_ * feed();
}

Eigen::Vector3d PaperImpedance::lawInput(const InsertionCycle& c) {
  return params_.impedance_push_force_n * v_ + deadBand(c.force, params_.impedance_dead_band_n);
}

Eigen::Vector3d GuidedSeating::lawInput(const InsertionCycle& c) {
  const Eigen::Vector3d axial = c.force.dot(v_) * v_;
  Eigen::Vector3d f_in = params_.impedance_push_force_n * v_ + deadBand(axial, params_.impedance_dead_band_n) +
                         deadBand(c.force - axial, params_.guided_lateral_dead_band_n);
  // Feed-forward while the part slides freely (axial resistance below the contact threshold) and
  // is short of the slow zone before the nominal bottom; the paper's impedance law (its gains,
  // stable against stiff contact) does the rest.
  const double speed = std::max(0.0, params_.guided_insert_speed_mps - params_.approach_speed_mps);
  if (c.axial_force < params_.impedance_dead_band_n && goal_.insertion_depth_m - c.depth > params_.guided_slow_zone_m) {
    feed_ += speed * dt_s_;
  } else if (c.axial_force > params_.contact_force_n && !feed_backed_off_) {
    // An obstacle met at speed (a step the plan did not expect): take back what the servo lag
    // carried past it, once, and leave the rest to the impedance law.
    feed_ = std::max(0.0, feed_ - kFeedBackoffCycles * speed * dt_s_);
    feed_backed_off_ = true;
  }
  return f_in;
}

std::unique_ptr<Insertion> makeInsertion(InsertionKind kind, const Eigen::Vector3d& v, double dt_s,
                                         const InsertionParameters& params, const InsertionGoal& goal,
                                         SurfaceReference surface, const Eigen::Vector3d& origin, double t,
                                         double depth) {
  if (kind == InsertionKind::GuidedSeating)
    return std::make_unique<GuidedSeating>(v, dt_s, params, goal, surface, origin, t, depth);
  return std::make_unique<PaperImpedance>(v, dt_s, params, goal, surface, origin, t, depth);
}

bool Ease::step(double t, double axial_force, Eigen::Vector3d& p_cmd) const {
  // A fixed dwell, not "until eased": ending as soon as the force was down (about 0.08 s in the
  // twin) left the tube wedged as often as no ease at all (vacuum tube, guided, 200 trials).
  if (t - since_ >= params_.ease_time_s) return true;
  // The search's axial admittance, towards the light push: the part stays on its stop.
  p_cmd += v_ * (params_.spiral_admittance_mps_per_n * (params_.ease_push_force_n - axial_force) * dt_s_);
  return false;
}

}  // namespace twinsert::compliance::detail
