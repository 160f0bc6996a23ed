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

// The pieces an insertion is made of (docs/compliance.md, "Strategies as recipes"). A strategy is
// a named recipe of one of each; Auto takes the strategy's own, and a parameter file or override
// may name another, so pieces combine without code.
enum class ApproachKind {
  Auto,
  Linear,   // the paper's linear search at approach_speed_mps
  Guarded,  // fast to approach_slowdown_m short of the surface, then at the paper's speed; a part
            // past the surface by surface_tolerance_m without contact is in, straight to the insertion
};
enum class SearchKind {
  Auto,
  PaperSpiral,   // the paper's Rodrigues spiral at a fixed angular step
  GuidedSpiral,  // an Archimedean spiral at a constant path speed, wrench-guided
  Hop,           // lifts hop_lift_m (> 0) and lands again, one pitch along the spiral at a time
};
enum class InsertionKind {
  Auto,
  Impedance,      // the paper's impedance law (impedance_law picks the paper's or the spring to the start)
  GuidedSeating,  // the impedance with a feed-forward at guided_insert_speed_mps and a short seat
};

struct Recipe {
  ApproachKind approach = ApproachKind::Auto;
  SearchKind search = SearchKind::Auto;
  InsertionKind insertion = InsertionKind::Auto;
};

// The strategy's own recipe (paper: linear, paper_spiral, impedance; guided: guarded,
// guided_spiral, guided_seating), with none Auto.
Recipe strategyRecipe(Strategy s);
// "auto", "linear", "guarded"; "auto", "paper_spiral", "guided_spiral", "hop"; "auto",
// "impedance", "guided_seating".
const char* approachKindName(ApproachKind k);
const char* searchKindName(SearchKind k);
const char* insertionKindName(InsertionKind k);

struct InsertionParameters {
  Strategy strategy = Strategy::Paper;
  // The pieces, each Auto (the strategy's) unless set: see resolvedRecipe().
  Recipe recipe;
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
  // False find: after the paper's spiral, an insertion held without progress for
  // spiral_resume_time_s more than seat_tolerance_m short of the nominal depth (the part dipped
  // somewhere and stopped on an edge) goes back to the spiral where it left off, at most 5 times
  // (the guided searches' guided_resume_time_s, for the paper's spiral; 0: off, the paper).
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
  // After the guided spiral or the hop search, a find that stalls for guided_resume_time_s more
  // than seat_tolerance_m short of the nominal depth was false (the part dipped into a chamfer and
  // stopped on the edge): the search resumes where it left off (at most 5 times).
  double guided_resume_time_s = 0.3;
  // Hop search (recipe.search = Hop, which needs hop_lift_m > 0): instead of dragging the part
  // over the face under the preload, the search lifts it hop_lift_m, moves it guided_pitch_m along the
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

// The recipe that runs: each piece as set, the strategy's where it is Auto.
Recipe resolvedRecipe(const InsertionParameters& params);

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

namespace detail {
class Search;
class Insertion;
class Ease;
class Retract;
class YawCommand;
enum class SurfaceReference : int;
}  // namespace detail

// Sequences the insertion's phases and enforces the safety limits around them: the approach to
// contact, one search (detail::Search: the paper's spiral, the guided spiral or the hop search),
// the insertion (the paper's impedance or the guided seating, then the ease), each the recipe's
// piece, and a bounded retract on every abort. The force, torque and phase-time limits and the stop are
// checked here, every cycle, before any phase runs.
class InsertionController {
 public:
  // `T_tcp_sensor`: the FT300 frame in the TCP frame (from the arm's URDF), to turn the wrench into
  // the world frame. Throws std::invalid_argument for inconsistent parameters.
  InsertionController(const core::ArmKinematics& kinematics, const core::Pose& T_tcp_sensor,
                      const InsertionParameters& params, const InsertionGoal& goal, double control_period_s);
  ~InsertionController();
  InsertionController(const InsertionController&) = delete;
  InsertionController& operator=(const InsertionController&) = delete;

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
  // The paper's spiral and its current index, exposed for tests of the Rodrigues law (null and 0
  // before the contact, and for the guided searches).
  const SpiralPath* spiral() const;
  long spiralIndex() const;

 private:
  void enter(Phase p, double t);
  // Enters the strategy's insertion from the commanded pose, at `depth`.
  void enterImpedance(double t, double depth);
  void abort(AbortReason reason, const std::string& message, double t);
  core::ArmCommand commandTo(const Eigen::Vector3d& p_world, const core::ArmState& state);
  double travel(const Eigen::Vector3d& p) const { return (p - p_start_).dot(v_); }
  void stepLinear(const core::ArmState& s, double t, double depth, double axial_force);
  // The contact: makes the strategy's search there and enters it.
  void startSearch(double t);
  void stepSearch(double t, const Eigen::Vector3d& p, double depth, double axial_force, const Eigen::Vector3d& force);
  void stepImpedance(double t, double depth, double axial_force, const Eigen::Vector3d& force);
  // Straight back out along the axis, then across to the start; bounded.
  void stepRetract(double t, const Eigen::Vector3d& p, const Eigen::Vector3d& force);
  // The insertion stalled near the surface after a find that was not one (see the source).
  bool falseFind(double t, double depth) const;
  // Back to the search where it left off; false when the search cannot take over without a jump.
  bool resumeSearch(double t);
  // In: ease the push first when ease_time_s > 0, else succeed now.
  void reachedDepth(double t);
  bool guarded() const { return recipe_.approach == ApproachKind::Guarded; }
  // The search's counters into the result.
  void recordSearch();

  core::ArmKinematics kinematics_;
  Eigen::Matrix3d R_tcp_sensor_;
  Eigen::Vector3d p_tcp_sensor_;
  InsertionParameters params_;
  Recipe recipe_;  // resolved: no piece Auto
  InsertionGoal goal_;
  Eigen::Vector3d v_;
  double dt_ = 0.008;

  Phase phase_ = Phase::Idle;
  bool stop_requested_ = false;
  double t0_ = 0.0, phase_t0_ = 0.0;
  Eigen::Vector3d p_start_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d R_start_ = Eigen::Matrix3d::Identity();
  std::unique_ptr<detail::YawCommand> yaw_;       // the turn about v (yaw compliance, the search's slews)
  std::unique_ptr<detail::Search> search_;        // from the contact on; null before and when none ran
  std::unique_ptr<detail::Insertion> insertion_;  // from the find on
  std::unique_ptr<detail::Ease> ease_;            // once in, when ease_time_s > 0
  std::unique_ptr<detail::Retract> retract_;      // after an abort that can back out
  Eigen::Vector3d p_cmd_ = Eigen::Vector3d::Zero();
  double contact_travel_ = 0.0;         // travel along v at the surface: measured at contact, else nominal
  detail::SurfaceReference surface_{};  // where contact_travel_ comes from
  InsertionResult result_;
  std::vector<TraceSample> trace_;
};

}  // namespace twinsert::compliance
