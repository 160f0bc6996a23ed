// The end-to-end benchmark of the whole assembly job (issue 19) on the server's own path: each
// trial is what a user gets from twinsert-server. An in-process twinsert::server::Server (twin
// backend, not paced, loopback port 0, no journal) and a TCP JSON-lines client connected to it:
// `scene.reset` (scenario table, the trial's seed), then `assemble` and `job.wait` until the job
// ends, or `plan` alone for planning-only trials. The records are distilled from the server's
// answers only, so the benchmark cannot measure a different job from the server's.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <ostream>
#include <string>
#include <string_view>
#include <vector>

#include "twinsert/protocol/jsonrpc.hpp"

namespace twinsert::tools {

using protocol::Json;

struct BenchmarkOptions {
  std::string assembly = "manifold";
  std::string strategy;  // the insertion strategy sent with `assemble`; empty: none sent (the server's default)
  int trials = 1;
  std::uint64_t seed = 1;  // trials use seed, seed + 1, ...
  bool execute = false;    // `assemble` (plan, execute, insert) instead of `plan` alone
  int threads = 1;         // worker threads, each with its own server and client
  // Merged into the `plan` / `assemble` params (e.g. {"options": {"time_budget_s": 5}}); empty:
  // exactly {"assembly": NAME} (+ "strategy").
  Json extra_params = Json::object();
  // Wall time one job may run before the benchmark cancels it and counts it failed (the server's
  // own watchdog, 900 s of simulated time, ends it earlier on the twin in most cases).
  double job_timeout_s = 1800.0;
};

struct StageTime {
  std::string name;
  double time_s = 0.0;
};

// Ground truth (the twin's) of the mating part against a reference pose of it, in the assembly
// part's frame: along the insertion axis (positive: short of the reference), across it, angle.
struct TruthError {
  double axial_m = 0.0;
  double lateral_m = 0.0;
  double angle_rad = 0.0;
};

struct TrialRecord {
  std::uint64_t seed = 0;
  bool success = false;
  // Empty on success; otherwise "scene" (scene.reset failed), "planning" (no plan: infeasible),
  // "execution" (a plan step failed), "insertion" (the compliant phase failed, or the ground truth
  // says the part is not mated), or "server" (any other error or no answer).
  std::string failure_stage;
  std::string failure_reason;   // short and countable: the failure's kind
  std::string failure_message;  // the server's whole message
  std::string job_state;        // the job's final state (empty without a job)

  // Planning: the server's statistics (`planning` of the plan answer) and the plan summary.
  Json planning_stats = nullptr;
  std::string mating_arm;
  int handovers = 0;
  bool perpendicular_handover = false;
  double estimated_duration_s = 0.0;
  std::vector<StageTime> planned_stages;  // estimated_time_s per plan stage

  // Execution on the twin (simulated time).
  bool reached_insertion = false;
  double executed_s = 0.0;
  std::vector<StageTime> executed_stages;

  // Insertion (simulated time).
  bool insertion_ran = false;
  double insertion_s = 0.0;
  double linear_s = 0.0, spiral_s = 0.0, impedance_s = 0.0, retract_s = 0.0;
  double peak_force_n = 0.0, peak_torque_nm = 0.0;
  std::optional<TruthError> preassembly_error;  // at the start of the insertion, against pre-assembly
  std::optional<TruthError> final_error;        // at the end, against assembled (axial: depth short)
  std::optional<bool> mated;                    // the ground truth's verdict at the end

  double wall_time_s = 0.0;  // the trial, scene.reset to the job's end
};

// A message's kind, for counting: the server's prefix ("no plan for NAME: "), a plan step's
// description ("step 7 (kind, arm, "label"): "), an attempt's label ("with the left arm ...: ")
// and parentheses dropped, only the first of several "; "-separated reasons kept, numbers
// replaced by '#'.
std::string failureKind(std::string_view message);

// One trial's record from the server's answers: `scene_response` (scene.reset), `plan_response`
// (the whole JSON-RPC response to `plan` or `assemble`; null when not sent) and `job_record` (the
// job's final record as job.wait answered it; null without a job). Pure: no I/O.
TrialRecord trialFromAnswers(std::uint64_t seed, const Json& scene_response, const Json& plan_response,
                             const Json& job_record);

struct QuantileStat {
  int count = 0;
  double median = 0.0, p90 = 0.0, max = 0.0;
};

struct BenchmarkSummary {
  std::string assembly, strategy;
  bool execute = false;
  int trials = 0, successes = 0;
  double success_rate = 0.0, wilson_low = 0.0, wilson_high = 0.0;
  std::map<std::string, std::map<std::string, int>> failures;  // stage -> kind -> count
  std::map<std::string, QuantileStat> planned_stage_s;         // stage name -> over the trials that planned it
  std::map<std::string, QuantileStat> executed_stage_s;        // over the trials that executed it
  QuantileStat planning_s, executed_s, insertion_s, linear_s, spiral_s, impedance_s;
  QuantileStat peak_force_n;
  QuantileStat preassembly_lateral_m, preassembly_axial_abs_m, preassembly_angle_rad;
  QuantileStat final_depth_short_m, final_lateral_m;
  QuantileStat wall_s;
};

BenchmarkSummary summarize(const BenchmarkOptions& options, const std::vector<TrialRecord>& records);

// Runs options.trials trials on options.threads workers (seeds taken from a shared counter) and
// returns the records ordered by seed. Throws std::runtime_error when a server cannot start.
// `progress`, when given, gets one line per finished trial (in the order they finish).
std::vector<TrialRecord> runBenchmark(const BenchmarkOptions& options, std::ostream* progress = nullptr);

Json toJson(const TrialRecord& record);
// {"summary": ..., "trials": [...]}: the summary and one record per trial, ordered by seed.
Json benchmarkToJson(const BenchmarkOptions& options, const BenchmarkSummary& summary,
                     const std::vector<TrialRecord>& records);
void printSummary(std::ostream& out, const BenchmarkSummary& summary);

}  // namespace twinsert::tools
