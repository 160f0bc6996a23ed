#include "twinsert/compliance/insertion.hpp"

#include "insertion_phase.hpp"
#include "retract.hpp"
#include "search.hpp"
#include "yaw_command.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>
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

Recipe strategyRecipe(Strategy s) {
  if (s == Strategy::Guided) return {ApproachKind::Guarded, SearchKind::GuidedSpiral, InsertionKind::GuidedSeating};
  return {ApproachKind::Linear, SearchKind::PaperSpiral, InsertionKind::Impedance};
}

Recipe resolvedRecipe(const InsertionParameters& params) {
  const Recipe own = strategyRecipe(params.strategy);
  const Recipe& set = params.recipe;
  return {set.approach == ApproachKind::Auto ? own.approach : set.approach,
          set.search == SearchKind::Auto ? own.search : set.search,
          set.insertion == InsertionKind::Auto ? own.insertion : set.insertion};
}

const char* approachKindName(ApproachKind k) {
  switch (k) {
    case ApproachKind::Auto:
      return "auto";
    case ApproachKind::Linear:
      return "linear";
    case ApproachKind::Guarded:
      return "guarded";
  }
  return "unknown";
}

const char* searchKindName(SearchKind k) {
  switch (k) {
    case SearchKind::Auto:
      return "auto";
    case SearchKind::PaperSpiral:
      return "paper_spiral";
    case SearchKind::GuidedSpiral:
      return "guided_spiral";
    case SearchKind::Hop:
      return "hop";
  }
  return "unknown";
}

const char* insertionKindName(InsertionKind k) {
  switch (k) {
    case InsertionKind::Auto:
      return "auto";
    case InsertionKind::Impedance:
      return "impedance";
    case InsertionKind::GuidedSeating:
      return "guided_seating";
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

}  // namespace

InsertionController::InsertionController(const core::ArmKinematics& kinematics, const core::Pose& T_tcp_sensor,
                                         const InsertionParameters& params, const InsertionGoal& goal,
                                         double control_period_s)
    : kinematics_(kinematics),
      R_tcp_sensor_(T_tcp_sensor.linear()),
      p_tcp_sensor_(T_tcp_sensor.translation()),
      params_(params),
      recipe_(resolvedRecipe(params)),
      goal_(goal),
      v_(goal.insertion_direction_world.normalized()),
      dt_(control_period_s),
      yaw_(std::make_unique<detail::YawCommand>()) {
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
  // Each piece's own parameters.
  if (recipe_.approach == ApproachKind::Guarded)
    requirePositive(params.fast_approach_speed_mps, "fast_approach_speed_mps");
  if (recipe_.search == SearchKind::GuidedSpiral || recipe_.search == SearchKind::Hop) {
    requirePositive(params.guided_pitch_m, "guided_pitch_m");
    requirePositive(params.guided_search_speed_mps, "guided_search_speed_mps");
  }
  if (recipe_.search == SearchKind::Hop && !(params.hop_lift_m > 0.0))
    throw std::invalid_argument("insertion parameter hop_lift_m must be positive for the hop search");
  if (recipe_.insertion == InsertionKind::GuidedSeating)
    requirePositive(params.guided_insert_speed_mps, "guided_insert_speed_mps");
  if (!(goal.insertion_depth_m > 0.0) || !(goal.approach_distance_m >= 0.0) || !(goal.depth_tolerance_m > 0.0))
    throw std::invalid_argument("insertion goal needs depth > 0, approach distance >= 0 and tolerance > 0");
}

InsertionController::~InsertionController() = default;

const SpiralPath* InsertionController::spiral() const { return search_ ? search_->spiral() : nullptr; }

long InsertionController::spiralIndex() const { return search_ ? search_->spiralIndex() : 0; }

void InsertionController::start(const core::ArmState& s) {
  t0_ = s.time_s;
  p_start_ = s.T_world_tcp.translation();
  R_start_ = s.T_world_tcp.linear();
  *yaw_ = detail::YawCommand{};
  p_cmd_ = p_start_;
  contact_travel_ = goal_.approach_distance_m;
  surface_ = detail::SurfaceReference::Measured;
  search_.reset();
  insertion_.reset();
  ease_.reset();
  retract_.reset();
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
  insertion_ = detail::makeInsertion(recipe_.insertion, v_, dt_, params_, goal_, surface_, p_cmd_, t, depth);
}

void InsertionController::abort(AbortReason reason, const std::string& message, double t) {
  result_.reason = reason;
  result_.message = message;
  // A fault or an IK failure leaves no safe motion to command; everything else backs out first.
  const bool can_retract =
      reason != AbortReason::RobotFault && reason != AbortReason::IkFailure && reason != AbortReason::StopRequested;
  if (can_retract) retract_ = std::make_unique<detail::Retract>(v_, p_start_, dt_, params_, p_cmd_, t);
  enter(can_retract ? Phase::Retract : (reason == AbortReason::StopRequested ? Phase::Stopped : Phase::Failed), t);
}

core::ArmCommand InsertionController::commandTo(const Eigen::Vector3d& p_world, const core::ArmState& s) {
  core::Pose T = core::Pose::Identity();
  const double yaw = yaw_->angle();
  T.linear() = yaw == 0.0 ? R_start_ : Eigen::Matrix3d(Eigen::AngleAxisd(yaw, v_) * R_start_);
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

  if (phase_ == Phase::SpiralSearch) search_->trackHeight(t, depth);
  // Not on lateral wall contact: a wall off the axis twists the tool whatever its yaw.
  if (phase_ == Phase::Impedance || (phase_ == Phase::SpiralSearch && (search_->dipped() || yaw_->slewing()))) {
    // The moment about the TCP: the sensor sits a hand's length up the tool, where a lateral
    // force alone reads as a large moment (about axes normal to the tool, not about v for an
    // axial grasp; the transfer keeps it right for any grasp).
    const Eigen::Vector3d p_world_sensor = s.T_world_tcp * p_tcp_sensor_;
    yaw_->step(torque + (p_world_sensor - p).cross(force), v_, params_, dt_);
    result_.final_yaw_rad = yaw_->angle();
  }

  switch (phase_) {
    case Phase::LinearSearch:
      stepLinear(s, t, depth, axial_force);
      break;
    case Phase::SpiralSearch:
      stepSearch(t, p, depth, axial_force, force);
      break;
    case Phase::Impedance:
      if (ease_) {
        if (ease_->step(t, axial_force, p_cmd_)) enter(Phase::Succeeded, t);
      } else {
        stepImpedance(t, depth, axial_force, force);
      }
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

void InsertionController::stepRetract(double t, const Eigen::Vector3d& p, const Eigen::Vector3d& force) {
  switch (retract_->step(t, p, force, p_cmd_)) {
    case detail::Retract::Outcome::Moving:
      return;
    case detail::Retract::Outcome::Back:
      enter(Phase::Failed, t);
      return;
    case detail::Retract::Outcome::TimedOut: {
      char why[160];
      std::snprintf(why, sizeof why, "; then the retract did not get back out within %.1f s (arm stopped)",
                    retract_->boundS());
      result_.message += why;
      result_.reason = AbortReason::RetractTimeout;
      enter(Phase::Failed, t);
      return;
    }
  }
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
      surface_ = detail::SurfaceReference::AssumedInHole;
      enterImpedance(t, depth);
      return;
    }
    startSearch(t);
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
  // Guarded approach: past the nominal surface by more than its tolerance without contact, the part is
  // already in the hole: straight to the insertion, whose speed does not wait for the bottom.
  if (guarded() && travel(p) - goal_.approach_distance_m > params_.surface_tolerance_m) {
    contact_travel_ = goal_.approach_distance_m;
    surface_ = detail::SurfaceReference::AssumedFree;
    p_cmd_ = p;
    enterImpedance(t, depth);
    return;
  }
  double speed = params_.approach_speed_mps;
  // Guarded approach: fast through the free space the plan vouches for, slow over the last part so that the
  // contact is met at the same speed as the paper's (the same force overshoot). The measured pose
  // decides, since the servo lags the command by a few cycles at speed.
  if (guarded() && travel(p) < goal_.approach_distance_m - params_.approach_slowdown_m) {
    const double remaining = goal_.approach_distance_m - params_.approach_slowdown_m - travel(p_cmd_);
    speed = std::clamp(remaining / dt_, params_.approach_speed_mps, params_.fast_approach_speed_mps);
  }
  p_cmd_ += v_ * (speed * dt_);
}

void InsertionController::startSearch(double t) {
  search_ = detail::makeSearch(recipe_.search, {v_, p_start_, p_cmd_, dt_}, params_, *yaw_, t);
  recordSearch();
  enter(Phase::SpiralSearch, t);
}

void InsertionController::recordSearch() {
  result_.search_passes = search_->passes();
  result_.search_backoffs = search_->backoffs();
}

void InsertionController::stepSearch(double t, const Eigen::Vector3d& p, double depth, double axial_force,
                                     const Eigen::Vector3d& force) {
  const detail::SearchStep r = search_->step({t, p, depth, axial_force, force}, p_cmd_);
  recordSearch();
  switch (r.kind) {
    case detail::SearchStep::Kind::Searching:
      return;
    case detail::SearchStep::Kind::Found:
      result_.spiral_radius_at_find_m = r.radius_m;
      enterImpedance(t, depth);
      return;
    case detail::SearchStep::Kind::HoleNotFound:
      abort(AbortReason::HoleNotFound, r.message, t);
      return;
    case detail::SearchStep::Kind::TimedOut:
      abort(AbortReason::PhaseTimeout, r.message, t);
      return;
  }
}

void InsertionController::reachedDepth(double t) {
  if (params_.ease_time_s > 0.0)
    ease_ = std::make_unique<detail::Ease>(v_, dt_, params_, t);
  else
    enter(Phase::Succeeded, t);
}

// Held without progress well short of the depth the plan expects, after a search that only looked
// like a find (the part dipped into a chamfer and stopped on the hole's edge): back to the search
// where it left off, rather than pushing until the timeout. Only near the surface (within
// seat_tolerance_m, a chamfer's reach): deeper, the part is in and has met a step of the
// counterpart, which the impedance law has to push through.
bool InsertionController::falseFind(double t, double depth) const {
  if (search_ == nullptr) return false;
  const std::optional<double> held_s = search_->falseFindHoldS();
  if (!held_s) return false;
  return t - insertion_->stalledSince() >= *held_s &&
         depth < std::min(params_.seat_tolerance_m, goal_.insertion_depth_m - params_.seat_tolerance_m) &&
         search_->resumes() < search_->maxResumes();
}

bool InsertionController::resumeSearch(double t) {
  if (!search_->resume(t, p_cmd_)) return false;
  enter(Phase::SpiralSearch, t);
  return true;
}

void InsertionController::stepImpedance(double t, double depth, double axial_force, const Eigen::Vector3d& force) {
  const detail::InsertionCycle c{t, depth, axial_force, force};
  switch (const detail::InsertionCheck end = insertion_->check(c); end.kind) {
    case detail::InsertionCheck::Kind::Reached:
      reachedDepth(t);
      return;
    case detail::InsertionCheck::Kind::Overtravel:
      abort(AbortReason::NoContact, end.message, t);
      return;
    case detail::InsertionCheck::Kind::Inserting:
      break;
  }
  if (falseFind(t, depth) && resumeSearch(t)) return;
  if (insertion_->timedOut(t)) {
    abort(AbortReason::Jammed, "impedance phase timed out short of full depth", t);
    return;
  }
  insertion_->command(c, p_cmd_);
}

}  // namespace twinsert::compliance
