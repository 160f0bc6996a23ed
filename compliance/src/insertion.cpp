#include "twinsert/compliance/insertion.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>

namespace twinsert::compliance {

const char* strategyName(Strategy s) {
  switch (s) {
    case Strategy::Paper:
      return "paper";
    case Strategy::Guided:
      return "guided";
  }
  return "unknown";
}

const char* abortReasonName(AbortReason r) {
  switch (r) {
    case AbortReason::None:
      return "none";
    case AbortReason::ForceLimit:
      return "force_limit";
    case AbortReason::TorqueLimit:
      return "torque_limit";
    case AbortReason::NoContact:
      return "no_contact";
    case AbortReason::HoleNotFound:
      return "hole_not_found";
    case AbortReason::PhaseTimeout:
      return "phase_timeout";
    case AbortReason::Jammed:
      return "jammed";
    case AbortReason::IkFailure:
      return "ik_failure";
    case AbortReason::RobotFault:
      return "robot_fault";
    case AbortReason::StopRequested:
      return "stop_requested";
    case AbortReason::RetractTimeout:
      return "retract_timeout";
  }
  return "unknown";
}

namespace {

void requirePositive(double x, const char* name) {
  if (!(x > 0.0) || !std::isfinite(x))
    throw std::invalid_argument(std::string("insertion parameter ") + name + " must be positive");
}

// Largest joint change accepted between consecutive IK solutions: a bigger jump means the solver
// switched branch, which a Cartesian search motion of millimetres never needs.
constexpr double kMaxIkJumpRad = 0.2;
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
// The search's running height (the face's tilt, the grasp's compression) follows the measured
// depth with this time constant; a dip is a sink below it.
constexpr double kSearchHeightTimeConstantS = 0.3;
// A search caught on an edge crawls at this share of its pace (friction alone cannot hold it).
constexpr double kCaughtPaceShare = 0.2;
// The search's axial admittance keeps its offset within these bounds of the contact height, m
// (above; below: beyond the find's drop), so a lost contact cannot run the command away.
constexpr double kPreloadTravelM = 0.002;
// After a wedge back-off the next one waits until the force has fallen below this share of the
// back-off force.
constexpr double kBackoffRearmShare = 0.5;
// The hop search's face height: each landing on the face moves it this share of the way.
constexpr double kHopFaceSmoothing = 0.5;
// Seat detector: no progress is less than this much depth, m, while the push holds at least this
// share of impedance_push_force_n.
constexpr double kSeatProgressM = 0.0001;
constexpr double kSeatPushShare = 0.7;
// False finds the spiral and the sliding guided search return from.
constexpr int kMaxResumes = 5;
// The guided insertion's feed-forward, meeting an obstacle at speed, takes back this many cycles
// of its speed (the servo lag's worth), once.
constexpr double kFeedBackoffCycles = 4.0;

}  // namespace

InsertionController::InsertionController(const core::ArmKinematics& kinematics, const core::Pose& T_tcp_sensor,
                                         const InsertionParameters& params, const InsertionGoal& goal,
                                         double control_period_s)
    : kinematics_(kinematics),
      R_tcp_sensor_(T_tcp_sensor.linear()),
      p_tcp_sensor_(T_tcp_sensor.translation()),
      params_(params),
      goal_(goal),
      v_(goal.insertion_direction_world.normalized()),
      dt_(control_period_s),
      impedance_(params.impedance_mass, params.impedance_damping, params.impedance_stiffness, control_period_s,
                 params.impedance_law) {
  if (!(goal.insertion_direction_world.norm() > 1e-9))
    throw std::invalid_argument("insertion direction must be non-zero");
  requirePositive(control_period_s, "control_period_s");
  requirePositive(params.approach_speed_mps, "approach_speed_mps");
  requirePositive(params.contact_force_n, "contact_force_n");
  requirePositive(params.spiral_pitch_m, "spiral_pitch_m");
  requirePositive(params.spiral_delta_theta_rad, "spiral_delta_theta_rad");
  requirePositive(params.spiral_step_time_s, "spiral_step_time_s");
  requirePositive(params.spiral_max_radius_m, "spiral_max_radius_m");
  requirePositive(params.force_limit_n, "force_limit_n");
  requirePositive(params.torque_limit_nm, "torque_limit_nm");
  requirePositive(params.retract_speed_mps, "retract_speed_mps");
  requirePositive(params.hole_found_drop_m, "hole_found_drop_m");
  if (params.spiral_release_force_n >= params.contact_force_n)
    throw std::invalid_argument("insertion parameter spiral_release_force_n must be below contact_force_n");
  requirePositive(params.impedance_max_speed_mps, "impedance_max_speed_mps");
  if (params.contact_force_n >= params.force_limit_n)
    throw std::invalid_argument("insertion parameter contact_force_n must be below force_limit_n");
  if (params.strategy == Strategy::Guided) {
    requirePositive(params.fast_approach_speed_mps, "fast_approach_speed_mps");
    requirePositive(params.guided_pitch_m, "guided_pitch_m");
    requirePositive(params.guided_search_speed_mps, "guided_search_speed_mps");
    requirePositive(params.guided_insert_speed_mps, "guided_insert_speed_mps");
  }
  if (!(goal.insertion_depth_m > 0.0) || !(goal.approach_distance_m >= 0.0) || !(goal.depth_tolerance_m > 0.0))
    throw std::invalid_argument("insertion goal needs depth > 0, approach distance >= 0 and tolerance > 0");
}

void InsertionController::start(const core::ArmState& s) {
  t0_ = s.time_s;
  p_start_ = s.T_world_tcp.translation();
  R_start_ = s.T_world_tcp.linear();
  yaw_cmd_ = 0.0;
  ease_since_ = -1.0;
  yaw_slew_target_ = 0.0;
  yaw_slewing_ = false;
  pass_transition_ = false;
  p_cmd_ = p_start_;
  contact_travel_ = goal_.approach_distance_m;
  surface_ = SurfaceReference::Measured;
  spiral_.reset();
  spiral_index_ = 0;
  result_ = InsertionResult{};
  trace_.clear();
  stop_requested_ = false;
  phase_ = Phase::Idle;
  enter(Phase::LinearSearch, 0.0);
}

void InsertionController::enter(Phase p, double t) {
  const int index = phase_ == Phase::LinearSearch   ? 0
                    : phase_ == Phase::SpiralSearch ? 1
                    : phase_ == Phase::Impedance    ? 2
                                                    : -1;
  if (index >= 0) result_.phase_time_s[static_cast<size_t>(index)] += t - phase_t0_;
  if (phase_ == Phase::Retract) result_.retract_time_s += t - phase_t0_;
  phase_ = p;
  phase_t0_ = t;
  if (p == Phase::Succeeded || p == Phase::Failed || p == Phase::Stopped) {
    result_.finished = true;
    result_.success = p == Phase::Succeeded;
    result_.total_time_s = t;
  }
}

void InsertionController::enterImpedance(double t, double depth) {
  enter(Phase::Impedance, t);
  impedance_.reset(Eigen::Vector3d::Zero());
  impedance_origin_ = p_cmd_;
  seat_depth_ = depth;
  seat_since_ = t;
  guided_feed_ = 0.0;
  guided_feed_backed_off_ = false;
}

void InsertionController::abort(AbortReason reason, const std::string& message, double t) {
  result_.reason = reason;
  result_.message = message;
  // A fault or an IK failure leaves no safe motion to command; everything else backs out first.
  const bool can_retract =
      reason != AbortReason::RobotFault && reason != AbortReason::IkFailure && reason != AbortReason::StopRequested;
  // The retract's bound: its path (out, then across) at retract speed, twice, plus the slack.
  if (can_retract)
    retract_bound_s_ =
        2.0 * (std::max(travel(p_cmd_), 0.0) + (p_start_ - p_cmd_).norm()) / params_.retract_speed_mps + kRetractSlackS;
  enter(can_retract ? Phase::Retract : (reason == AbortReason::StopRequested ? Phase::Stopped : Phase::Failed), t);
}

core::ArmCommand InsertionController::commandTo(const Eigen::Vector3d& p_world, const core::ArmState& s) {
  core::Pose T = core::Pose::Identity();
  T.linear() = yaw_cmd_ == 0.0 ? R_start_ : Eigen::Matrix3d(Eigen::AngleAxisd(yaw_cmd_, v_) * R_start_);
  T.translation() = p_world;
  std::array<core::Joint6, core::UrKinematics::kMaxSolutions> solutions;
  const int n = kinematics_.solveTcp(T, s.q_target, solutions);
  if (n == 0 || (solutions[0] - s.q_target).cwiseAbs().maxCoeff() > kMaxIkJumpRad) {
    abort(AbortReason::IkFailure, "no inverse-kinematics solution near the current configuration", s.time_s - t0_);
    return core::ArmCommand::stop();
  }
  return core::ArmCommand::servo(solutions[0]);
}

core::ArmCommand InsertionController::step(const core::ArmState& s) {
  const double t = s.time_s - t0_;
  if (phase_ == Phase::Idle || finished()) return core::ArmCommand{};
  if (stop_requested_) {
    abort(AbortReason::StopRequested, "stop requested", t);
    return core::ArmCommand::stop();
  }
  if (s.robot_mode != core::RobotMode::Running || s.safety_mode != core::SafetyMode::Normal) {
    abort(AbortReason::RobotFault,
          "robot left the running state (robot mode " + std::to_string(static_cast<int>(s.robot_mode)) +
              ", safety mode " + std::to_string(static_cast<int>(s.safety_mode)) + ")",
          t);
    return core::ArmCommand::stop();
  }

  const Eigen::Matrix3d R_world_sensor = s.T_world_tcp.linear() * R_tcp_sensor_;
  const Eigen::Vector3d force = R_world_sensor * s.wrench_sensor.head<3>();
  const Eigen::Vector3d torque = R_world_sensor * s.wrench_sensor.tail<3>();
  const Eigen::Vector3d p = s.T_world_tcp.translation();
  result_.peak_force_n = std::max(result_.peak_force_n, force.norm());
  result_.peak_torque_nm = std::max(result_.peak_torque_nm, torque.norm());
  const Eigen::Quaterniond q_tcp(s.T_world_tcp.linear());
  trace_.push_back({t, phase_, p, q_tcp.coeffs(), p_cmd_, s.wrench_sensor, force});

  // The sensor reads the environment's push on the tool, so resistance to insertion is along -v.
  const double axial_force = -v_.dot(force);
  const double depth = travel(p) - contact_travel_;
  result_.final_depth_m = depth;

  if (phase_ != Phase::Retract) {
    if (force.norm() > params_.force_limit_n) {
      abort(AbortReason::ForceLimit, "force " + std::to_string(force.norm()) + " N beyond the limit", t);
    } else if (torque.norm() > params_.torque_limit_nm) {
      abort(AbortReason::TorqueLimit, "torque " + std::to_string(torque.norm()) + " N m beyond the limit", t);
    }
  }

  if (phase_ == Phase::SpiralSearch && !hopping()) trackSearchHeight(t, depth);
  // Not on lateral wall contact: a wall off the axis twists the tool whatever its yaw.
  if (phase_ == Phase::Impedance || (phase_ == Phase::SpiralSearch && (dipped_ || yaw_slewing_))) {
    // The moment about the TCP: the sensor sits a hand's length up the tool, where a lateral
    // force alone reads as a large moment (about axes normal to the tool, not about v for an
    // axial grasp; the transfer keeps it right for any grasp).
    const Eigen::Vector3d p_world_sensor = s.T_world_tcp * p_tcp_sensor_;
    complyYaw(torque + (p_world_sensor - p).cross(force));
  }

  switch (phase_) {
    case Phase::LinearSearch:
      stepLinear(s, t, depth, axial_force);
      break;
    case Phase::SpiralSearch:
      if (guided())
        stepGuidedSearch(t, p, depth, axial_force, force);
      else
        stepSpiral(t, depth, axial_force, force);
      break;
    case Phase::Impedance:
      if (ease_since_ >= 0.0)
        stepEase(t, axial_force);
      else
        stepImpedance(t, depth, axial_force, force);
      break;
    case Phase::Retract:
      stepRetract(t, p, force);
      break;
    default:
      break;
  }
  if (finished()) return phase_ == Phase::Succeeded ? core::ArmCommand{} : core::ArmCommand::stop();
  return commandTo(p_cmd_, s);
}

namespace {
constexpr double kYawSlewRadPerS = 0.25;
// False finds a hop search may return from: each find's yaw probes count (the spiral timeout
// bounds the search in any case).
constexpr int kMaxHopResumes = 30;
// The hop search lands at the contact speed over the last this much above the face.
constexpr double kHopSlowZoneM = 0.0003;
constexpr double kPassReturnSpeed = 0.005;  // m/s, below the spiral's capped path speed
}  // namespace

void InsertionController::trackSearchHeight(double t, double depth) {
  // The search's height drifts with the surface's tilt and the preload's grasp compression; a
  // dip is a sudden sink below that running height.
  if (std::isnan(spiral_height_)) spiral_height_ = depth;
  dipped_ = depth - spiral_height_ > params_.spiral_dip_depth_m;
  if (!dipped_) {
    spiral_height_ += (depth - spiral_height_) * std::min(1.0, dt_ / kSearchHeightTimeConstantS);
    dip_since_ = -1.0;
  } else if (dip_since_ < 0.0) {
    dip_since_ = t;
  }
}

void InsertionController::stepRetract(double t, const Eigen::Vector3d& p, const Eigen::Vector3d& force) {
  // Straight back out along the insertion axis first, then across to the start: a part still
  // in the opening is not dragged sideways against its walls.
  const double step = params_.retract_speed_mps * dt_;
  const double back = travel(p_cmd_);
  if (t - phase_t0_ > retract_bound_s_) {
    char why[160];
    std::snprintf(why, sizeof why, "; then the retract did not get back out within %.1f s (arm stopped)",
                  retract_bound_s_);
    result_.message += why;
    result_.reason = AbortReason::RetractTimeout;
    enter(Phase::Failed, t);
    return;
  }
  if (back > kRetractAxialToleranceM) {
    p_cmd_ -= v_ * std::min(back, step);
    // Give way to a wall's push: the force that tripped the abort is relieved, not dragged out.
    Eigen::Vector3d yield = params_.retract_lateral_admittance_mps_per_n *
                            deadBand(force - force.dot(v_) * v_, kRetractLateralDeadBandN) * dt_;
    if (yield.norm() > kRetractLateralSpeedShare * step) yield *= kRetractLateralSpeedShare * step / yield.norm();
    p_cmd_ += yield;
    return;
  }
  const Eigen::Vector3d to_start = p_start_ - p_cmd_;
  if (to_start.norm() <= step) {
    p_cmd_ = p_start_;
    if ((p - p_start_).norm() < kRetractArrivalM || t - phase_t0_ > kRetractSettleS) enter(Phase::Failed, t);
  } else {
    p_cmd_ += to_start.normalized() * step;
  }
}

void InsertionController::clampLateralOffset(const Eigen::Vector3d& reference) {
  // The admittance may carry the part anywhere inside the search radius (a wall's push is the best
  // hint there is), but not beyond it: the reference and the offset together stay in the circle.
  // Bounding the offset alone let the two add up to twice the radius, where a D-sub's pins hang
  // over the edge of its boss and catch on it.
  const double radius = params_.spiral_max_radius_m;
  Eigen::Vector3d from_centre = reference - search_centre_;
  from_centre -= from_centre.dot(v_) * v_;
  const Eigen::Vector3d total = from_centre + spiral_lateral_;
  if (total.norm() > radius) spiral_lateral_ = total * (radius / total.norm()) - from_centre;
}

void InsertionController::followLateralForce(double gain_mps_per_n, const Eigen::Vector3d& force_beyond_band) {
  // With the part in a chamfer or bore the lateral contact is stiff (about 10^5 N/m), and an
  // admittance step of gain × force × dt then overshoots: at 2 mm/s per N and 8 ms the loop gain is
  // above 2 and the offset swings ±0.5 mm a cycle, the force ±30 N. The speed cap bounds the step.
  Eigen::Vector3d step = gain_mps_per_n * force_beyond_band * dt_;
  const double max_step = params_.spiral_lateral_max_speed_mps * dt_;
  if (max_step > 0.0 && step.norm() > max_step) step *= max_step / step.norm();
  spiral_lateral_ += step;
}

void InsertionController::backOffIfWedged(double force_norm) {
  // Wedged in the opening (a rim caught at a wrong yaw): lift out of it before the force limit,
  // once per wedge (again only after the part has pressed back down to the contact force).
  if (params_.spiral_backoff_force_n <= 0.0) return;
  if (force_norm > params_.spiral_backoff_force_n && !backed_off_) {
    spiral_axial_ -= params_.spiral_backoff_m;
    backed_off_ = true;
    ++result_.search_backoffs;
  } else if (backed_off_ && force_norm < params_.spiral_backoff_force_n * kBackoffRearmShare) {
    backed_off_ = false;
  }
}

bool InsertionController::holeFound(double depth, double axial_force) const {
  return (axial_force < params_.spiral_release_force_n && depth > params_.hole_found_drop_m) ||
         (params_.hole_found_depth_m > 0.0 && depth > params_.hole_found_depth_m);
}

bool InsertionController::dipHold(double t) const {
  return params_.spiral_dip_hold_s > 0.0 && dipped_ && t - dip_since_ < params_.spiral_dip_hold_s;
}

void InsertionController::holdPreload(double axial_force) {
  spiral_axial_ += params_.spiral_admittance_mps_per_n * (params_.spiral_push_force_n - axial_force) * dt_;
  spiral_axial_ = std::clamp(spiral_axial_, -kPreloadTravelM, params_.hole_found_drop_m + kPreloadTravelM);
}

bool InsertionController::glideTowards(const Eigen::Vector3d& target) {
  const Eigen::Vector3d d = target - transition_point_;
  const double step = kPassReturnSpeed * dt_;
  transition_point_ = d.norm() <= step ? target : Eigen::Vector3d(transition_point_ + d.normalized() * step);
  return transition_point_ == target;
}

void InsertionController::glideStep(const Eigen::Vector3d& pass_start, double axial_force) {
  // In the plane through the start pose: the glide is lateral, the preload's admittance axial.
  const double height = v_.dot(pass_start - p_start_);
  const Eigen::Vector3d target = pass_start - v_ * height;
  if (glideTowards(target) && !yaw_slewing_) pass_transition_ = false;
  holdPreload(axial_force);
  p_cmd_ = transition_point_ + v_ * (height + spiral_axial_);
}

std::string InsertionController::passesText() const {
  return " (" + std::to_string(result_.search_passes) + (result_.search_passes == 1 ? " pass)" : " passes)");
}

bool InsertionController::nextYawPass() {
  // Angles 0, +step, -step, +2 step, ...: pass k (from 0) turns to ceil(k/2) steps, signed.
  const int k = result_.search_passes;
  const double angle = std::ceil(k / 2.0) * params_.spiral_yaw_step_rad * (k % 2 == 1 ? 1.0 : -1.0);
  if (params_.spiral_yaw_search_rad <= 0.0 || params_.spiral_yaw_step_rad <= 0.0 ||
      std::abs(angle) > params_.spiral_yaw_search_rad + 1e-12)
    return false;
  ++result_.search_passes;
  // A fresh pass from the centre: what the admittance learnt belonged to the last angle. The
  // command glides there from where it is.
  transition_point_ = p_cmd_ - v_ * v_.dot(p_cmd_ - p_start_);
  pass_transition_ = true;
  spiral_lateral_.setZero();
  yaw_slew_target_ = angle;
  yaw_slewing_ = true;
  return true;
}

void InsertionController::complyYaw(const Eigen::Vector3d& torque_world_at_tcp) {
  if (yaw_slewing_) {
    // Turning to the yaw search's next angle, pressed lightly on the face: slow enough for the
    // servo (a wrist joint moves about as fast as this).
    const double step = kYawSlewRadPerS * dt_;
    const double diff = yaw_slew_target_ - yaw_cmd_;
    yaw_cmd_ = std::abs(diff) <= step ? yaw_slew_target_ : yaw_cmd_ + std::copysign(step, diff);
    yaw_slewing_ = yaw_cmd_ != yaw_slew_target_;
    result_.final_yaw_rad = yaw_cmd_;
    return;
  }
  if (params_.yaw_admittance_radps_per_nm <= 0.0) return;
  const double tau = torque_world_at_tcp.dot(v_);
  const double beyond =
      std::abs(tau) > params_.yaw_dead_band_nm ? tau - std::copysign(params_.yaw_dead_band_nm, tau) : 0.0;
  // The sensor reads the environment's moment on the tool: turning with it relieves it.
  // The compliance turns at most yaw_max_rad away from the search's current angle.
  const double centre = yaw_slew_target_;
  yaw_cmd_ = std::clamp(yaw_cmd_ + params_.yaw_admittance_radps_per_nm * beyond * dt_, centre - params_.yaw_max_rad,
                        centre + params_.yaw_max_rad);
  result_.final_yaw_rad = yaw_cmd_;
}

void InsertionController::stepLinear(const core::ArmState& s, double t, double depth, double axial_force) {
  const Eigen::Vector3d p = s.T_world_tcp.translation();
  if (axial_force > params_.contact_force_n) {
    contact_travel_ = travel(p);
    // The servo lags its target: searching around the measured pose, not the command that is
    // already ahead of it, keeps the arm from pressing on after contact.
    p_cmd_ = p;
    // Contact already below the nominal surface means the peg is in the hole (on its bottom or on
    // a step): no search needed.
    if (contact_travel_ - goal_.approach_distance_m > params_.surface_tolerance_m) {
      contact_travel_ = goal_.approach_distance_m;
      surface_ = SurfaceReference::AssumedInHole;
      enterImpedance(t, depth);
      return;
    }
    spiral_ = std::make_unique<SpiralPath>(p_cmd_, v_, params_.spiral_start_radius_m, params_.spiral_pitch_m,
                                           params_.spiral_delta_theta_rad);
    spiral_index_ = 0;
    spiral_clock_ = 0.0;
    spiral_axial_ = 0.0;
    result_.search_passes = 1;
    backed_off_ = false;
    spiral_height_ = std::numeric_limits<double>::quiet_NaN();
    dip_since_ = -1.0;
    dipped_ = false;
    spiral_lateral_.setZero();
    search_centre_ = p_cmd_;
    guided_u_ = planeStartDirection(v_);
    guided_theta_ = 0.0;
    guided_radius_ = 0.0;
    guided_resumes_ = 0;
    hop_stage_ = HopStage::Lift;
    hop_face_axial_ = 0.0;
    hop_face_depth_ = 0.0;
    hop_moved_ = 0.0;
    hop_probe_ = 0;
    hop_probing_ = false;
    hop_turn_pending_ = false;
    hop_search_t0_ = t;
    enter(Phase::SpiralSearch, t);
    return;
  }
  if (travel(p_cmd_) > goal_.approach_distance_m + goal_.insertion_depth_m + params_.approach_overtravel_m) {
    abort(AbortReason::NoContact, "travelled past the expected surface without contact", t);
    return;
  }
  if (t - phase_t0_ > params_.linear_timeout_s) {
    abort(AbortReason::PhaseTimeout, "linear search timed out", t);
    return;
  }
  // Guided: past the nominal surface by more than its tolerance without contact, the part is
  // already in the hole: straight to the insertion, whose speed does not wait for the bottom.
  if (guided() && travel(p) - goal_.approach_distance_m > params_.surface_tolerance_m) {
    contact_travel_ = goal_.approach_distance_m;
    surface_ = SurfaceReference::AssumedFree;
    p_cmd_ = p;
    enterImpedance(t, depth);
    return;
  }
  double speed = params_.approach_speed_mps;
  // Guided: fast through the free space the plan vouches for, slow over the last part so that the
  // contact is met at the same speed as the paper's (the same force overshoot). The measured pose
  // decides, since the servo lags the command by a few cycles at speed.
  if (guided() && travel(p) < goal_.approach_distance_m - params_.approach_slowdown_m) {
    const double remaining = goal_.approach_distance_m - params_.approach_slowdown_m - travel(p_cmd_);
    speed = std::clamp(remaining / dt_, params_.approach_speed_mps, params_.fast_approach_speed_mps);
  }
  p_cmd_ += v_ * (speed * dt_);
}

void InsertionController::stepSpiral(double t, double depth, double axial_force, const Eigen::Vector3d& force) {
  // Found only when the force has gone and the peg has sunk: the grasp's compliance alone lets the
  // TCP creep past the contact height while the peg is still on the surface.
  if (holeFound(depth, axial_force)) {
    result_.spiral_radius_at_find_m = spiral_->radius(spiral_index_);
    enterImpedance(t, depth);
    return;
  }
  if (spiral_->radius(spiral_index_ + 1) > params_.spiral_max_radius_m) {
    if (nextYawPass()) {
      spiral_index_ = 0;
      spiral_clock_ = 0.0;
      return;
    }
    abort(AbortReason::HoleNotFound, "spiral reached its maximum radius without finding the hole" + passesText(), t);
    return;
  }
  if (t - phase_t0_ > params_.spiral_timeout_s) {
    abort(AbortReason::PhaseTimeout, "spiral search timed out", t);
    return;
  }
  if (pass_transition_) {
    glideStep(spiral_->point(0), axial_force);
    return;
  }
  // Time for the segment from point i to i+1: the step time, or longer where the path-speed cap asks.
  auto step_time = [&](long i) {
    const double capped = params_.spiral_max_path_speed_mps > 0.0
                              ? (spiral_->point(i + 1) - spiral_->point(i)).norm() / params_.spiral_max_path_speed_mps
                              : 0.0;
    return std::max(params_.spiral_step_time_s, capped);
  };
  const Eigen::Vector3d lateral_force = force - force.dot(v_) * v_;
  const double edge_bound =
      params_.spiral_edge_ratio > 0.0 ? params_.spiral_edge_ratio * std::max(axial_force, 0.0) : 0.0;
  const bool on_edge = params_.spiral_edge_ratio > 0.0 &&
                       lateral_force.norm() > std::max(params_.spiral_lateral_dead_band_n, edge_bound);
  // In a dip the reference waits (up to spiral_dip_hold_s) while the chamfer centres the part.
  const bool dip_hold = dipHold(t);
  if (axial_force >= params_.spiral_release_force_n && !dip_hold)
    spiral_clock_ += on_edge ? kCaughtPaceShare * dt_ : dt_;
  while (spiral_clock_ >= step_time(spiral_index_)) {
    spiral_clock_ -= step_time(spiral_index_);
    ++spiral_index_;
  }
  // Between spiral points move linearly, so the arm sees a smooth path through the exact points.
  const double a = spiral_clock_ / step_time(spiral_index_);
  const Eigen::Vector3d lateral = (1.0 - a) * spiral_->point(spiral_index_) + a * spiral_->point(spiral_index_ + 1);
  // Axial admittance keeps a light preload, so the peg drops when it passes over the hole.
  backOffIfWedged(force.norm());
  holdPreload(axial_force);
  followLateralForce(params_.spiral_lateral_admittance_mps_per_n,
                     deadBand(lateral_force, dip_hold ? params_.spiral_lateral_dead_band_n
                                                      : std::max(params_.spiral_lateral_dead_band_n, edge_bound)));
  clampLateralOffset(lateral);
  p_cmd_ = lateral + spiral_lateral_ + v_ * spiral_axial_;
}

void InsertionController::stepGuidedSearch(double t, const Eigen::Vector3d& p, double depth, double axial_force,
                                           const Eigen::Vector3d& force) {
  if (holeFound(depth, axial_force)) {
    result_.spiral_radius_at_find_m = guided_radius_;
    enterImpedance(t, depth);
    return;
  }
  if (guided_radius_ > params_.spiral_max_radius_m) {
    if (nextYawPass()) {
      guided_theta_ = 0.0;
      guided_radius_ = 0.0;
      hop_moved_ = 0.0;  // a hop search is in the air here (the radius grows only then): it stays there
      return;
    }
    abort(AbortReason::HoleNotFound, "search reached its maximum radius without finding the hole" + passesText(), t);
    return;
  }
  // The hop search's returns from false finds (its yaw probes) restart the phase clock: its
  // timeout counts from the search's start.
  if (t - (hopping() ? hop_search_t0_ : phase_t0_) > params_.spiral_timeout_s) {
    abort(AbortReason::PhaseTimeout, "search timed out", t);
    return;
  }
  if (hopping()) {
    stepHop(t, p, depth, axial_force);
    return;
  }
  if (pass_transition_) {
    glideStep(search_centre_ + params_.spiral_start_radius_m * guided_u_, axial_force);
    return;
  }
  const Eigen::Vector3d lateral_force = force - force.dot(v_) * v_;
  // The reference waits while the part is caught on an edge (lateral force) or is dropping (the
  // release criterion), so the search never drags a part that has begun to enter.
  // A catch slows the reference to a crawl rather than stopping it, so friction alone cannot hold
  // the search for ever.
  // Friction alone keeps |F_lateral| ≤ μ F_axial; beyond guided_edge_ratio × F_axial (a bound on μ)
  // the contact normal leans over: an edge or a chamfer, the side of the hole.
  const double friction_bound = params_.guided_edge_ratio * std::max(axial_force, 0.0);
  const bool caught = lateral_force.norm() > std::max(params_.guided_stall_force_n, friction_bound);
  const bool dip_hold = dipHold(t);
  if (axial_force >= params_.spiral_release_force_n && !dip_hold) {
    // Archimedean spiral r = r0 + p θ / 2π followed at a constant path speed: dθ = ds / sqrt(r² + (p/2π)²).
    const double b = params_.guided_pitch_m / (2.0 * M_PI);
    const double ds = params_.guided_search_speed_mps * dt_ * (caught ? kCaughtPaceShare : 1.0);
    const double r = std::max(guided_radius_, params_.spiral_start_radius_m);
    guided_theta_ += ds / std::sqrt(r * r + b * b);
    guided_radius_ = params_.spiral_start_radius_m + b * guided_theta_;
  }
  const Eigen::Vector3d lateral = guidedPoint();
  backOffIfWedged(force.norm());
  holdPreload(axial_force);
  // Wrench guidance: a part caught on the hole's edge is pushed by the wall towards the hole; the
  // admittance follows that push while the reference waits.
  // Only the part of the lateral force that friction cannot explain is followed: friction drags
  // against the motion and following it would only slow the search.
  followLateralForce(params_.guided_lateral_admittance_mps_per_n,
                     deadBand(lateral_force, dip_hold ? params_.spiral_lateral_dead_band_n
                                                      : std::max(params_.spiral_lateral_dead_band_n, friction_bound)));
  clampLateralOffset(lateral);
  p_cmd_ = lateral + spiral_lateral_ + v_ * spiral_axial_;
}

void InsertionController::reachedDepth(double t) {
  if (params_.ease_time_s > 0.0)
    ease_since_ = t;
  else
    enter(Phase::Succeeded, t);
}

void InsertionController::stepEase(double t, double axial_force) {
  // A fixed dwell, not "until eased": ending as soon as the force was down (about 0.08 s in the
  // twin) left the tube wedged as often as no ease at all (vacuum tube, guided, 200 trials).
  if (t - ease_since_ >= params_.ease_time_s) {
    enter(Phase::Succeeded, t);
    return;
  }
  // The search's axial admittance, towards the light push: the part stays on its stop.
  p_cmd_ += v_ * (params_.spiral_admittance_mps_per_n * (params_.ease_push_force_n - axial_force) * dt_);
}

Eigen::Vector3d InsertionController::guidedPoint() const {
  const Eigen::Matrix3d turn = rodrigues(guided_theta_, v_);
  return search_centre_ + guided_radius_ * (turn * guided_u_);
}

void InsertionController::startYawProbe() {
  // Turns 0 (the find itself), +a, -a, +2a, -2a from the yaw at the find; then back to the pass's
  // angle and on along the spiral.
  if (params_.hop_yaw_probe_rad <= 0.0) return;
  if (hop_probe_ == 0) {
    hop_probe_yaw_ = yaw_cmd_;
    hop_pass_yaw_ = yaw_slew_target_;
  }
  ++hop_probe_;
  // The turn waits for the lift (it starts in the air: turned while still down on a boss, the
  // sleeve was loaded past the force limit).
  hop_turn_pending_ = true;
  if (hop_probe_ > 4) {
    hop_probe_ = 0;
    hop_probing_ = false;
    hop_turn_target_ = hop_pass_yaw_;
    return;
  }
  const double k = std::ceil(hop_probe_ / 2.0) * (hop_probe_ % 2 == 1 ? 1.0 : -1.0);
  hop_turn_target_ = hop_probe_yaw_ + k * params_.hop_yaw_probe_rad;
  hop_probing_ = true;
}

void InsertionController::stepHop(double t, const Eigen::Vector3d& p, double depth, double axial_force) {
  const double speed = params_.approach_speed_mps * dt_;
  const double b = params_.guided_pitch_m / (2.0 * M_PI);
  Eigen::Vector3d lateral = guidedPoint();
  switch (hop_stage_) {
    case HopStage::Lift:
      // Away from the face at twice the contact speed: nothing to meet on the way up.
      spiral_axial_ = std::max(spiral_axial_ - 2.0 * speed, hop_face_axial_ - params_.hop_lift_m);
      // Off the face (the command up and the push gone): move.
      if (spiral_axial_ <= hop_face_axial_ - params_.hop_lift_m && axial_force < params_.spiral_release_force_n)
        hop_stage_ = HopStage::Move;
      break;
    case HopStage::Move:
      if (hop_turn_pending_) {
        yaw_slew_target_ = hop_turn_target_;
        yaw_slewing_ = true;
        hop_turn_pending_ = false;
      }
      if (pass_transition_) {
        // To the next yaw pass's start, in the air (in the search's plane), while the tool turns.
        transition_point_ -= v_ * v_.dot(transition_point_ - search_centre_);
        if (glideTowards(search_centre_ + params_.spiral_start_radius_m * guided_u_) && !yaw_slewing_) {
          pass_transition_ = false;
          hop_stage_ = HopStage::Descend;
        }
      } else if (hop_probing_) {
        // Back onto the same spot, turned: land once the turn is done.
        if (!yaw_slewing_) hop_stage_ = HopStage::Descend;
      } else {
        // An offset left by a return from the insertion (a false find) fades while in the air.
        const double fade = kPassReturnSpeed * dt_;
        spiral_lateral_ = spiral_lateral_.norm() <= fade
                              ? Eigen::Vector3d::Zero()
                              : Eigen::Vector3d(spiral_lateral_ * (1.0 - fade / spiral_lateral_.norm()));
        // One pitch along the spiral at the search speed (dθ = ds / sqrt(r² + b²)).
        const double ds = std::min(params_.guided_search_speed_mps * dt_, params_.guided_pitch_m - hop_moved_);
        const double r = std::max(guided_radius_, params_.spiral_start_radius_m);
        guided_theta_ += ds / std::sqrt(r * r + b * b);
        guided_radius_ = params_.spiral_start_radius_m + b * guided_theta_;
        hop_moved_ += ds;
        lateral = guidedPoint();
        if (hop_moved_ >= params_.guided_pitch_m - 1e-12 && !yaw_slewing_) {
          hop_moved_ = 0.0;
          hop_stage_ = HopStage::Descend;
        }
      }
      break;
    case HopStage::Descend:
      if (axial_force > params_.contact_force_n) {
        // Back on something: the servo lags, so take the command back to where the part is.
        spiral_axial_ = v_.dot(p - search_centre_);
        if (depth - hop_face_depth_ > params_.hop_found_drop_m) {
          if (!hop_probing_) hop_probe_ = 0;  // a new spot: its own probes
          result_.spiral_radius_at_find_m = guided_radius_;
          enterImpedance(t, depth);
          return;
        }
        // The face: follow its height (tilt, grasp), then hop on (a probe that landed on the face
        // is followed by the next probe).
        hop_face_depth_ += kHopFaceSmoothing * (depth - hop_face_depth_);
        hop_face_axial_ = spiral_axial_;
        hop_stage_ = HopStage::Lift;
        if (hop_probing_) startYawProbe();
        break;
      }
      // Down at twice the contact speed to kHopSlowZoneM above the last landing on the face,
      // then at the contact speed (the same force overshoot as the linear search's).
      spiral_axial_ += spiral_axial_ < hop_face_axial_ - kHopSlowZoneM ? 2.0 * speed : speed;
      break;
  }
  if (pass_transition_) {
    // Between passes: from where the last pass left the command, in the search's plane.
    p_cmd_ = transition_point_ - v_ * v_.dot(transition_point_ - search_centre_) + v_ * spiral_axial_;
    return;
  }
  p_cmd_ = lateral + spiral_lateral_ + v_ * spiral_axial_;
}

// Held without progress well short of the depth the plan expects, after a search that only looked
// like a find (the part dipped into a chamfer and stopped on the hole's edge): back to the search
// where it left off, rather than pushing until the timeout. Only near the surface (within
// seat_tolerance_m, a chamfer's reach): deeper, the part is in and has met a step of the
// counterpart, which the impedance law has to push through.
bool InsertionController::falseFind(double t, double depth) const {
  if (spiral_ == nullptr || (!guided() && !(params_.spiral_resume_time_s > 0.0))) return false;
  const double held_s = guided() ? params_.guided_resume_time_s : params_.spiral_resume_time_s;
  return t - seat_since_ >= held_s &&
         depth < std::min(params_.seat_tolerance_m, goal_.insertion_depth_m - params_.seat_tolerance_m) &&
         guided_resumes_ < (hopping() ? kMaxHopResumes : kMaxResumes);
}

bool InsertionController::resumeSearch(double t) {
  if (guided()) {
    // The search's axial offset takes over where the insertion left the command: no jump.
    spiral_axial_ = (p_cmd_ - search_centre_).dot(v_);
    spiral_lateral_ =
        p_cmd_ - search_centre_ - spiral_axial_ * v_ - guided_radius_ * (rodrigues(guided_theta_, v_) * guided_u_);
    // A hop search lifts off from here to its lift above the face (not above this dip: a D-sub's
    // sleeve caught 0.5 mm down its boss was dragged across it) and hops on, first back onto this
    // spot turned by the yaw probes.
    hop_stage_ = HopStage::Lift;
    hop_moved_ = 0.0;
    if (hopping()) startYawProbe();
  } else {
    // The spiral takes over at its current point, its offsets set to where the insertion left the
    // command (no jump), only where it may go on without one (its admittance offset stays in the
    // radius); the running height starts again from here.
    const Eigen::Vector3d ref = spiral_->point(spiral_index_);
    const double axial = (p_cmd_ - ref).dot(v_);
    const Eigen::Vector3d lateral = p_cmd_ - ref - axial * v_;
    if (lateral.norm() > params_.spiral_max_radius_m) return false;
    spiral_clock_ = 0.0;
    spiral_axial_ = axial;
    spiral_lateral_ = lateral;
    spiral_height_ = std::numeric_limits<double>::quiet_NaN();
    dip_since_ = -1.0;
  }
  ++guided_resumes_;
  enter(Phase::SpiralSearch, t);
  return true;
}

void InsertionController::stepImpedance(double t, double depth, double axial_force, const Eigen::Vector3d& force) {
  // Depth from an assumed (nominal) surface is only as good as the pre-assembly pose: a part
  // handed over 0.5 mm short reached the nominal depth and was released up to 1 mm out of its
  // socket (issue 19, power_plug and vacuum_tube through the server). Then the depth counts only
  // at the part's stop: met in free space (guided, no contact before), the first resistance;
  // contact already inside the hole (the part slides in against friction or a step), only the
  // seat below (no progress under the push).
  const bool at_stop = surface_ == SurfaceReference::Measured ||
                       (surface_ == SurfaceReference::AssumedFree && axial_force >= params_.contact_force_n);
  if (depth >= goal_.insertion_depth_m - goal_.depth_tolerance_m && at_stop) {
    reachedDepth(t);
    return;
  }
  if (surface_ != SurfaceReference::Measured && depth > goal_.insertion_depth_m + params_.approach_overtravel_m) {
    abort(AbortReason::NoContact, "travelled past the full depth without meeting the stop", t);
    return;
  }
  const double seat_time = guided() ? params_.guided_seat_time_s : params_.seat_time_s;
  // Seated against the bottom: no progress while the push is held.
  if (std::abs(depth - seat_depth_) > kSeatProgressM || axial_force < kSeatPushShare * params_.impedance_push_force_n) {
    seat_depth_ = depth;
    seat_since_ = t;
  } else if (t - seat_since_ >= seat_time && depth >= goal_.insertion_depth_m - params_.seat_tolerance_m) {
    reachedDepth(t);
    return;
  }
  if (falseFind(t, depth) && resumeSearch(t)) return;
  if (t - phase_t0_ > params_.impedance_timeout_s) {
    abort(AbortReason::Jammed, "impedance phase timed out short of full depth", t);
    return;
  }
  Eigen::Vector3d f_in;
  if (guided()) {
    // Axial and lateral contact forces with separate bands: the axial one as the paper's, the
    // lateral one light, so the walls centre the part instead of carrying a preload.
    const Eigen::Vector3d axial = force.dot(v_) * v_;
    f_in = params_.impedance_push_force_n * v_ + deadBand(axial, params_.impedance_dead_band_n) +
           deadBand(force - axial, params_.guided_lateral_dead_band_n);
    // Feed-forward while the part slides freely (axial resistance below the contact threshold) and
    // is short of the slow zone before the nominal bottom; the paper's impedance law (its gains,
    // stable against stiff contact) does the rest.
    const double speed = std::max(0.0, params_.guided_insert_speed_mps - params_.approach_speed_mps);
    if (axial_force < params_.impedance_dead_band_n && goal_.insertion_depth_m - depth > params_.guided_slow_zone_m) {
      guided_feed_ += speed * dt_;
    } else if (axial_force > params_.contact_force_n && !guided_feed_backed_off_) {
      // An obstacle met at speed (a step the plan did not expect): take back what the servo lag
      // carried past it, once, and leave the rest to the impedance law.
      guided_feed_ = std::max(0.0, guided_feed_ - kFeedBackoffCycles * speed * dt_);
      guided_feed_backed_off_ = true;
    }
  } else {
    f_in = params_.impedance_push_force_n * v_ + deadBand(force, params_.impedance_dead_band_n);
  }
  const Eigen::Vector3d previous = impedance_.position();
  Eigen::Vector3d next = impedance_.update(f_in);
  const double max_step = params_.impedance_max_speed_mps * dt_;
  if ((next - previous).norm() > max_step) {
    next = previous + (next - previous).normalized() * max_step;
    impedance_.reset(next);  // keep the law's history consistent with what was commanded
  }
  p_cmd_ = impedance_origin_ + next + v_ * guided_feed_;
}

}  // namespace twinsert::compliance
