#include "hop_search.hpp"

#include <algorithm>
#include <cmath>

namespace twinsert::compliance::detail {

namespace {
// The descent lands at the contact speed over the last this much above the face.
constexpr double kHopSlowZoneM = 0.0003;
// The face's height: each landing on the face moves it this share of the way.
constexpr double kHopFaceSmoothing = 0.5;
}  // namespace

bool HopSearch::resume(double t, const Eigen::Vector3d& p_cmd) {
  GuidedPathSearch::resume(t, p_cmd);
  // From its lift above the face, not above this dip: a D-sub's sleeve caught 0.5 mm down its boss
  // was dragged across it.
  stage_ = Stage::Lift;
  moved_ = 0.0;
  startYawProbe();
  return true;
}

void HopSearch::startYawProbe() {
  // Turns 0 (the find itself), +a, -a, +2a, -2a from the yaw at the find; then back to the pass's
  // angle and on along the spiral.
  if (params_.hop_yaw_probe_rad <= 0.0) return;
  if (probe_ == 0) {
    probe_yaw_ = yaw_.angle();
    pass_yaw_ = yaw_.centre();
  }
  ++probe_;
  // The turn waits for the lift (it starts in the air: turned while still down on a boss, the
  // sleeve was loaded past the force limit).
  turn_pending_ = true;
  if (probe_ > 4) {
    probe_ = 0;
    probing_ = false;
    turn_target_ = pass_yaw_;
    return;
  }
  const double k = std::ceil(probe_ / 2.0) * (probe_ % 2 == 1 ? 1.0 : -1.0);
  turn_target_ = probe_yaw_ + k * params_.hop_yaw_probe_rad;
  probing_ = true;
}

void HopSearch::stepLift(double axial_force) {
  // Away from the face at twice the contact speed: nothing to meet on the way up.
  const double speed = params_.approach_speed_mps * frame_.dt_s;
  axial_ = std::max(axial_ - 2.0 * speed, face_axial_ - params_.hop_lift_m);
  // Off the face (the command up and the push gone): move.
  if (axial_ <= face_axial_ - params_.hop_lift_m && axial_force < params_.spiral_release_force_n) stage_ = Stage::Move;
}

void HopSearch::stepMove(Eigen::Vector3d& reference) {
  const Eigen::Vector3d& v = frame_.v;
  if (turn_pending_) {
    yaw_.slewTo(turn_target_);
    turn_pending_ = false;
  }
  if (pass_transition_) {
    // To the next yaw pass's start, in the air (in the search's plane), while the tool turns.
    transition_point_ -= v * v.dot(transition_point_ - frame_.centre);
    if (glideTowards(frame_.centre + params_.spiral_start_radius_m * u_) && !yaw_.slewing()) {
      pass_transition_ = false;
      stage_ = Stage::Descend;
    }
    return;
  }
  if (probing_) {
    // Back onto the same spot, turned: land once the turn is done.
    if (!yaw_.slewing()) stage_ = Stage::Descend;
    return;
  }
  // An offset left by a return from the insertion (a false find) fades while in the air.
  const double fade = kPassReturnSpeed * frame_.dt_s;
  lateral_ =
      lateral_.norm() <= fade ? Eigen::Vector3d::Zero() : Eigen::Vector3d(lateral_ * (1.0 - fade / lateral_.norm()));
  // One pitch along the spiral at the search speed.
  const double ds = std::min(params_.guided_search_speed_mps * frame_.dt_s, params_.guided_pitch_m - moved_);
  advance(ds);
  moved_ += ds;
  reference = point();
  if (moved_ >= params_.guided_pitch_m - 1e-12 && !yaw_.slewing()) {
    moved_ = 0.0;
    stage_ = Stage::Descend;
  }
}

bool HopSearch::stepDescend(const SearchCycle& c) {
  const double speed = params_.approach_speed_mps * frame_.dt_s;
  if (c.axial_force > params_.contact_force_n) {
    // Back on something: the servo lags, so take the command back to where the part is.
    axial_ = frame_.v.dot(c.p - frame_.centre);
    if (c.depth - face_depth_ > params_.hop_found_drop_m) {
      if (!probing_) probe_ = 0;  // a new spot: its own probes
      return true;
    }
    // The face: follow its height (tilt, grasp), then hop on (a probe that landed on the face is
    // followed by the next probe).
    face_depth_ += kHopFaceSmoothing * (c.depth - face_depth_);
    face_axial_ = axial_;
    stage_ = Stage::Lift;
    if (probing_) startYawProbe();
    return false;
  }
  // Down at twice the contact speed to kHopSlowZoneM above the last landing on the face, then at
  // the contact speed (the same force overshoot as the linear search's).
  axial_ += axial_ < face_axial_ - kHopSlowZoneM ? 2.0 * speed : speed;
  return false;
}

bool HopSearch::stepOn(const SearchCycle& c, Eigen::Vector3d& p_cmd) {
  Eigen::Vector3d reference = point();
  switch (stage_) {
    case Stage::Lift:
      stepLift(c.axial_force);
      break;
    case Stage::Move:
      stepMove(reference);
      break;
    case Stage::Descend:
      if (stepDescend(c)) return true;
      break;
  }
  const Eigen::Vector3d& v = frame_.v;
  if (pass_transition_) {
    // Between passes: from where the last pass left the command, in the search's plane.
    p_cmd = transition_point_ - v * v.dot(transition_point_ - frame_.centre) + v * axial_;
    return false;
  }
  p_cmd = reference + lateral_ + v * axial_;
  return false;
}

}  // namespace twinsert::compliance::detail
