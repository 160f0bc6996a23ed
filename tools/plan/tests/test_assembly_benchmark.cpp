// The end-to-end benchmark on the server's path: the failure classification on crafted server
// answers, one whole manifold job and a planning failure through in-process servers, planning-only
// trials that do not depend on the thread count, and the command line's refusals.
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <array>
#include <cmath>
#include <cstdio>
#include <memory>
#include <set>
#include <string>

#include "twinsert/tools/assembly_benchmark.hpp"

namespace twinsert::tools {
namespace {

TEST(FailureKind, KeepsTheKindWithoutNumbersLabelsOrDetails) {
  EXPECT_EQ(failureKind("no plan for rj45: with the left arm holding the mating part and goal turn 0: no IK-feasible "
                        "collision-free grasp of rj45_assembly at its goal pose (of 12 arm-grasp pairs, 12 "
                        "unreachable); with the right arm holding the mating part: time budget spent"),
            "no IK-feasible collision-free grasp of rj45_assembly at its goal pose");
  EXPECT_EQ(failureKind("step 12 (gripper_close, left arm, \"close: on the plate\"): the gripper closed to 3.25 mm "
                        "without stopping on the part (expected contact at 20.1 mm)"),
            "the gripper closed to # mm without stopping on the part");
  EXPECT_EQ(failureKind("time budget of 20.000000 s spent planning manifold_mating"),
            "time budget of # s spent planning manifold_mating");
}

const Json kScene = Json{{"jsonrpc", "2.0"}, {"id", 1}, {"result", {{"seed", 4}, {"scenario", "table"}}}};

Json assembleAnswer() {
  return Json{{"jsonrpc", "2.0"},
              {"id", 2},
              {"result",
               {{"id", "job-1"},
                {"state", "queued"},
                {"success", true},
                {"planning", {{"total_time_s", 0.2}, {"motions_planned", 9}}},
                {"plan",
                 {{"mating_arm", "left"},
                  {"handovers", 2},
                  {"perpendicular_handover", true},
                  {"estimated_duration_s", 25.0},
                  {"stages", {{{"name", "mating: pick-up"}, {"estimated_time_s", 3.5}, {"steps", 4}}}}}}}}};
}

TEST(TrialFromAnswers, PlanningFailureIsStagePlanning) {
  const Json error{
      {"jsonrpc", "2.0"},
      {"id", 2},
      {"error",
       {{"code", -32002},
        {"message", "no plan for rj45: no IK-feasible collision-free grasp of rj45_assembly at its initial pose (9)"},
        {"data", {{"kind", "infeasible"}, {"planning", {{"total_time_s", 1.2}}}}}}}};
  const TrialRecord r = trialFromAnswers(7003, kScene, error, nullptr);
  EXPECT_FALSE(r.success);
  EXPECT_EQ(r.failure_stage, "planning");
  EXPECT_EQ(r.failure_reason, "no IK-feasible collision-free grasp of rj45_assembly at its initial pose");
  EXPECT_NE(r.failure_message.find("no plan for rj45"), std::string::npos);
  EXPECT_DOUBLE_EQ(r.planning_stats.value("total_time_s", 0.0), 1.2);
}

TEST(TrialFromAnswers, SceneAndServerErrorsAreTheirOwnStages) {
  const Json infeasible{{"error", {{"message", "table scene: no reachable pose"}, {"data", {{"kind", "infeasible"}}}}}};
  EXPECT_EQ(trialFromAnswers(1, infeasible, nullptr, nullptr).failure_stage, "scene");
  const Json busy{{"error", {{"message", "the job queue is full"}, {"data", {{"kind", "busy"}}}}}};
  const TrialRecord r = trialFromAnswers(1, kScene, busy, nullptr);
  EXPECT_EQ(r.failure_stage, "server");
  EXPECT_EQ(r.failure_reason, "busy");
}

TEST(TrialFromAnswers, ExecutionFailureNamesTheStepKind) {
  const Json job{{"state", "failed"},
                 {"message", "step 5 (gripper_close, right arm, \"close\"): the gripper closed to 2 mm ..."},
                 {"result",
                  {{"success", false},
                   {"reason", "execution_failed"},
                   {"execution",
                    {{"success", false},
                     {"reached_insertion", false},
                     {"duration_s", 7.5},
                     {"failed_step", 5},
                     {"failed_step_kind", "gripper_close"},
                     {"message",
                      "step 5 (gripper_close, right arm, \"close\"): the gripper closed to 2 mm without "
                      "stopping on the part (expected contact at 20 mm)"},
                     {"stages", {{{"name", "mating: pick-up"}, {"duration_s", 7.5}}}}}}}}};
  const TrialRecord r = trialFromAnswers(3, kScene, assembleAnswer(), job);
  EXPECT_EQ(r.failure_stage, "execution");
  EXPECT_EQ(r.failure_reason, "gripper_close: the gripper closed to # mm without stopping on the part");
  EXPECT_EQ(r.job_state, "failed");
  ASSERT_EQ(r.planned_stages.size(), 1u);
  EXPECT_EQ(r.planned_stages[0].name, "mating: pick-up");
  EXPECT_DOUBLE_EQ(r.executed_s, 7.5);
  EXPECT_FALSE(r.insertion_ran);
}

Json insertionJob(const std::string& state, const std::string& reason, bool mated) {
  const Json insertion{{"success", state == "succeeded"},
                       {"reason", reason},
                       {"message", "insertion message"},
                       {"total_time_s", 2.0},
                       {"phase_time_s", {{"linear", 0.5}, {"spiral", 1.0}, {"impedance", 0.5}}},
                       {"retract_time_s", 0.0},
                       {"peak_force_n", 12.5}};
  Json result = insertion;
  result["insertion"] = insertion;
  result["execution"] = {
      {"success", true}, {"reached_insertion", true}, {"duration_s", 30.0}, {"stages", Json::array()}};
  result["preassembly_error"] = {{"lateral_m", 2e-4}, {"axial_m", -1e-4}, {"angle_rad", 0.01}};
  result["final_error"] = {
      {"lateral_m", 1e-4}, {"depth_short_m", mated ? 5e-5 : 4e-3}, {"angle_rad", 0.0}, {"mated", mated}};
  return Json{{"state", state}, {"message", "job message"}, {"result", result}};
}

TEST(TrialFromAnswers, InsertionFailureAndGroundTruthDisagreement) {
  const TrialRecord jammed = trialFromAnswers(1, kScene, assembleAnswer(), insertionJob("failed", "jammed", false));
  EXPECT_EQ(jammed.failure_stage, "insertion");
  EXPECT_EQ(jammed.failure_reason, "jammed");
  EXPECT_TRUE(jammed.insertion_ran);
  EXPECT_DOUBLE_EQ(jammed.peak_force_n, 12.5);

  const TrialRecord short_in_truth =
      trialFromAnswers(1, kScene, assembleAnswer(), insertionJob("succeeded", "none", false));
  EXPECT_FALSE(short_in_truth.success);
  EXPECT_EQ(short_in_truth.failure_stage, "insertion");
  EXPECT_EQ(short_in_truth.failure_reason, "ground_truth_not_mated");

  const TrialRecord ok = trialFromAnswers(1, kScene, assembleAnswer(), insertionJob("succeeded", "none", true));
  EXPECT_TRUE(ok.success);
  EXPECT_TRUE(ok.failure_stage.empty());
  ASSERT_TRUE(ok.preassembly_error.has_value());
  EXPECT_DOUBLE_EQ(ok.preassembly_error->lateral_m, 2e-4);
  EXPECT_DOUBLE_EQ(ok.preassembly_error->axial_m, -1e-4);
  ASSERT_TRUE(ok.final_error.has_value());
  EXPECT_DOUBLE_EQ(ok.final_error->axial_m, 5e-5);
  EXPECT_DOUBLE_EQ(ok.spiral_s, 1.0);
}

TEST(Summary, CountsFailuresByStageAndGivesTheWilsonInterval) {
  std::vector<TrialRecord> records(4);
  records[0].success = records[1].success = true;
  records[2].failure_stage = "planning";
  records[2].failure_reason = "no grasp";
  records[3].failure_stage = "insertion";
  records[3].failure_reason = "jammed";
  const BenchmarkSummary s = summarize(BenchmarkOptions{}, records);
  EXPECT_EQ(s.successes, 2);
  EXPECT_DOUBLE_EQ(s.success_rate, 0.5);
  EXPECT_LT(s.wilson_low, 0.5);
  EXPECT_GT(s.wilson_high, 0.5);
  EXPECT_EQ(s.failures.at("planning").at("no grasp"), 1);
  EXPECT_EQ(s.failures.at("insertion").at("jammed"), 1);
}

// The whole job through a real server: the manifold on the table, seed 8 (seeds 4-6 cost the twin
// ten times the wall time per simulated second, ~40 s a job on this machine; seed 8 about 3 s).
TEST(EndToEnd, ManifoldAssemblesThroughTheServer) {
  BenchmarkOptions o;
  o.assembly = "manifold";
  o.seed = 8;
  o.execute = true;
  const std::vector<TrialRecord> records = runBenchmark(o);
  ASSERT_EQ(records.size(), 1u);
  const TrialRecord& r = records[0];
  EXPECT_EQ(r.seed, 8u);
  ASSERT_TRUE(r.success) << r.failure_stage << ": " << r.failure_reason << " (" << r.failure_message << ")";
  EXPECT_EQ(r.job_state, "succeeded");
  ASSERT_TRUE(r.planning_stats.is_object());
  EXPECT_GT(r.planning_stats.value("total_time_s", 0.0), 0.0);
  ASSERT_FALSE(r.planned_stages.empty());
  ASSERT_FALSE(r.executed_stages.empty());
  std::set<std::string> planned;
  for (const auto& st : r.planned_stages) planned.insert(st.name);
  double executed_sum = 0.0;
  for (const auto& st : r.executed_stages) {
    EXPECT_TRUE(planned.count(st.name)) << "executed stage '" << st.name << "' is not a planned one";
    EXPECT_GT(st.time_s, 0.0) << st.name;
    executed_sum += st.time_s;
  }
  EXPECT_TRUE(r.reached_insertion);
  // The stages hold the steps' own times; a cycle or two between steps is not in any of them.
  EXPECT_LE(executed_sum, r.executed_s + 1e-9);
  EXPECT_GT(executed_sum, 0.95 * r.executed_s);
  EXPECT_LT(r.executed_s, r.estimated_duration_s * 1.5 + 5.0);
  EXPECT_TRUE(r.insertion_ran);
  EXPECT_GT(r.insertion_s, 0.0);
  EXPECT_NEAR(r.linear_s + r.spiral_s + r.impedance_s, r.insertion_s, 0.05);
  EXPECT_GT(r.peak_force_n, 0.0);
  EXPECT_LT(r.peak_force_n, 40.0);
  // The plan brought the mating part to pre-assembly within what the compliant phase absorbs.
  ASSERT_TRUE(r.preassembly_error.has_value());
  EXPECT_LT(r.preassembly_error->lateral_m, 0.0015);
  EXPECT_LT(std::abs(r.preassembly_error->axial_m), 0.003);
  EXPECT_LT(r.preassembly_error->angle_rad, 0.035);
  ASSERT_TRUE(r.final_error.has_value());
  ASSERT_TRUE(r.mated.has_value());
  EXPECT_TRUE(*r.mated);
  EXPECT_LT(r.final_error->axial_m, 5e-4);
  EXPECT_LT(r.final_error->lateral_m, 5e-4);

  const Json j = benchmarkToJson(o, summarize(o, records), records);
  EXPECT_EQ(j["summary"]["successes"], 1);
  EXPECT_EQ(j["summary"]["mode"], "execute");
  EXPECT_EQ(j["trials"][0]["seed"], 8);
  EXPECT_TRUE(j["trials"][0]["failure"].is_null());
  EXPECT_TRUE(j["trials"][0]["preassembly_error"].contains("axial_m"));
  EXPECT_TRUE(j["trials"][0]["final_error"]["mated"].get<bool>());
}

// The guided approach goes straight into an aligned socket without touching its entry, so the
// depth counts from the nominal surface. On table seed 9004 the plug is handed over about 0.5 mm
// short of its pre-assembly pose; the insertion once reached the nominal depth in free space and
// let go 1.04 mm out of the socket (issue 19). It must push on to the stop.
TEST(EndToEnd, GuidedInsertionSeatsAPartHandedOverShort) {
  BenchmarkOptions o;
  o.assembly = "power_plug";
  o.seed = 9004;
  o.execute = true;
  o.strategy = "guided";
  const std::vector<TrialRecord> records = runBenchmark(o);
  ASSERT_EQ(records.size(), 1u);
  const TrialRecord& r = records[0];
  ASSERT_TRUE(r.preassembly_error.has_value()) << r.failure_stage << ": " << r.failure_message;
  EXPECT_GT(r.preassembly_error->axial_m, 0.0003) << "the scene no longer hands the plug over short";
  EXPECT_TRUE(r.success) << r.failure_stage << ": " << r.failure_reason << " (" << r.failure_message << ")";
  ASSERT_TRUE(r.final_error.has_value());
  EXPECT_LT(r.final_error->axial_m, 5e-4);
}

// A request that must fail planning whatever the planner becomes: the goal 5 m from the cell.
TEST(EndToEnd, PlanningFailureIsReportedUnderPlanning) {
  BenchmarkOptions o;
  o.assembly = "manifold";
  o.seed = 4;
  o.execute = true;
  o.extra_params = Json{{"goal", {{"position", {5.0, 0.0, 1.0}}, {"quaternion_xyzw", {0.0, 0.0, 0.0, 1.0}}}}};
  const std::vector<TrialRecord> records = runBenchmark(o);
  ASSERT_EQ(records.size(), 1u);
  EXPECT_FALSE(records[0].success);
  EXPECT_EQ(records[0].failure_stage, "planning") << records[0].failure_message;
  EXPECT_FALSE(records[0].failure_reason.empty());
  EXPECT_TRUE(records[0].job_state.empty());
  const BenchmarkSummary s = summarize(o, records);
  EXPECT_EQ(s.failures.at("planning").size(), 1u);
}

// Trials go through the server after scene.reset; the records come out ordered by seed and the
// same, bit for bit, whether one worker runs them or two: the server's loop does not advance an
// idle cell at rest, so nothing depends on how long a request took (docs/benchmarks.md).
TEST(EndToEnd, PlanningTrialsDoNotDependOnTheThreadCount) {
  BenchmarkOptions o;
  o.assembly = "manifold";
  o.seed = 4;
  o.trials = 3;
  o.threads = 1;
  const std::vector<TrialRecord> one = runBenchmark(o);
  o.threads = 2;
  const std::vector<TrialRecord> two = runBenchmark(o);
  ASSERT_EQ(one.size(), 3u);
  ASSERT_EQ(two.size(), 3u);
  for (std::size_t k = 0; k < one.size(); ++k) {
    EXPECT_EQ(one[k].seed, 4 + k);
    EXPECT_EQ(two[k].seed, 4 + k);
    EXPECT_EQ(one[k].success, two[k].success) << "seed " << one[k].seed;
    EXPECT_EQ(one[k].failure_reason, two[k].failure_reason);
    EXPECT_EQ(one[k].mating_arm, two[k].mating_arm);
    EXPECT_EQ(one[k].handovers, two[k].handovers);
    EXPECT_EQ(one[k].estimated_duration_s, two[k].estimated_duration_s) << "seed " << one[k].seed;
    EXPECT_FALSE(one[k].insertion_ran);
  }
}

// The whole job too: execution and the insertion's contacts reproduce exactly across thread counts.
TEST(EndToEnd, ExecutedTrialsDoNotDependOnTheThreadCount) {
  BenchmarkOptions o;
  o.assembly = "manifold";
  o.seed = 9001;
  o.trials = 2;
  o.execute = true;
  o.threads = 1;
  const std::vector<TrialRecord> one = runBenchmark(o);
  o.threads = 2;
  const std::vector<TrialRecord> two = runBenchmark(o);
  ASSERT_EQ(one.size(), 2u);
  ASSERT_EQ(two.size(), 2u);
  for (std::size_t k = 0; k < one.size(); ++k) {
    ASSERT_TRUE(one[k].insertion_ran) << "seed " << one[k].seed << ": " << one[k].failure_message;
    EXPECT_EQ(one[k].success, two[k].success) << "seed " << one[k].seed;
    EXPECT_EQ(one[k].executed_s, two[k].executed_s) << "seed " << one[k].seed;
    EXPECT_EQ(one[k].insertion_s, two[k].insertion_s) << "seed " << one[k].seed;
    EXPECT_EQ(one[k].peak_force_n, two[k].peak_force_n) << "seed " << one[k].seed;
  }
}

// Runs the command line; its exit status and what it wrote to stderr.
std::pair<int, std::string> runCli(const std::string& args) {
  const std::string command = std::string(TWINSERT_PLAN_EXE) + " " + args + " 2>&1 >/dev/null";
  std::unique_ptr<FILE, int (*)(FILE*)> pipe(::popen(command.c_str(), "r"), ::pclose);
  std::string out;
  std::array<char, 512> buffer{};
  while (std::fgets(buffer.data(), buffer.size(), pipe.get())) out += buffer.data();
  const int status = ::pclose(pipe.release());
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

TEST(CommandLine, RefusesBadFlagsNamingThem) {
  const std::pair<const char*, const char*> cases[] = {
      {"--trials 0", "--trials"},
      {"--trials 100001", "--trials"},
      {"--trials 3x", "--trials"},
      {"--trials 99999999999999999999", "--trials"},
      {"--threads 0", "--threads"},
      {"--threads 65", "--threads"},
      {"--seed -1", "--seed"},
      {"--seed abc", "--seed"},
      {"--assembly nonesuch", "--assembly"},
      {"--assembly ../parts", "--assembly"},
      {"--execute --strategy fast", "--strategy"},
      {"--strategy guided", "--strategy"},
      {"--time-budget nan", "--time-budget"},
      {"--bogus", "--bogus"},
      {"--trials", "--trials"},
  };
  for (const auto& [args, flag] : cases) {
    const auto [status, err] = runCli(args);
    EXPECT_EQ(status, 2) << args << ": " << err;
    EXPECT_NE(err.find(flag), std::string::npos) << args << ": " << err;
  }
}

}  // namespace
}  // namespace twinsert::tools
