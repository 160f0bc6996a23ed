// twinsert-trials --assembly NAME --strategy NAME[,NAME...] --trials N --seed S [--json OUT] [--threads T]
// Runs N seeded insertion trials on the twin per strategy (the same seeds, so the same sampled
// errors, for each) and prints the summaries, a side-by-side comparison, and writes JSON.
#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "twinsert/compliance/parameters.hpp"
#include "twinsert/core/errors.hpp"
#include "twinsert/trials/insertion_trials.hpp"

namespace {

int usage(const std::string& why) {
  std::cerr
      << "twinsert-trials: " << why << "\n"
      << "usage: twinsert-trials --assembly NAME [--strategy paper|guided|paper,guided] [--trials N] [--seed S]\n"
      << "                       [--json OUT] [--threads T] [--cell FILE] [--no-noise] [--no-release] "
         "[--trace-csv FILE]\n"
      << "                       [--params-file FILE | --no-params-file] [--hole-offset-mm X,Y]\n"
      << "                       [--contact-model features|compound]\n"
      << "                       [--param NAME=VALUE ...]   (insertion parameters, e.g. spiral_pitch_m=0.0004)\n"
      << "                       [--error-model standard|widened] [--error NAME=VALUE ...]   (the sampled errors, "
         "e.g.\n"
         "                                                    yaw_max_deg=0, on the named model)\n"
      << "several strategies run on the same seeds and are compared side by side\n"
      << "--params-file defaults to assets/compliance/NAME.json when it exists; --param applies after it\n"
      << "--trace-csv writes the controller trace of the first trial (seed S); with several strategies\n"
      << "            one file each, the strategy's name before the extension\n"
      << "--error names: hole_sigma_mm (1), hole_max_mm (3), yaw_max_deg (2), tilt_max_deg (1),\n"
      << "               grasp_offset_max_mm (1), friction_min (0.3), friction_max (0.8),\n"
      << "               base_position_max_mm (0), base_rotation_max_deg (0), grasp_turn_approach_max_deg (0),\n"
      << "               grasp_turn_closing_max_deg (0); widened: base 1 mm, 0.2 deg; grasp turn 2 deg (approach)\n"
      << "--no-release takes the ground truth with the part still in the hand (default: the gripper\n"
      << "             opens after a successful insertion and the part settles first)\n"
      << "--contact-model: the twin's mating contacts from their compounds of convex pieces (the\n"
      << "                 reference, the default) or from the parts' features (docs/twin.md)\n"
      << "assemblies: square_peg and those under assets/parts\n";
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace twinsert;
  std::map<std::string, std::string> opt{
      {"--strategy", "paper"},
      {"--trials", "20"},
      {"--seed", "1"},
      {"--threads", std::to_string(std::max(1u, std::thread::hardware_concurrency()))},
      {"--cell", std::string(TWINSERT_ASSETS_DIR) + "/cells/dual_ur3.json"}};
  bool noise = true, use_params_file = true, release = true;
  std::vector<std::pair<std::string, std::string>> overrides, error_overrides;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--no-noise") {
      noise = false;
      continue;
    }
    if (a == "--no-release") {
      release = false;
      continue;
    }
    if (a == "--no-params-file") {
      use_params_file = false;
      continue;
    }
    if (a == "--param") {
      const std::string kv = i + 1 < argc ? argv[++i] : "";
      const auto eq = kv.find('=');
      if (eq == std::string::npos || eq == 0) return usage("--param takes NAME=VALUE, got '" + kv + "'");
      overrides.emplace_back(kv.substr(0, eq), kv.substr(eq + 1));
      continue;
    }
    if (a == "--error") {
      const std::string kv = i + 1 < argc ? argv[++i] : "";
      const auto eq = kv.find('=');
      if (eq == std::string::npos || eq == 0) return usage("--error takes NAME=VALUE, got '" + kv + "'");
      error_overrides.emplace_back(kv.substr(0, eq), kv.substr(eq + 1));
      continue;
    }
    if (a == "--help" || a == "-h") {
      usage("runs seeded insertion trials on the twin");
      return 0;
    }
    if (a.rfind("--", 0) != 0 || i + 1 >= argc) return usage("unexpected argument '" + a + "'");
    if (a != "--assembly" && a != "--strategy" && a != "--trials" && a != "--seed" && a != "--json" &&
        a != "--threads" && a != "--cell" && a != "--trace-csv" && a != "--params-file" && a != "--hole-offset-mm" &&
        a != "--contact-model" && a != "--error-model")
      return usage("unknown option '" + a + "'");
    opt[a] = argv[++i];
  }
  if (!opt.count("--assembly")) return usage("--assembly is required");
  // The named model first, then each --error on it, whatever their order on the line.
  trials::TrialErrorModel error_model;
  if (opt.count("--error-model")) {
    if (opt["--error-model"] == "standard") {
      error_model = trials::standardErrorModel();
    } else if (opt["--error-model"] == "widened") {
      error_model = trials::widenedErrorModel();
    } else {
      return usage("--error-model takes standard or widened, not '" + opt["--error-model"] + "'");
    }
  }
  for (const auto& [name, value] : error_overrides) {
    try {
      trials::setTrialError(error_model, name, value);
    } catch (const std::invalid_argument& e) {
      return usage(std::string("--error ") + e.what());
    }
  }
  twin::ContactModel contact_model = twin::TwinConfig{}.contact_model;
  if (opt.count("--contact-model")) {
    if (opt["--contact-model"] == "compound") {
      contact_model = twin::ContactModel::Compound;
    } else if (opt["--contact-model"] == "features") {
      contact_model = twin::ContactModel::Features;
    } else {
      return usage("--contact-model takes features or compound, not '" + opt["--contact-model"] + "'");
    }
  }
  if (error_model.friction_min > error_model.friction_max)
    return usage("--error friction_min (" + std::to_string(error_model.friction_min) + ") exceeds friction_max (" +
                 std::to_string(error_model.friction_max) + ")");
  std::vector<std::string> strategies;
  for (size_t b = 0; b <= opt["--strategy"].size();) {
    const size_t e = std::min(opt["--strategy"].find(',', b), opt["--strategy"].size());
    strategies.push_back(opt["--strategy"].substr(b, e - b));
    b = e + 1;
  }
  for (const auto& st : strategies) {
    try {
      compliance::parseStrategy(st);
    } catch (const std::invalid_argument& e) {
      return usage(std::string("--strategy: ") + e.what());
    }
  }
  int trials = 0, threads = 0;
  unsigned long long seed = 0;
  try {
    trials = std::stoi(opt["--trials"]);
    threads = std::stoi(opt["--threads"]);
    seed = std::stoull(opt["--seed"]);
  } catch (const std::exception&) {
    return usage("--trials, --threads and --seed take non-negative integers");
  }
  if (trials < 1 || threads < 1) return usage("--trials and --threads must be at least 1");
  try {
    const core::CellDescription cell = core::loadCell(opt["--cell"]);
    trials::InsertionTask task;
    const std::string parts_dir = std::string(TWINSERT_ASSETS_DIR) + "/parts";
    if (opt["--assembly"] == "square_peg") {
      task = trials::squarePegTask(cell);
    } else {
      const auto known = core::listAssemblies(parts_dir);
      if (std::find(known.begin(), known.end(), opt["--assembly"]) == known.end()) {
        std::string list = "square_peg";
        for (const auto& k : known) list += ", " + k;
        return usage("unknown assembly '" + opt["--assembly"] + "' (known: " + list + ")");
      }
      task = trials::taskFromAssembly(cell, core::loadAssembly(parts_dir + "/" + opt["--assembly"]));
    }
    std::string params_file;
    if (opt.count("--params-file")) {
      if (!use_params_file) return usage("--params-file and --no-params-file exclude each other");
      params_file = opt["--params-file"];
    } else if (use_params_file) {
      params_file =
          compliance::insertionParameterFileFor(std::string(TWINSERT_ASSETS_DIR) + "/compliance", opt["--assembly"]);
    }
    nlohmann::json report = nlohmann::json::array();
    std::vector<trials::Summary> summaries;
    for (const std::string& strategy : strategies) {
      trials::TrialOptions options;
      options.errors = error_model;
      options.twin.contact_model = contact_model;
      options.release_before_check = release;
      options.errors.sensor_noise = noise;
      if (opt.count("--hole-offset-mm")) {
        // A fixed hole offset (in the plane normal to the insertion axis) instead of the sampled one.
        const std::string& xy = opt["--hole-offset-mm"];
        const auto comma = xy.find(',');
        try {
          if (comma == std::string::npos) throw std::invalid_argument("no comma");
          options.errors.hole_position_sigma_m = 0.0;
          options.errors.hole_position_bias_m =
              Eigen::Vector2d(std::stod(xy.substr(0, comma)), std::stod(xy.substr(comma + 1))) * 1e-3;
        } catch (const std::exception&) {
          return usage("--hole-offset-mm takes X,Y in millimetres, got '" + xy + "'");
        }
      }
      options.params.strategy = compliance::parseStrategy(strategy);
      try {
        if (!params_file.empty()) compliance::applyInsertionParameterFile(options.params, params_file, strategy);
        for (const auto& [name, value] : overrides) {
          try {
            compliance::setInsertionParameter(options.params, name, value);
          } catch (const std::invalid_argument& e) {
            return usage(std::string("--param ") + e.what());
          }
        }
      } catch (const std::invalid_argument& e) {
        std::cerr << "twinsert-trials: " << e.what() << "\n";
        return 2;
      }
      if (options.params.strategy != compliance::parseStrategy(strategy))
        return usage("--param strategy=... conflicts with --strategy " + strategy);
      if (opt.count("--trace-csv")) {
        trials::TrialOptions traced = options;
        traced.keep_trace = true;
        const trials::TrialOutcome first = trials::runTrial(cell, task, traced, seed);
        std::string path = opt["--trace-csv"];
        if (strategies.size() > 1) {
          const auto dot = path.rfind('.');
          const auto slash = path.rfind('/');
          const bool has_ext = dot != std::string::npos && (slash == std::string::npos || dot > slash);
          path = has_ext ? path.substr(0, dot) + "_" + strategy + path.substr(dot) : path + "_" + strategy;
        }
        std::ofstream csv(path);
        if (!csv) throw std::runtime_error("cannot write " + path);
        compliance::writeTraceCsv(first.trace, csv);
      }
      const auto outcomes = trials::runTrials(cell, task, options, trials, seed, threads);
      const trials::Summary s = trials::summarize(outcomes);
      summaries.push_back(s);
      std::printf("%s / %s: %d/%d succeeded (%.1f%%, Wilson 95%% [%.1f, %.1f]%%)\n", task.name.c_str(),
                  strategy.c_str(), s.successes, s.trials, 100 * s.success_rate, 100 * s.wilson_low,
                  100 * s.wilson_high);
      std::printf(
          "  time (s, median / p90): linear %.2f / %.2f, spiral %.2f / %.2f, impedance %.2f / %.2f, total %.2f / "
          "%.2f\n",
          s.linear_s.median, s.linear_s.p90, s.spiral_s.median, s.spiral_s.p90, s.impedance_s.median, s.impedance_s.p90,
          s.total_s.median, s.total_s.p90);
      std::printf("  peak force median %.1f N, max %.1f N; peak torque max %.2f N m; max penetration %.3f mm\n",
                  s.peak_force_median_n, s.peak_force_max_n, s.peak_torque_max_nm, s.max_penetration_m * 1e3);
      std::printf(
          "  strict criterion (part origin within %.3f mm): %d/%d; in the fit but for the twin's wall penetration: %d "
          "(max penetration at the check %.3f mm)\n",
          task.lateral_tolerance_m * 1e3, s.successes_strict, s.trials, s.ambiguous, s.final_penetration_max_m * 1e3);
      for (const auto& [reason, count] : s.failures) std::printf("  failure %s: %d\n", reason.c_str(), count);
      nlohmann::json j = nlohmann::json::parse(trials::summaryToJson(task.name, strategy, s, outcomes));
      nlohmann::json p = nlohmann::json::object();
      for (const auto& n : compliance::numericInsertionParameters()) p[n.name] = options.params.*(n.member);
      for (const auto& c : compliance::choiceInsertionParameters())
        p[c.name] = compliance::choiceInsertionParameter(options.params, c.name);
      j["parameters"] = p;
      j["parameter_file"] = params_file;
      j["error_model"] = trials::errorModelToJson(options.errors);
      j["seeds"] = {seed, seed + static_cast<unsigned long long>(trials) - 1};
      report.push_back(j);
    }
    if (strategies.size() > 1) {
      // Side by side on the same seeds: medians over each strategy's successes, and per seed where
      // both succeeded (the fair comparison: the same sampled errors).
      std::printf("side by side (seeds %llu..%llu):\n", seed, seed + static_cast<unsigned long long>(trials) - 1);
      const auto& base = report[0]["per_trial"];
      for (size_t k = 1; k < strategies.size(); ++k) {
        const auto& other = report[k]["per_trial"];
        std::vector<double> ratio;
        for (size_t i = 0; i < base.size(); ++i) {
          if (base[i]["success"].get<bool>() && other[i]["success"].get<bool>())
            ratio.push_back(base[i]["time_s"]["total"].get<double>() / other[i]["time_s"]["total"].get<double>());
        }
        std::sort(ratio.begin(), ratio.end());
        const double median_ratio = ratio.empty() ? 0.0 : ratio[ratio.size() / 2];
        const double total_ratio =
            summaries[k].total_s.median > 0 ? summaries[0].total_s.median / summaries[k].total_s.median : 0.0;
        std::printf(
            "  %s vs %s: success %d vs %d of %d; total median %.2f vs %.2f s (%.2fx); per-seed speed-up median %.2fx "
            "over %zu seeds both succeeded\n",
            strategies[k].c_str(), strategies[0].c_str(), summaries[k].successes, summaries[0].successes, trials,
            summaries[k].total_s.median, summaries[0].total_s.median, total_ratio, median_ratio, ratio.size());
        report[k]["speedup_vs_" + strategies[0]] = {
            {"total_median", total_ratio}, {"per_seed_median", median_ratio}, {"seeds_both_succeeded", ratio.size()}};
      }
    }
    if (opt.count("--json")) {
      std::ofstream out(opt["--json"]);
      if (!out) throw std::runtime_error("cannot write " + opt["--json"]);
      if (strategies.size() == 1)
        out << report[0].dump(2) << "\n";
      else
        out << nlohmann::json{{"task", task.name}, {"strategies", report}}.dump(2) << "\n";
    }
  } catch (const std::exception& e) {
    std::cerr << "twinsert-trials: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
