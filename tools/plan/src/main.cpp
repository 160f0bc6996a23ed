// twinsert-plan [--assembly NAME] [--trials N] [--seed S] [--execute] [--strategy paper|guided]
//               [--threads T] [--json OUT] [--time-budget S] [--no-perpendicular]
// The end-to-end benchmark of the whole assembly job (issue 19), on the server's own path: each
// trial starts an in-process twinsert server on the twin (not paced) and talks to it over TCP as
// a user does: scene.reset (scenario table, the trial's seed: both parts at seeded random stable
// poses), then `plan` (planning only) or, with --execute, `assemble` (plan, execute, compliant
// insertion with assets/compliance/NAME.json) and job.wait until the job ends. Prints one line
// per trial and the summary (success rate with its Wilson 95% interval, failures by stage, times
// per stage and phase, peak force, ground-truth errors); --json writes the summary and every
// trial's record. Exit status: 0 when every trial succeeded, 1 otherwise, 2 for a usage error.
#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "twinsert/compliance/parameters.hpp"
#include "twinsert/core/part_model.hpp"
#include "twinsert/tools/assembly_benchmark.hpp"

using namespace twinsert;

namespace {

constexpr int kMaxTrials = 100000;
constexpr int kMaxThreads = 64;

int usage(const std::string& why) {
  std::cerr << "twinsert-plan: " << why << "\n"
            << "usage: twinsert-plan [--assembly NAME] [--trials N] [--seed S] [--execute] [--strategy paper|guided]\n"
            << "                     [--threads T] [--json OUT] [--time-budget S] [--no-perpendicular]\n"
            << "  each trial: scene.reset (table, seed S + k), then plan, or with --execute assemble and job.wait,\n"
            << "  on an in-process server (twin backend); --assembly (manifold), --trials 1-" << kMaxTrials
            << " (1), --seed >= 0 (1),\n"
            << "  --threads 1-" << kMaxThreads << " (1), --strategy needs --execute (default: the server's, paper),\n"
            << "  --time-budget 0.01-600 s (the plan's options.time_budget_s)\n";
  return 2;
}

// The whole of `text` as an integer in [min, max], or nullopt.
std::optional<std::int64_t> parseInteger(std::string_view text, std::int64_t min, std::int64_t max) {
  std::int64_t v = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (text.empty() || ec != std::errc() || end != text.data() + text.size() || v < min || v > max) return std::nullopt;
  return v;
}

std::optional<std::uint64_t> parseSeed(std::string_view text) {
  std::uint64_t v = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (text.empty() || ec != std::errc() || end != text.data() + text.size()) return std::nullopt;
  return v;
}

std::optional<double> parseNumber(const std::string& text, double min, double max) {
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || end != text.c_str() + text.size() || !std::isfinite(v) || v < min || v > max) return std::nullopt;
  return v;
}

void printTrial(std::ostream& out, const tools::TrialRecord& r, bool execute) {
  out << std::fixed << std::setprecision(3) << "seed " << r.seed << ": " << (r.success ? "ok" : "FAILED");
  if (!r.success) out << " in " << r.failure_stage << ": " << r.failure_reason;
  if (r.planning_stats.is_object())
    out << "; planning " << r.planning_stats.value("total_time_s", 0.0) << " s ("
        << r.planning_stats.value("motions_planned", 0) << " motions, " << r.planning_stats.value("rebuilds", 0)
        << " rebuilds)";
  if (!r.mating_arm.empty())
    out << ", est. execution " << r.estimated_duration_s << " s, " << r.handovers << " handovers, mating arm "
        << r.mating_arm;
  out << "\n";
  if (!r.success && r.failure_message != r.failure_reason) out << "    " << r.failure_message << "\n";
  if (!execute) return;
  if (!r.executed_stages.empty() || r.reached_insertion) {
    out << "    executed " << r.executed_s << " s simulated:";
    for (const auto& st : r.executed_stages) out << " " << st.name << " " << st.time_s << ";";
    out << "\n";
  }
  if (r.insertion_ran) {
    out << "    insertion " << r.insertion_s << " s (linear " << r.linear_s << ", spiral " << r.spiral_s
        << ", impedance " << r.impedance_s << "), peak " << r.peak_force_n << " N";
    if (r.preassembly_error)
      out << "; at pre-assembly lateral " << r.preassembly_error->lateral_m * 1e3 << " mm, axial "
          << r.preassembly_error->axial_m * 1e3 << " mm, angle " << r.preassembly_error->angle_rad * 180.0 / M_PI
          << " deg";
    if (r.final_error)
      out << "; final short " << r.final_error->axial_m * 1e3 << " mm, lateral " << r.final_error->lateral_m * 1e3
          << " mm";
    out << "\n";
  }
  out << "    wall " << r.wall_time_s << " s\n";
}

}  // namespace

int main(int argc, char** argv) {
  tools::BenchmarkOptions options;
  std::string json_out;
  tools::Json plan_options = tools::Json::object();
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    if (flag == "--help" || flag == "-h") {
      usage("the end-to-end benchmark of the assembly job through the server");
      return 0;
    }
    if (flag == "--execute") {
      options.execute = true;
      continue;
    }
    if (flag == "--no-perpendicular") {
      plan_options["perpendicular_handover"] = "off";
      continue;
    }
    if (flag != "--assembly" && flag != "--trials" && flag != "--seed" && flag != "--threads" && flag != "--json" &&
        flag != "--strategy" && flag != "--time-budget")
      return usage("unknown argument '" + flag + "'");
    if (i + 1 >= argc) return usage(flag + " needs a value");
    const std::string value = argv[++i];
    if (flag == "--assembly") {
      options.assembly = value;
    } else if (flag == "--trials") {
      const auto v = parseInteger(value, 1, kMaxTrials);
      if (!v) return usage("--trials takes an integer in [1, " + std::to_string(kMaxTrials) + "], got '" + value + "'");
      options.trials = static_cast<int>(*v);
    } else if (flag == "--threads") {
      const auto v = parseInteger(value, 1, kMaxThreads);
      if (!v)
        return usage("--threads takes an integer in [1, " + std::to_string(kMaxThreads) + "], got '" + value + "'");
      options.threads = static_cast<int>(*v);
    } else if (flag == "--seed") {
      const auto v = parseSeed(value);
      if (!v) return usage("--seed takes a non-negative integer, got '" + value + "'");
      options.seed = *v;
    } else if (flag == "--json") {
      if (value.empty()) return usage("--json needs a file name");
      json_out = value;
    } else if (flag == "--strategy") {
      try {
        compliance::parseStrategy(value);
      } catch (const std::invalid_argument& e) {
        return usage(std::string("--strategy: ") + e.what());
      }
      options.strategy = value;
    } else {  // --time-budget
      const auto v = parseNumber(value, 0.01, 600.0);
      if (!v) return usage("--time-budget takes seconds in [0.01, 600], got '" + value + "'");
      plan_options["time_budget_s"] = *v;
    }
  }
  const std::string parts_dir = std::string(TWINSERT_ASSETS_DIR) + "/parts";
  const std::vector<std::string> known = core::listAssemblies(parts_dir);
  if (std::find(known.begin(), known.end(), options.assembly) == known.end()) {
    std::string names;
    for (const auto& n : known) names.append(names.empty() ? "" : ", ").append(n);
    return usage("--assembly: unknown assembly '" + options.assembly + "' (known: " + names + ")");
  }
  if (!options.strategy.empty() && !options.execute)
    return usage("--strategy applies to the insertion: it needs --execute");
  if (!plan_options.empty()) options.extra_params["options"] = plan_options;
  // Trials overrun by their own limits at worst; a file that cannot be written should fail first.
  std::ofstream json_file;
  if (!json_out.empty()) {
    json_file.open(json_out);
    if (!json_file) return usage("--json: cannot write '" + json_out + "'");
  }

  std::vector<tools::TrialRecord> records;
  try {
    records = tools::runBenchmark(options, &std::cerr);
  } catch (const std::exception& e) {
    std::cerr << "twinsert-plan: " << e.what() << "\n";
    return 1;
  }
  for (const auto& r : records) printTrial(std::cout, r, options.execute);
  const tools::BenchmarkSummary summary = tools::summarize(options, records);
  tools::printSummary(std::cout, summary);
  if (json_file.is_open()) {
    json_file << tools::benchmarkToJson(options, summary, records).dump(1) << "\n";
    if (!json_file) {
      std::cerr << "twinsert-plan: writing " << json_out << " failed\n";
      return 1;
    }
  }
  return summary.successes == summary.trials ? 0 : 1;
}
