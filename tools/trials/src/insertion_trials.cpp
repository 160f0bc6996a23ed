#include "twinsert/trials/insertion_trials.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <limits>
#include <nlohmann/json.hpp>
#include <random>
#include <stdexcept>
#include <thread>

namespace twinsert::trials {

using core::Pose;

namespace {

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<size_t>(std::floor(pos));
  const auto hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (pos - static_cast<double>(lo)) * (v[hi] - v[lo]);
}

}  // namespace

TrialSample sampleTrial(const TrialErrorModel& m, std::uint64_t seed) {
  // Each trial draws from its own generator, so a trial's errors depend on its seed alone.
  std::mt19937_64 rng(seed * 0x9E3779B97F4A7C15ull + 0x632BE59BD9B4E019ull);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  TrialSample s;
  twin::SceneErrors& e = s.scene;
  do {
    e.hole_offset_m = Eigen::Vector2d(normal(rng), normal(rng)) * m.hole_position_sigma_m;
  } while (e.hole_offset_m.norm() > m.hole_position_max_m);
  e.hole_offset_m += m.hole_position_bias_m;
  e.hole_yaw_rad = unit(rng) * m.hole_yaw_max_rad;
  const double tilt_axis = M_PI * unit(rng);
  const double tilt = unit(rng) * m.hole_tilt_max_rad;
  e.hole_tilt_rad = Eigen::Vector2d(std::cos(tilt_axis), std::sin(tilt_axis)) * tilt;
  e.grasp_offset_m = Eigen::Vector2d(unit(rng), unit(rng)) * m.grasp_offset_max_m;
  s.friction = m.friction_min + 0.5 * (unit(rng) + 1.0) * (m.friction_max - m.friction_min);
  // Drawn after the standard model's errors, so that those stay the same for a seed.
  const Eigen::Vector3d dp(unit(rng), unit(rng), unit(rng));
  const Eigen::Vector3d dr(unit(rng), unit(rng), unit(rng));
  s.base_error.translation() = dp * m.base_position_max_m;
  const Eigen::Vector3d r = dr * m.base_rotation_max_rad;
  if (r.norm() > 0.0) s.base_error.linear() = Eigen::AngleAxisd(r.norm(), r.normalized()).toRotationMatrix();
  e.grasp_turn_approach_rad = unit(rng) * m.grasp_turn_approach_max_rad;
  e.grasp_turn_closing_rad = unit(rng) * m.grasp_turn_closing_max_rad;
  return s;
}

TrialErrorModel standardErrorModel() { return {}; }

TrialErrorModel widenedErrorModel() {
  TrialErrorModel m;
  m.base_position_max_m = 0.001;
  m.base_rotation_max_rad = 0.2 * M_PI / 180.0;
  m.grasp_turn_approach_max_rad = 2.0 * M_PI / 180.0;
  return m;
}

namespace {

// The error model's fields under their command-line names: one table for setting them by name,
// listing them, and reporting them.
struct ErrorField {
  const char* name;
  double TrialErrorModel::*member;
  double si_per_unit;  // the member's SI value of one unit of the name (mm, degree, or 1)
  double max;          // in the name's unit; infinity: no bound above
};

const std::vector<ErrorField>& errorFields() {
  using M = TrialErrorModel;
  const double mm = 1e-3, deg = M_PI / 180.0, none = std::numeric_limits<double>::infinity();
  static const std::vector<ErrorField> fields = {
      {"hole_sigma_mm", &M::hole_position_sigma_m, mm, none},
      {"hole_max_mm", &M::hole_position_max_m, mm, none},
      {"yaw_max_deg", &M::hole_yaw_max_rad, deg, 45.0},
      {"tilt_max_deg", &M::hole_tilt_max_rad, deg, 45.0},
      {"grasp_offset_max_mm", &M::grasp_offset_max_m, mm, none},
      {"friction_min", &M::friction_min, 1.0, 2.0},
      {"friction_max", &M::friction_max, 1.0, 2.0},
      {"base_position_max_mm", &M::base_position_max_m, mm, 10.0},
      {"base_rotation_max_deg", &M::base_rotation_max_rad, deg, 5.0},
      {"grasp_turn_approach_max_deg", &M::grasp_turn_approach_max_rad, deg, 15.0},
      {"grasp_turn_closing_max_deg", &M::grasp_turn_closing_max_rad, deg, 15.0},
  };
  return fields;
}

}  // namespace

nlohmann::json errorModelToJson(const TrialErrorModel& m) {
  nlohmann::json j = {{"hole_bias_mm", {m.hole_position_bias_m.x() * 1e3, m.hole_position_bias_m.y() * 1e3}},
                      {"sensor_noise", m.sensor_noise}};
  for (const ErrorField& f : errorFields()) j[f.name] = m.*(f.member) / f.si_per_unit;
  return j;
}

void setTrialError(TrialErrorModel& m, const std::string& name, const std::string& value) {
  double v = 0.0;
  try {
    size_t used = 0;
    v = std::stod(value, &used);
    if (used != value.size()) throw std::invalid_argument("trailing characters");
  } catch (const std::exception&) {
    throw std::invalid_argument(name + ": '" + value + "' is not a number");
  }
  if (!std::isfinite(v) || v < 0.0) throw std::invalid_argument(name + ": must be finite and >= 0, got " + value);
  const auto& fields = errorFields();
  const auto f = std::find_if(fields.begin(), fields.end(), [&](const ErrorField& x) { return name == x.name; });
  if (f == fields.end()) {
    std::string known;
    for (const ErrorField& x : fields) known += (known.empty() ? "" : ", ") + std::string(x.name);
    throw std::invalid_argument("unknown error name '" + name + "' (known: " + known + ")");
  }
  if (name == "hole_max_mm" && v <= 0.0)
    throw std::invalid_argument(name + ": must be > 0 (the truncation radius), got " + value);
  if (v > f->max) {
    char bound[32];
    std::snprintf(bound, sizeof bound, "%g", f->max);
    throw std::invalid_argument(name + ": at most " + bound + ", got " + value);
  }
  m.*(f->member) = v * f->si_per_unit;
}

TrialOutcome runTrial(const core::CellDescription& cell_desc, const InsertionTask& task, const TrialOptions& options,
                      std::uint64_t seed) {
  TrialOutcome out;
  out.seed = seed;
  out.sample = sampleTrial(options.errors, seed);
  const TrialSample& s = out.sample;

  twin::TwinConfig cfg = options.twin;
  cfg.seed = seed;
  cfg.part_friction = s.friction;
  cfg.errors.base_error_by_arm[task.arm] = s.base_error;
  if (!options.errors.sensor_noise) {
    cfg.ft_sensor.force_noise_sigma_n = 0.0;
    cfg.ft_sensor.torque_noise_sigma_nm = 0.0;
  }
  twin::TwinCell twin(cell_desc, cfg);
  const twin::InsertionScene scene = twin::setUpInsertionScene(twin, task, s.scene);
  const int arm = scene.arm;
  const core::ArmDescription& desc = cell_desc.arm(task.arm);
  if (!scene.grasped) {
    out.failure = "grasp_failed";
    return out;
  }
  {
    // What the insertion is handed (ground truth): the mating part against its assembled pose.
    const core::Pose T_rel = twin.truePartPose(scene.assembly_body).inverse() * twin.truePartPose(scene.mating_body);
    out.start_lateral_error_m = twin::evaluateInsertion(task, T_rel).lateral_error_m;
    out.start_rotation_error_rad =
        Eigen::AngleAxisd(T_rel.linear().transpose() * task.T_assembly_mating_assembled.linear()).angle();
  }
  twin.resetMaxPenetration();

  compliance::InsertionGoal goal;
  goal.insertion_direction_world = task.insertionDirectionWorld();
  goal.approach_distance_m = task.approachDistance();
  goal.insertion_depth_m = task.insertion_depth_m;
  goal.depth_tolerance_m = task.depth_tolerance_m;
  const Pose T_tcp_sensor = desc.T_flange_tcp.inverse() * desc.T_flange_sensor;
  compliance::InsertionController controller(desc.kinematics(), T_tcp_sensor, options.params, goal,
                                             twin.controlPeriod());
  controller.start(twin.read(arm));
  const compliance::InsertionParameters& ip = options.params;
  const double time_limit_s = options.time_limit_s > 0.0
                                  ? options.time_limit_s
                                  : ip.linear_timeout_s + ip.spiral_timeout_s + ip.impedance_timeout_s + 15.0;
  const int max_cycles = static_cast<int>(time_limit_s / twin.controlPeriod());
  for (int i = 0; i < max_cycles && !controller.finished(); ++i) {
    const core::ArmCommand cmd = controller.step(twin.read(arm));
    const core::WriteResult r = twin.write(arm, cmd);
    if (!r.ok()) {
      out.failure = "command_rejected: " + r.message;
      break;
    }
    twin.waitForNextCycle();
  }
  for (int i = 0; i < static_cast<int>(0.1 / twin.controlPeriod()); ++i) twin.waitForNextCycle();
  out.held_fit_excess_m = twin::insertionTruth(twin, task, scene).fit_excess_m;
  if (options.release_before_check && controller.result().success) {
    // Let go, as the cell does once the part is in: what stays in the fit without the hand's push
    // is the assembly. The hand holds still while the jaw opens 2 mm past the part.
    core::driveGripper(twin, arm, {std::min(task.grasp_width_m + 0.004, desc.jaw_max_width), 0.05, 20.0}, 1.0);
    for (int i = 0; i < static_cast<int>(0.2 / twin.controlPeriod()); ++i) twin.waitForNextCycle();
  }

  out.controller = controller.result();
  if (options.keep_trace) out.trace = controller.trace();
  out.max_penetration_m = twin.maxPenetrationSinceReset();
  out.grasp_slip_events = twin.graspSlipEvents(arm);
  const twin::InsertionTruth truth = twin::insertionTruth(twin, task, scene);
  out.true_depth_short_m = truth.depth_short_m;
  out.true_lateral_error_m = truth.lateral_error_m;
  out.true_fit_excess_m = truth.fit_excess_m;
  out.worst_fit = truth.worst_fit;
  out.final_penetration_m = truth.contact_penetration_m;
  out.inserted_strict = truth.inserted_strict;
  out.inside_but_for_penetration = truth.inside_but_for_penetration;
  out.inserted_true = truth.inserted;
  out.success = out.failure.empty() && out.controller.success && out.inserted_true;
  if (out.failure.empty() && !out.success) {
    if (!controller.finished())
      out.failure = "time_limit";
    else if (!out.controller.success)
      out.failure = compliance::abortReasonName(out.controller.reason);
    else if (!truth.depth_ok)
      out.failure = "short_in_truth";  // the controller believed it was in; the part is not at full depth
    else if (truth.inside_but_for_penetration)
      // At full depth, beyond the fit by no more than the twin's wall penetration at that moment:
      // a rigid wall would have held the part inside the fit. Ambiguous; counted as a failure.
      out.failure = "beyond_fit_by_penetration";
    else
      out.failure = "beyond_fit_in_truth";
  }
  return out;
}

void wilsonInterval(int successes, int trials, double& low, double& high) {
  if (trials <= 0) {
    low = 0.0;
    high = 1.0;
    return;
  }
  const double z = 1.96, n = trials, p = successes / n;
  const double denom = 1.0 + z * z / n;
  const double centre = (p + z * z / (2.0 * n)) / denom;
  const double half = z * std::sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n)) / denom;
  low = std::max(0.0, centre - half);
  high = std::min(1.0, centre + half);
}

Summary summarize(const std::vector<TrialOutcome>& outcomes) {
  Summary s;
  s.trials = static_cast<int>(outcomes.size());
  std::vector<double> lin, spi, imp, tot, peak;
  for (const TrialOutcome& o : outcomes) {
    if (o.success) {
      ++s.successes;
      lin.push_back(o.controller.phase_time_s[0]);
      spi.push_back(o.controller.phase_time_s[1]);
      imp.push_back(o.controller.phase_time_s[2]);
      tot.push_back(o.controller.total_time_s);
    } else {
      ++s.failures[o.failure.substr(0, o.failure.find(':'))];
    }
    if (o.failure.empty() && o.controller.success && o.inserted_strict) ++s.successes_strict;
    if (o.failure == "beyond_fit_by_penetration") ++s.ambiguous;
    s.final_penetration_max_m = std::max(s.final_penetration_max_m, o.final_penetration_m);
    peak.push_back(o.controller.peak_force_n);
    s.peak_force_max_n = std::max(s.peak_force_max_n, o.controller.peak_force_n);
    s.peak_torque_max_nm = std::max(s.peak_torque_max_nm, o.controller.peak_torque_nm);
    s.max_penetration_m = std::max(s.max_penetration_m, o.max_penetration_m);
  }
  s.success_rate = s.trials > 0 ? static_cast<double>(s.successes) / s.trials : 0.0;
  wilsonInterval(s.successes, s.trials, s.wilson_low, s.wilson_high);
  auto stat = [&](const std::vector<double>& v) { return Summary::Stat{quantile(v, 0.5), quantile(v, 0.9)}; };
  s.linear_s = stat(lin);
  s.spiral_s = stat(spi);
  s.impedance_s = stat(imp);
  s.total_s = stat(tot);
  s.peak_force_median_n = quantile(peak, 0.5);
  return s;
}

std::vector<TrialOutcome> runTrials(const core::CellDescription& cell, const InsertionTask& task,
                                    const TrialOptions& options, int trials, std::uint64_t seed, int threads) {
  std::vector<TrialOutcome> outcomes(static_cast<size_t>(std::max(0, trials)));
  std::atomic<int> next{0};
  std::exception_ptr error;
  std::mutex error_mutex;
  auto worker = [&] {
    for (int i = next++; i < trials; i = next++) {
      try {
        outcomes[static_cast<size_t>(i)] = runTrial(cell, task, options, seed + static_cast<std::uint64_t>(i));
      } catch (...) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (!error) error = std::current_exception();
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < std::max(1, threads); ++t) pool.emplace_back(worker);
  for (auto& th : pool) th.join();
  if (error) std::rethrow_exception(error);
  return outcomes;
}

std::string summaryToJson(const std::string& task, const std::string& strategy, const Summary& s,
                          const std::vector<TrialOutcome>& outcomes) {
  using nlohmann::json;
  auto stat = [](const Summary::Stat& st) { return json{{"median", st.median}, {"p90", st.p90}}; };
  json trials = json::array();
  for (const TrialOutcome& o : outcomes) {
    trials.push_back(
        {{"seed", o.seed},
         {"success", o.success},
         {"failure", o.failure},
         {"hole_offset_mm", {o.sample.scene.hole_offset_m.x() * 1e3, o.sample.scene.hole_offset_m.y() * 1e3}},
         {"hole_yaw_deg", o.sample.scene.hole_yaw_rad * 180.0 / M_PI},
         {"hole_tilt_deg",
          {o.sample.scene.hole_tilt_rad.x() * 180.0 / M_PI, o.sample.scene.hole_tilt_rad.y() * 180.0 / M_PI}},
         {"grasp_offset_mm", {o.sample.scene.grasp_offset_m.x() * 1e3, o.sample.scene.grasp_offset_m.y() * 1e3}},
         {"friction", o.sample.friction},
         {"base_error",
          {{"position_mm",
            {o.sample.base_error.translation().x() * 1e3, o.sample.base_error.translation().y() * 1e3,
             o.sample.base_error.translation().z() * 1e3}},
           {"rotation_deg", Eigen::AngleAxisd(o.sample.base_error.linear()).angle() * 180.0 / M_PI}}},
         {"start_lateral_error_mm", o.start_lateral_error_m * 1e3},
         {"start_rotation_error_deg", o.start_rotation_error_rad * 180.0 / M_PI},
         {"grasp_turn_deg",
          {o.sample.scene.grasp_turn_approach_rad * 180.0 / M_PI,
           o.sample.scene.grasp_turn_closing_rad * 180.0 / M_PI}},
         {"time_s",
          {{"linear", o.controller.phase_time_s[0]},
           {"spiral", o.controller.phase_time_s[1]},
           {"impedance", o.controller.phase_time_s[2]},
           {"total", o.controller.total_time_s}}},
         {"peak_force_n", o.controller.peak_force_n},
         {"peak_torque_nm", o.controller.peak_torque_nm},
         {"true_depth_short_mm", o.true_depth_short_m * 1e3},
         {"true_lateral_error_mm", o.true_lateral_error_m * 1e3},
         {"true_fit_excess_mm", o.true_fit_excess_m * 1e3},
         {"held_fit_excess_mm", o.held_fit_excess_m * 1e3},
         {"yaw_turned_deg", o.controller.final_yaw_rad * 180.0 / M_PI},
         {"worst_fit", o.worst_fit},
         {"final_penetration_mm", o.final_penetration_m * 1e3},
         {"inserted_strict", o.inserted_strict},
         {"inside_but_for_penetration", o.inside_but_for_penetration},
         {"max_penetration_mm", o.max_penetration_m * 1e3},
         {"grasp_slip_events", o.grasp_slip_events}});
  }
  return json{{"task", task},
              {"strategy", strategy},
              {"trials", s.trials},
              {"successes", s.successes},
              {"success_rate", s.success_rate},
              {"wilson95", {s.wilson_low, s.wilson_high}},
              {"time_s",
               {{"linear", stat(s.linear_s)},
                {"spiral", stat(s.spiral_s)},
                {"impedance", stat(s.impedance_s)},
                {"total", stat(s.total_s)}}},
              {"peak_force_n", {{"median", s.peak_force_median_n}, {"max", s.peak_force_max_n}}},
              {"peak_torque_nm_max", s.peak_torque_max_nm},
              {"max_penetration_mm", s.max_penetration_m * 1e3},
              {"failures", s.failures},
              {"successes_strict", s.successes_strict},
              {"ambiguous_by_penetration", s.ambiguous},
              {"final_penetration_mm_max", s.final_penetration_max_m * 1e3},
              {"per_trial", trials}}
      .dump(2);
}

}  // namespace twinsert::trials
