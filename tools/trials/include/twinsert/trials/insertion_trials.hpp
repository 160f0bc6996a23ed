// Seeded insertion trials on the twin: each trial puts the mating part in the hand at the
// pre-assembly pose over an assembly part whose true pose carries a sampled error, runs the
// compliant insertion controller through the Cell interface, and checks the outcome against the
// twin's ground truth. Statistics follow the trial benchmark (success with a Wilson 95%
// interval, time per phase, peak force and torque, failure reasons).
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "twinsert/compliance/insertion.hpp"
#include "twinsert/core/cell.hpp"
#include "twinsert/twin/insertion_scene.hpp"
#include "twinsert/twin/twin_cell.hpp"

namespace twinsert::trials {

using twin::InsertionTask;
using twin::squarePegTask;
using twin::taskFromAssembly;

// Sampled per trial (the trial benchmark).
struct TrialErrorModel {
  double hole_position_sigma_m = 0.001;                            // per axis in the plane normal to v
  double hole_position_max_m = 0.003;                              // truncation radius
  Eigen::Vector2d hole_position_bias_m = Eigen::Vector2d::Zero();  // added to every sample (a systematic offset)
  double hole_yaw_max_rad = 2.0 * M_PI / 180.0;                    // uniform ±
  double hole_tilt_max_rad = 1.0 * M_PI / 180.0;                   // uniform ±, about a random axis in the plane
  double grasp_offset_max_m = 0.001;  // uniform ± along the TCP x (pad width) and z (approach)
  double friction_min = 0.3, friction_max = 0.8;
  bool sensor_noise = true;
  // The wider model of a real cell (all 0 in the standard model, so its draws stay as they were):
  // the arm base's calibration error, uniform ± per base axis (the twin's physics uses the true
  // base, the controller's kinematics the calibrated one), and the part turned in the open hand.
  double base_position_max_m = 0.0;
  double base_rotation_max_rad = 0.0;
  double grasp_turn_approach_max_rad = 0.0;  // uniform ±, about the TCP's approach axis (z)
  double grasp_turn_closing_max_rad = 0.0;   // uniform ±, about its closing axis (y)
};

// The standard model above, and the widened one: base ±1 mm and ±0.2° per axis, the grasp turned
// ±2° about the approach axis (issue 20).
TrialErrorModel standardErrorModel();
TrialErrorModel widenedErrorModel();

// The model under its command-line names (mm, deg), and sensor_noise: a report says what it drew from.
nlohmann::json errorModelToJson(const TrialErrorModel& model);

struct TrialSample {
  twin::SceneErrors scene;
  double friction = 0.5;
  core::Pose base_error = core::Pose::Identity();  // true base = calibrated base × this (base frame)
};

TrialSample sampleTrial(const TrialErrorModel& model, std::uint64_t seed);

// Sets one field of the error model by its command-line name (hole_sigma_mm, hole_max_mm,
// yaw_max_deg, tilt_max_deg, grasp_offset_max_mm, friction_min, friction_max,
// base_position_max_mm, base_rotation_max_deg, grasp_turn_approach_max_deg,
// grasp_turn_closing_max_deg). Throws
// std::invalid_argument naming the field for an unknown name, a non-number or a value out of range.
void setTrialError(TrialErrorModel& model, const std::string& name, const std::string& value);

struct TrialOutcome {
  std::uint64_t seed = 0;
  TrialSample sample;
  // Ground truth when the insertion starts: the mating part's origin off the hole's axis, and its
  // rotation from the assembled orientation (every error together, as the controller meets it).
  double start_lateral_error_m = 0.0;
  double start_rotation_error_rad = 0.0;
  compliance::InsertionResult controller;   // what the controller believed
  bool inserted_true = false;               // what the twin's ground truth says
  bool success = false;                     // both
  double true_depth_short_m = 0.0;          // how far from fully assembled (ground truth)
  double true_lateral_error_m = 0.0;        // of the part's origin (the strict figure's measure)
  double true_fit_excess_m = 0.0;           // deepest peg wall point outside its hole (negative: inside)
  double held_fit_excess_m = 0.0;           // the same while still held, before the release
  std::string worst_fit;                    // the fit it belongs to
  double final_penetration_m = 0.0;         // deepest mating/assembly penetration at the truth check
  bool inserted_strict = false;             // the old criterion: part origin within success_tolerance.lateral
  bool inside_but_for_penetration = false;  // beyond the fit only by the twin's wall penetration (ambiguous)
  double max_penetration_m = 0.0;
  long grasp_slip_events = 0;                  // twin ground truth: overloads that made the part slip in the hand
  std::string failure;                         // empty on success
  std::vector<compliance::TraceSample> trace;  // kept only when asked for
};

struct TrialOptions {
  compliance::InsertionParameters params;
  TrialErrorModel errors;
  twin::TwinConfig twin;  // seed and friction are set per trial
  // Simulated time a trial may run; ≤ 0: the controller's phase timeouts plus 15 s (its retract).
  double time_limit_s = 0.0;
  bool keep_trace = false;
  // After a successful insertion the gripper opens (as the cell does before it retracts) and the
  // ground truth is taken once the part has settled in its fit; false: taken while still held,
  // with the hand's last push on the walls.
  bool release_before_check = true;
};

TrialOutcome runTrial(const core::CellDescription& cell, const InsertionTask& task, const TrialOptions& options,
                      std::uint64_t seed);

struct Summary {
  int trials = 0, successes = 0;
  double success_rate = 0.0, wilson_low = 0.0, wilson_high = 0.0;
  struct Stat {
    double median = 0.0, p90 = 0.0;
  };
  Stat linear_s, spiral_s, impedance_s, total_s;
  double peak_force_max_n = 0.0, peak_force_median_n = 0.0;
  double peak_torque_max_nm = 0.0;
  double max_penetration_m = 0.0;
  std::map<std::string, int> failures;
  int successes_strict = 0;  // controller success and the strict (old) truth criterion
  int ambiguous = 0;         // controller success, in the fit but for the twin's wall penetration
  double final_penetration_max_m = 0.0;
};

// Wilson score interval at 95% (z = 1.96).
void wilsonInterval(int successes, int trials, double& low, double& high);
Summary summarize(const std::vector<TrialOutcome>& outcomes);

// Runs trials seed, seed+1, ... on `threads` worker threads (each trial has its own twin, so the
// results do not depend on the thread count).
std::vector<TrialOutcome> runTrials(const core::CellDescription& cell, const InsertionTask& task,
                                    const TrialOptions& options, int trials, std::uint64_t seed, int threads);

std::string summaryToJson(const std::string& task, const std::string& strategy, const Summary& s,
                          const std::vector<TrialOutcome>& outcomes);

}  // namespace twinsert::trials
