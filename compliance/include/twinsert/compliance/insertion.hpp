// Compliant insertion on the Cell interface: linear search to contact, spiral search for the hole,
// impedance control to full depth (the paper's strategy), with force/torque limits, phase timeouts
// and a retract on every abort. The controller sees only what a real robot gives it (TCP pose from
// the robot's kinematics, wrist wrench, gripper state) — never the twin's ground truth.
#pragma once

#include <array>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "twinsert/compliance/search_math.hpp"
#include "twinsert/compliance/trace.hpp"
#include "twinsert/core/cell_interface.hpp"
#include "twinsert/core/ur_kinematics.hpp"

namespace twinsert::compliance {

enum class Strategy {
  Paper,   // linear search, spiral at a fixed angular step, impedance
  Guided,  // fast guarded approach, wrench-guided spiral at a constant path speed, fast seating
};

// "paper", "guided".
const char* strategyName(Strategy s);

struct InsertionParameters {
  Strategy strategy = Strategy::Paper;
  // Linear search along v (FACTS §2: 0.02 m/s, 10 N; the paper's threshold 7 N).
  double approach_speed_mps = 0.01;
  double contact_force_n = 8.0;          // threshold on the axial contact force, above sensor noise
  double approach_overtravel_m = 0.004;  // beyond full depth without contact: no part there
  // Contact this far beyond the expected surface means the peg is already in the hole: no search.
  double surface_tolerance_m = 0.002;
  // Spiral search in the plane normal to v, orientation held.
  double spiral_start_radius_m = 0.0003;
  double spiral_pitch_m = 0.0006;  // radial growth per turn (≤ the capture width)
  double spiral_delta_theta_rad = 12.5 * M_PI / 180.0;
  double spiral_step_time_s = 0.024;  // time per spiral point (the paper's robot: ~0.1 s)
  // Cap on the path speed between spiral points: a point takes at least its chord length / this
  // (the fixed step time alone makes the path speed grow with the radius, 27 mm/s at 3 mm, which
  // is where the lateral force spikes come from). The points stay the paper's Rodrigues points.
  // ≤ 0: no cap (the step time alone).
  double spiral_max_path_speed_mps = 0.0;
  // Edge hold: a lateral force beyond spiral_edge_ratio × the axial force (more than friction can
  // give) means the part rests on the hole's edge or chamfer; the spiral then crawls at a fifth of
  // its pace and the lateral admittance follows the force beyond that bound, so the chamfer
  // centres the part instead of the spiral dragging it out. ≤ 0: off (the paper's spiral).
  double spiral_edge_ratio = 0.0;
  // Dip: the part sinks spiral_dip_depth_m below the search's running height (a low-pass of the
  // measured depth while not dipped): it is in a chamfer or on the opening's edge, short of the
  // hole_found_drop_m that ends the search. With spiral_dip_hold_s > 0 the spiral reference waits
  // there up to that long and the lateral admittance follows the whole lateral force beyond its
  // dead band, so the chamfer centres the part instead of the spiral carrying it past (0: off,
  // the paper's spiral). The dip also engages the yaw compliance.
  double spiral_dip_depth_m = 0.00015;
  double spiral_dip_hold_s = 0.0;
  // Wedge back-off: a force beyond spiral_backoff_force_n while searching (below the force limit)
  // lifts the part spiral_backoff_m along -v at once, so a rim caught in the opening is freed
  // rather than loaded to the limit; the preload then brings it back down (0: off).
  double spiral_backoff_force_n = 0.0;
  double spiral_backoff_m = 0.0005;
  double spiral_max_radius_m = 0.004;
  double spiral_push_force_n = 8.0;             // axial preload held by admittance while searching
  double spiral_admittance_mps_per_n = 0.0004;  // axial velocity per newton of preload error
  // Lateral compliance while searching: the spiral moves a reference and the peg follows it
  // through an admittance on the lateral force (beyond a dead-band), so a chamfer or a hole edge
  // guides the peg instead of loading the grasp.
  double spiral_lateral_admittance_mps_per_n = 0.0005;
  double spiral_lateral_dead_band_n = 2.0;
  // The admittance's lateral speed cap, both strategies (0: none): in a chamfer or bore the
  // contact is stiff enough that an uncapped step overshoots and the offset oscillates.
  double spiral_lateral_max_speed_mps = 0.0;
  // The paper's criterion: the hole is found when the contact force falls below a threshold. A dip
  // in force pauses the spiral where it is; the hole counts as found once the peg has also sunk by
  // hole_found_drop_m (so a noise dip cannot end the search), and the spiral resumes if the force
  // comes back first.
  double spiral_release_force_n = 3.0;
  double hole_found_drop_m = 0.0005;
  // Sunk this far below the contact height the part is in its hole whatever the force says: the
  // walls of many tight pegs carry the preload as friction, so the force never falls (0: off).
  double hole_found_depth_m = 0.0;
  // False find: an insertion held without progress for spiral_resume_time_s more than
  // seat_tolerance_m short of the nominal depth (the part dipped somewhere and stopped on an edge)
  // goes back to the spiral where it left off, at most 5 times (the guided strategy's
  // guided_resume_time_s, for the paper's spiral; 0: off, the paper).
  double spiral_resume_time_s = 0.0;
  // Impedance phase. FACTS §2 lists m 10, c 50, k 100 from the authors' scripts; read in SI units
  // those give a free speed of F/(c + k dt) = 0.24 m/s at 12 N, so the defaults keep the law and
  // retune the gains: 6 mm/s at 12 N, and a light virtual mass so contact does not overshoot.
  ImpedanceLaw impedance_law = ImpedanceLaw::Paper;
  double impedance_mass = 0.5;
  double impedance_damping = 2000.0;
  double impedance_stiffness = 100.0;
  double impedance_push_force_n = 12.0;  // desired axial push
  double impedance_dead_band_n = 3.0;
  double impedance_max_speed_mps = 0.03;
  // Seated: the peg has stopped against the bottom (axial force held near the push, no progress
  // for seat_time_s) at a measured depth within seat_tolerance_m of the nominal one. The measured
  // depth counts from the first contact, which a chamfer can put up to its height early.
  double seat_tolerance_m = 0.002;
  double seat_time_s = 0.2;
  // Ease before the release, beyond the paper: once in, the push eases to ease_push_force_n for
  // ease_time_s before the insertion reports success, so the hand lets go of a part resting on
  // its stop rather than of one pressed in by the full push (at high friction the push holds the
  // part tilted against two walls of its bore, and friction keeps it there after the release).
  // Only the axial push changes: a lateral or tilt give with no dead band chattered against the
  // walls in trials. 0: success the moment the depth is reached (the paper).
  double ease_time_s = 0.0;
  double ease_push_force_n = 0.5;
  // Yaw compliance, beyond the paper (whose search and insertion hold the orientation): in the
  // search and insertion phases the tool turns about v by yaw_admittance_radps_per_nm per N·m of
  // the measured torque about v at the TCP beyond yaw_dead_band_nm, at most yaw_max_rad from the
  // start orientation. A wide or multi-pin part turned against its hole is twisted by the chamfers
  // and walls; turning with that twist aligns it (the fit of a 12 mm wide plug with 0.1 mm
  // clearance admits about 1° of yaw, the trial errors reach 2°). 0: orientation held (the paper).
  // In the search the turn waits for a dip (below): sliding over a face, friction twists the tool
  // too, and integrating that drifts the yaw away.
  double yaw_admittance_radps_per_nm = 0.0;
  double yaw_dead_band_nm = 0.01;
  double yaw_max_rad = 0.06;
  // Yaw search: a search that reaches its maximum radius starts again from its centre with the
  // tool turned about v to the next angle of 0, +step, -step, +2 step, ... up to ±spiral_yaw_search_rad
  // (a part with pegs far apart only dips into its chamfers within about a degree of the hole's
  // yaw). 0: one pass at the start orientation (the paper).
  double spiral_yaw_search_rad = 0.0;
  double spiral_yaw_step_rad = 0.023;
  // Safety.
  double force_limit_n = 40.0;
  double torque_limit_nm = 6.0;
  double linear_timeout_s = 10.0;
  double spiral_timeout_s = 30.0;
  double impedance_timeout_s = 10.0;
  double retract_speed_mps = 0.02;
  // While backing out along the axis the reference also gives way to the lateral force beyond
  // 2 N (m/s per N, capped at a quarter of retract_speed_mps): a part wedged against a wall is
  // not pulled out along it under load. 0 = straight out only.
  double retract_lateral_admittance_mps_per_n = 0.0;

  // Strategy::Guided only (the paper's strategy ignores these). See docs/compliance.md.
  // Approach: fast until approach_slowdown_m before the nominal surface, then approach_speed_mps.
  double fast_approach_speed_mps = 0.04;
  double approach_slowdown_m = 0.0015;
  // Search: a spiral of pitch guided_pitch_m followed at a constant path speed (the paper's fixed
  // angular step makes the path speed grow with the radius: 27 mm/s at 3 mm). The reference slows
  // to a fifth while the lateral contact force is above guided_stall_force_n and above
  // guided_edge_ratio × the axial force — more than friction can give, so the part has caught the
  // hole's edge and the wall pushes it towards the hole — and the lateral admittance follows the
  // part of the force beyond that friction bound.
  double guided_pitch_m = 0.0005;
  double guided_search_speed_mps = 0.012;
  double guided_stall_force_n = 3.0;
  double guided_edge_ratio = 0.9;  // lateral / axial force beyond which the contact is an edge (≥ μ)
  double guided_lateral_admittance_mps_per_n = 0.002;
  // Insertion: the paper's impedance law (its gains) plus a feed-forward along v that brings the
  // speed up to guided_insert_speed_mps while the part slides freely (axial resistance below
  // impedance_dead_band_n) and is short of guided_slow_zone_m before the nominal full depth (an
  // obstacle on the way takes back the servo lag once); the lateral
  // force beyond guided_lateral_dead_band_n is complied with (a light band keeps the part off the
  // walls); seated after guided_seat_time_s without progress.
  double guided_insert_speed_mps = 0.03;
  double guided_slow_zone_m = 0.002;
  double guided_lateral_dead_band_n = 0.5;
  double guided_seat_time_s = 0.1;
  // A find that stalls for guided_resume_time_s more than seat_tolerance_m short of the nominal
  // depth was false (the part dipped into a chamfer and stopped on the edge): the search resumes
  // where it left off (at most 5 times).
  double guided_resume_time_s = 0.3;
  // Hop search (guided only; 0: off, the search slides): instead of dragging the part over the
  // face under the preload, the search lifts it hop_lift_m, moves it guided_pitch_m along the
  // spiral in the air, and lowers it (at twice approach_speed_mps to 0.3 mm above the face, then
  // at approach_speed_mps) until the contact force is back. The lift is at twice the speed too. A
  // contact hop_found_drop_m or more below the face's running contact depth is a find (the
  // part has dropped into a chamfer or over its counterpart), and so is sinking past
  // hole_found_drop_m without contact. At high friction the slide's drag (μ up to 0.8 × the
  // preload, more on an edge) makes it crawl or wedge; a hop drags nothing.
  double hop_lift_m = 0.0;
  double hop_found_drop_m = 0.00015;
  // After a false find the hop search first lands again on the same spot with the tool turned by
  // ±hop_yaw_probe_rad, then ±2 × that, from the yaw it had there (a D-sub's sleeve drops over its
  // boss before its pins line up with their bores; 0: on along the spiral at once).
  double hop_yaw_probe_rad = 0.0;
};

// What the plan says about the insertion, in the world frame. No ground truth: these are the
// nominal values the search corrects.
struct InsertionGoal {
  Eigen::Vector3d insertion_direction_world = -Eigen::Vector3d::UnitZ();  // v, unit
  double approach_distance_m = 0.0;  // from the start (pre-assembly) pose to the entry surface, along v
  double insertion_depth_m = 0.0;    // from the entry surface to fully inserted
  double depth_tolerance_m = 0.0005;
};

enum class AbortReason {
  None,
  ForceLimit,      // |F| beyond force_limit_n
  TorqueLimit,     // |M| beyond torque_limit_nm
  NoContact,       // linear search travelled past the expected surface without touching anything
  HoleNotFound,    // spiral reached its maximum radius
  PhaseTimeout,    // a phase ran past its timeout
  Jammed,          // impedance phase timed out short of full depth
  IkFailure,       // no inverse-kinematics solution near the current configuration
  RobotFault,      // the backend left the running state (protective stop, ...)
  StopRequested,   // requestStop() was called
  RetractTimeout,  // after another abort, the retract did not get back out within its bound
};

const char* abortReasonName(AbortReason r);

struct InsertionResult {
  bool finished = false;
  bool success = false;
  AbortReason reason = AbortReason::None;
  std::string message;
  double total_time_s = 0.0;
  std::array<double, 3> phase_time_s{};  // linear, spiral, impedance
  double retract_time_s = 0.0;
  double peak_force_n = 0.0;
  double peak_torque_nm = 0.0;
  double final_depth_m = 0.0;  // measured depth past the entry surface
  double final_yaw_rad = 0.0;  // commanded turn about v from the start orientation (yaw compliance)
  double spiral_radius_at_find_m = 0.0;
  int search_passes = 0;    // spiral passes run (more than one: the yaw search turned the tool)
  int search_backoffs = 0;  // lifts off a wedge during the search
};

class InsertionController {
 public:
  // `T_tcp_sensor`: the FT300 frame in the TCP frame (from the arm's URDF), to turn the wrench into
  // the world frame. Throws std::invalid_argument for inconsistent parameters.
  InsertionController(const core::ArmKinematics& kinematics, const core::Pose& T_tcp_sensor,
                      const InsertionParameters& params, const InsertionGoal& goal, double control_period_s);

  // Latches the start pose from the current state and enters the linear search.
  void start(const core::ArmState& state);
  // One control cycle: the command to write this cycle. After a finish it holds still.
  core::ArmCommand step(const core::ArmState& state);
  // Honoured at the next step(): the arm is stopped in that cycle and the insertion ends Stopped.
  void requestStop() { stop_requested_ = true; }

  Phase phase() const { return phase_; }
  bool finished() const { return phase_ == Phase::Succeeded || phase_ == Phase::Failed || phase_ == Phase::Stopped; }
  const InsertionResult& result() const { return result_; }
  const std::vector<TraceSample>& trace() const { return trace_; }
  // Spiral centre and path, exposed for tests of the Rodrigues law.
  const SpiralPath* spiral() const { return spiral_.get(); }
  long spiralIndex() const { return spiral_index_; }

 private:
  void enter(Phase p, double t);
  // Enters the impedance phase from the commanded pose, with the seat detector started at `depth`.
  void enterImpedance(double t, double depth);
  void abort(AbortReason reason, const std::string& message, double t);
  core::ArmCommand commandTo(const Eigen::Vector3d& p_world, const core::ArmState& state);
  double travel(const Eigen::Vector3d& p) const { return (p - p_start_).dot(v_); }
  double retract_bound_s_ = 0.0;  // s from the abort; set when a retract begins
  void stepLinear(const core::ArmState& s, double t, double depth, double axial_force);
  void stepSpiral(double t, double depth, double axial_force, const Eigen::Vector3d& force);
  void stepGuidedSearch(double t, const Eigen::Vector3d& p, double depth, double axial_force,
                        const Eigen::Vector3d& force);
  void stepImpedance(double t, double depth, double axial_force, const Eigen::Vector3d& force);
  // Straight back out along the axis, then across to the start; bounded by retract_bound_s_.
  void stepRetract(double t, const Eigen::Vector3d& p, const Eigen::Vector3d& force);
  // The sliding search's running height and its dips (dipped_, dip_since_).
  void trackSearchHeight(double t, double depth);
  // The insertion stalled near the surface after a find that was not one (see the source).
  bool falseFind(double t, double depth) const;
  // Back to the search where it left off; false when the spiral cannot take over without a jump.
  bool resumeSearch(double t);
  // In: ease the push first when ease_time_s > 0, else succeed now.
  void reachedDepth(double t);
  void stepEase(double t, double axial_force);
  bool guided() const { return params_.strategy == Strategy::Guided; }
  bool hopping() const { return guided() && params_.hop_lift_m > 0.0; }
  // One cycle of the hop search (after the found, radius and timeout checks).
  void stepHop(double t, const Eigen::Vector3d& p, double depth, double axial_force);
  void startYawProbe();                 // the next yaw probe at the current find, or back to the spiral
  Eigen::Vector3d guidedPoint() const;  // the guided spiral's point at (guided_theta_, guided_radius_)
  enum class HopStage { Lift, Move, Descend };
  HopStage hop_stage_ = HopStage::Lift;
  double hop_face_axial_ = 0.0;    // axial command offset of the last face contact
  double hop_face_depth_ = 0.0;    // running measured depth of the face contacts
  double hop_moved_ = 0.0;         // path length moved in this hop
  int hop_probe_ = 0;              // yaw probes done at the current find (0: none pending)
  double hop_probe_yaw_ = 0.0;     // the yaw at the find the probes turn from
  double hop_pass_yaw_ = 0.0;      // the pass's angle, restored after the probes
  bool hop_probing_ = false;       // this hop lands on the same spot, turned
  bool hop_turn_pending_ = false;  // a turn to hop_turn_target_ starts once in the air
  double hop_turn_target_ = 0.0;
  double hop_search_t0_ = 0.0;  // when the hop search began (its timeout spans the returns)

  // Turns the commanded orientation with the torque about v (yaw compliance); no-op when off.
  void complyYaw(const Eigen::Vector3d& torque_world_at_tcp);

  core::ArmKinematics kinematics_;
  Eigen::Matrix3d R_tcp_sensor_;
  Eigen::Vector3d p_tcp_sensor_;
  InsertionParameters params_;
  InsertionGoal goal_;
  Eigen::Vector3d v_;
  double dt_ = 0.008;

  Phase phase_ = Phase::Idle;
  bool stop_requested_ = false;
  double t0_ = 0.0, phase_t0_ = 0.0;
  Eigen::Vector3d p_start_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d R_start_ = Eigen::Matrix3d::Identity();
  double yaw_cmd_ = 0.0;          // commanded turn about v from R_start_
  double ease_since_ = -1.0;      // when the push began to ease; < 0: not easing
  double yaw_slew_target_ = 0.0;  // the yaw search's next angle, approached at kYawSlewRadPerS
  bool yaw_slewing_ = false;
  // Between yaw-search passes the command glides back to the spiral's start at kPassReturnSpeed.
  bool pass_transition_ = false;
  bool backed_off_ = false;  // lifted off a wedge; rearmed once the force has fallen
  void clampLateralOffset(const Eigen::Vector3d& reference);
  // The search's lateral admittance: offset += gain × force × dt, at most spiral_lateral_max_speed_mps.
  void followLateralForce(double gain_mps_per_n, const Eigen::Vector3d& force_beyond_band);
  void backOffIfWedged(double force_norm);
  Eigen::Vector3d transition_point_ = Eigen::Vector3d::Zero();
  // Moves transition_point_ towards `target` at kPassReturnSpeed; true once there.
  bool glideTowards(const Eigen::Vector3d& target);
  // One cycle of the glide to the next pass's start point (ends the transition once there and
  // turned), with the search's axial preload held.
  void glideStep(const Eigen::Vector3d& pass_start, double axial_force);
  std::string passesText() const;  // " (N passes)" for the hole-not-found message
  // The search's end: the force gone and the part sunk, or (hole_found_depth_m) sunk deep enough.
  bool holeFound(double depth, double axial_force) const;
  bool dipHold(double t) const;  // the search waits in a dip (spiral_dip_hold_s)
  // The search's axial admittance: keeps spiral_push_force_n, within its travel bounds.
  void holdPreload(double axial_force);
  // Starts the next yaw-search pass; false when the angles are used up.
  bool nextYawPass();
  Eigen::Vector3d p_cmd_ = Eigen::Vector3d::Zero();
  double contact_travel_ = 0.0;  // travel along v at the surface: measured at contact, else nominal
  // Where contact_travel_ comes from: a contact at the surface, or the nominal surface when the
  // part was found already in the hole (no contact before it: AssumedFree; contact below the
  // surface: AssumedInHole).
  enum class SurfaceReference { Measured, AssumedFree, AssumedInHole };
  SurfaceReference surface_ = SurfaceReference::Measured;
  std::unique_ptr<SpiralPath> spiral_;
  long spiral_index_ = 0;
  double spiral_clock_ = 0.0;
  double spiral_axial_ = 0.0;   // admittance-held axial offset during the spiral
  double spiral_height_ = 0.0;  // running depth of the search while not dipped (NaN: not yet measured)
  double dip_since_ = -1.0;     // when the current dip began; < 0: not in a dip
  bool dipped_ = false;
  // Guided search: the spiral's angle and radius, advanced at a constant path speed.
  double guided_theta_ = 0.0, guided_radius_ = 0.0;
  double guided_feed_ = 0.0;  // guided insertion: feed-forward travel along v since the phase began
  bool guided_feed_backed_off_ = false;
  int guided_resumes_ = 0;  // returns from the insertion to the search (false finds), both strategies
  Eigen::Vector3d search_centre_ = Eigen::Vector3d::Zero(), guided_u_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d spiral_lateral_ = Eigen::Vector3d::Zero();  // admittance offset in the plane
  double seat_depth_ = 0.0, seat_since_ = 0.0;
  ImpedanceFilter impedance_;
  Eigen::Vector3d impedance_origin_ = Eigen::Vector3d::Zero();
  InsertionResult result_;
  std::vector<TraceSample> trace_;
};

}  // namespace twinsert::compliance
