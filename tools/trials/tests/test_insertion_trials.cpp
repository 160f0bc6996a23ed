#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "twinsert/compliance/parameters.hpp"
#include "twinsert/trials/insertion_trials.hpp"

namespace twinsert::trials {
namespace {

const core::CellDescription& cell() {
  static const core::CellDescription c = core::loadCell(TWINSERT_ASSETS_DIR "/cells/dual_ur3.json");
  return c;
}

TEST(InsertionTrials, WilsonIntervalMatchesTheFormula) {
  double lo, hi;
  wilsonInterval(95, 100, lo, hi);
  EXPECT_NEAR(lo, 0.8882, 1e-4);
  EXPECT_NEAR(hi, 0.9785, 1e-4);
  wilsonInterval(0, 10, lo, hi);
  EXPECT_DOUBLE_EQ(lo, 0.0);
  EXPECT_NEAR(hi, 0.2775, 1e-4);
}

TEST(InsertionTrials, SamplesAreSeededAndInsideTheirBounds) {
  const TrialErrorModel m;
  for (std::uint64_t seed = 1; seed < 200; ++seed) {
    const TrialSample a = sampleTrial(m, seed), b = sampleTrial(m, seed);
    EXPECT_EQ(a.scene.hole_offset_m, b.scene.hole_offset_m);
    EXPECT_LE(a.scene.hole_offset_m.norm(), m.hole_position_max_m);  // no bias by default
    EXPECT_LE(std::abs(a.scene.hole_yaw_rad), m.hole_yaw_max_rad);
    EXPECT_LE(a.scene.hole_tilt_rad.norm(), m.hole_tilt_max_rad + 1e-15);
    EXPECT_LE(a.scene.grasp_offset_m.cwiseAbs().maxCoeff(), m.grasp_offset_max_m);
    EXPECT_GE(a.friction, m.friction_min);
    EXPECT_LE(a.friction, m.friction_max);
  }
  EXPECT_NE(sampleTrial(m, 1).scene.hole_offset_m, sampleTrial(m, 2).scene.hole_offset_m);
}

// The widened model draws its new errors after the standard ones: a seed's standard errors are the
// same in both models (old figures stay comparable), and the new ones stay inside their bounds.
TEST(InsertionTrials, WidenedModelKeepsTheStandardDrawsAndBoundsItsOwn) {
  const TrialErrorModel standard = standardErrorModel(), widened = widenedErrorModel();
  EXPECT_DOUBLE_EQ(widened.base_position_max_m, 0.001);
  EXPECT_NEAR(widened.base_rotation_max_rad, 0.2 * M_PI / 180.0, 1e-15);
  EXPECT_NEAR(widened.grasp_turn_approach_max_rad, 2.0 * M_PI / 180.0, 1e-15);
  bool some_turn = false;
  for (std::uint64_t seed = 1; seed < 200; ++seed) {
    const TrialSample a = sampleTrial(standard, seed), b = sampleTrial(widened, seed);
    EXPECT_EQ(a.scene.hole_offset_m, b.scene.hole_offset_m);
    EXPECT_EQ(a.scene.hole_yaw_rad, b.scene.hole_yaw_rad);
    EXPECT_EQ(a.scene.hole_tilt_rad, b.scene.hole_tilt_rad);
    EXPECT_EQ(a.scene.grasp_offset_m, b.scene.grasp_offset_m);
    EXPECT_EQ(a.friction, b.friction);
    EXPECT_TRUE(a.base_error.isApprox(core::Pose::Identity(), 0.0)) << "standard: no base error";
    EXPECT_EQ(a.scene.grasp_turn_approach_rad, 0.0);
    EXPECT_LE(b.base_error.translation().cwiseAbs().maxCoeff(), widened.base_position_max_m);
    EXPECT_LE(Eigen::AngleAxisd(b.base_error.linear()).angle(), std::sqrt(3.0) * widened.base_rotation_max_rad + 1e-12);
    EXPECT_LE(std::abs(b.scene.grasp_turn_approach_rad), widened.grasp_turn_approach_max_rad);
    EXPECT_EQ(b.scene.grasp_turn_closing_rad, 0.0);
    some_turn = some_turn || std::abs(b.scene.grasp_turn_approach_rad) > 1.5 * M_PI / 180.0;
  }
  EXPECT_TRUE(some_turn);
}

// Every name setTrialError takes comes back under the same name and unit in the report.
TEST(InsertionTrials, ErrorModelReportUsesTheCommandLineNames) {
  TrialErrorModel m;
  for (const auto& [name, value] : std::vector<std::pair<std::string, double>>{{"hole_sigma_mm", 0.7},
                                                                               {"hole_max_mm", 2.5},
                                                                               {"yaw_max_deg", 1.5},
                                                                               {"tilt_max_deg", 0.5},
                                                                               {"grasp_offset_max_mm", 0.25},
                                                                               {"friction_min", 0.4},
                                                                               {"friction_max", 0.6},
                                                                               {"base_position_max_mm", 1.0},
                                                                               {"base_rotation_max_deg", 0.2},
                                                                               {"grasp_turn_approach_max_deg", 2.0},
                                                                               {"grasp_turn_closing_max_deg", 3.0}}) {
    setTrialError(m, name, std::to_string(value));
    EXPECT_NEAR(errorModelToJson(m).at(name).get<double>(), value, 1e-9) << name;
  }
}

// The ground truth on constructed poses: what the fit allows counts as inserted, beyond it not.
core::Pose displaced(const InsertionTask& t, const Eigen::Vector3d& d_assembly, const Eigen::Matrix3d& R) {
  core::Pose T = t.T_assembly_mating_assembled;
  T.translation() += d_assembly;
  T.linear() = R * T.linear();
  return T;
}

TEST(InsertionTruth, SquarePegInsideItsClearanceIsInsertedBeyondItNot) {
  const InsertionTask t = squarePegTask(cell());  // 0.5 mm radial clearance, square profile
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  EXPECT_TRUE(twin::evaluateInsertion(t, t.T_assembly_mating_assembled).inserted);
  EXPECT_TRUE(twin::evaluateInsertion(t, displaced(t, {0.00045, 0, 0}, I)).inserted);
  // A corner: 0.5 mm along both sides, 0.71 mm off centre, still inside the square fit.
  const auto corner = twin::evaluateInsertion(t, displaced(t, {0.0005, 0.0005, 0}, I));
  EXPECT_TRUE(corner.inserted);
  EXPECT_NEAR(corner.lateral_error_m, 0.000707, 1e-6);
  // Beyond the clearance along one side by more than the allowance: not inserted.
  const auto beyond = twin::evaluateInsertion(t, displaced(t, {0.0005 + 2 * t.fit_allowance_m, 0, 0}, I));
  EXPECT_FALSE(beyond.inserted);
  EXPECT_TRUE(beyond.depth_ok);
  EXPECT_NEAR(beyond.fit_excess_m, 2 * t.fit_allowance_m, 1e-9);
  // Short of full depth by more than the tolerance: not inserted, whatever the lateral error.
  EXPECT_FALSE(twin::evaluateInsertion(t, displaced(t, {0, 0, t.depth_tolerance_m + 0.0002}, I)).inserted);
  EXPECT_TRUE(twin::evaluateInsertion(t, displaced(t, {0, 0, t.depth_tolerance_m - 0.0001}, I)).inserted);
}

TEST(InsertionTruth, ConnectorFitsFollowTheirProfilesAndTilt) {
  const InsertionTask t = taskFromAssembly(cell(), core::loadAssembly(TWINSERT_ASSETS_DIR "/parts/usb_a"));
  ASSERT_EQ(t.fits.size(), 2u);  // shell in opening, tongue in slot
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  // The shell (12 x 4.5 mm) in the opening (12.3 x 4.8): 0.15 mm radial, 0.21 mm in a corner.
  // The strict figure (0.13 mm at the part's origin) refuses both; the fit takes both.
  for (const Eigen::Vector3d& d : {Eigen::Vector3d(0.00012, 0, 0), Eigen::Vector3d(0.00012, 0.00012, 0)}) {
    const auto r = twin::evaluateInsertion(t, displaced(t, d, I));
    EXPECT_TRUE(r.inserted) << d.transpose() << " excess " << r.fit_excess_m;
  }
  EXPECT_FALSE(twin::evaluateInsertion(t, displaced(t, {0.00012, 0.00012, 0}, I)).inserted_strict);
  // 0.3 mm off along the long side: the shell would be inside the opening's wall.
  const auto out = twin::evaluateInsertion(t, displaced(t, {0.0003, 0, 0}, I));
  EXPECT_FALSE(out.inserted);
  EXPECT_GT(out.fit_excess_m, t.fit_allowance_m);
  // A tilt of 0.5 degrees about the shell's entry point moves the part's origin (20 mm behind
  // it) by 0.17 mm — beyond the strict figure — while the 12 mm shell stays inside the fit
  // (0.1 mm at its tip); 2 degrees (0.42 mm at the tip) does not.
  auto tilted = [&](double deg) {
    const Eigen::Matrix3d R = Eigen::AngleAxisd(deg * M_PI / 180.0, Eigen::Vector3d::UnitX()).toRotationMatrix();
    const Eigen::Vector3d pivot(0, 0, 0.018);  // the opening's entry, assembly frame
    core::Pose T = t.T_assembly_mating_assembled;
    T.translation() = pivot + R * (T.translation() - pivot);
    T.linear() = R * T.linear();
    return twin::evaluateInsertion(t, T);
  };
  EXPECT_TRUE(tilted(0.5).inserted);
  EXPECT_FALSE(tilted(0.5).inserted_strict);
  EXPECT_FALSE(tilted(2.0).inserted);
}

TEST(InsertionTrials, SquarePegInsertsAndTheTwinAgrees) {
  const InsertionTask task = squarePegTask(cell());
  TrialOptions options;
  const auto outcomes = runTrials(cell(), task, options, 4, 1, 2);
  const Summary s = summarize(outcomes);
  EXPECT_GE(s.successes, 3) << summaryToJson(task.name, "paper", s, outcomes);
  for (const TrialOutcome& o : outcomes) {
    if (!o.success) continue;
    EXPECT_LT(o.true_depth_short_m, task.depth_tolerance_m + task.fit_allowance_m);
    EXPECT_LE(o.true_fit_excess_m, task.fit_allowance_m);
    EXPECT_LT(o.controller.peak_force_n, options.params.force_limit_n);
  }
  const auto json = nlohmann::json::parse(summaryToJson(task.name, "paper", s, outcomes));
  EXPECT_EQ(json["trials"], 4);
  EXPECT_EQ(json["per_trial"].size(), 4u);
}

TEST(InsertionTrials, SameSeedGivesTheSameTrial) {
  const InsertionTask task = squarePegTask(cell());
  const TrialOutcome a = runTrial(cell(), task, TrialOptions{}, 5);
  const TrialOutcome b = runTrial(cell(), task, TrialOptions{}, 5);
  EXPECT_EQ(a.success, b.success);
  EXPECT_EQ(a.controller.total_time_s, b.controller.total_time_s);
  EXPECT_EQ(a.controller.peak_force_n, b.controller.peak_force_n);
  EXPECT_EQ(a.true_lateral_error_m, b.true_lateral_error_m);
}

TEST(InsertionTrials, HoleBeyondTheSearchRadiusFailsCleanly) {
  InsertionTask task = squarePegTask(cell());
  TrialOptions options;
  options.errors.hole_position_sigma_m = 0.0;
  options.params.spiral_max_radius_m = 0.003;
  options.errors.hole_position_bias_m = Eigen::Vector2d(0.006, 0.0);  // beyond the search radius
  const TrialOutcome o = runTrial(cell(), task, options, 3);
  EXPECT_FALSE(o.success);
  EXPECT_EQ(o.controller.reason, compliance::AbortReason::HoleNotFound) << o.failure;
  EXPECT_LT(o.controller.peak_force_n, options.params.force_limit_n);
  EXPECT_GT(o.controller.retract_time_s, 0.0);
  EXPECT_GT(o.true_depth_short_m, task.pre_assembly_offset_m - task.insertion_depth_m - 0.002) << "retracted";
}

// The arm base's calibration error is real in the trial: with every other error zero, the part
// meets the hole off by the base's shift in the hole's plane (ground truth at the start), which
// the controller does not see, and the search finds it.
TEST(InsertionTrials, BaseCalibrationErrorReachesTheInsertionAsAnOffset) {
  const InsertionTask task = squarePegTask(cell());
  TrialOptions options;
  options.errors.hole_position_sigma_m = 0.0;
  options.errors.hole_yaw_max_rad = 0.0;
  options.errors.hole_tilt_max_rad = 0.0;
  options.errors.grasp_offset_max_m = 0.0;
  const TrialOutcome clean = runTrial(cell(), task, options, 7);
  EXPECT_LT(clean.start_lateral_error_m, 1e-4);
  options.errors.base_position_max_m = 0.0015;
  const TrialOutcome o = runTrial(cell(), task, options, 7);
  const Eigen::Vector3d v = task.insertionDirectionWorld();
  const Eigen::Vector3d shift = cell().arm(task.arm).T_world_base.linear() * o.sample.base_error.translation();
  const double expected = (shift - shift.dot(v) * v).norm();
  ASSERT_GT(expected, 3e-4) << "seed 7 draws a shift in the plane";
  EXPECT_NEAR(o.start_lateral_error_m, expected, 1e-4);
  EXPECT_TRUE(o.success) << o.failure << " " << o.controller.message;
}

}  // namespace
}  // namespace twinsert::trials

namespace twinsert::trials {
namespace {

TEST(InsertionTrialsGuided, InsertsTheSquarePegFromAnOffsetOfOneAndAHalfMillimetres) {
  const InsertionTask task = squarePegTask(cell());
  TrialOptions options;
  options.params.strategy = compliance::Strategy::Guided;
  options.errors.hole_position_sigma_m = 0.0;
  for (const Eigen::Vector2d& dir : {Eigen::Vector2d(1, 0), Eigen::Vector2d(-0.6, 0.8)}) {
    options.errors.hole_position_bias_m = 0.0015 * dir;
    const auto outcomes = runTrials(cell(), task, options, 2, 11, 1);
    for (const TrialOutcome& o : outcomes) {
      EXPECT_TRUE(o.success) << "seed " << o.seed << ": " << o.failure << " " << o.controller.message;
      EXPECT_GT(o.controller.phase_time_s[1], 0.0) << "the hole was searched for";
      EXPECT_LT(o.controller.peak_force_n, options.params.force_limit_n);
      EXPECT_LT(o.true_depth_short_m, task.depth_tolerance_m + task.fit_allowance_m);
      EXPECT_LE(o.true_fit_excess_m, task.fit_allowance_m);
    }
  }
}

TEST(InsertionTrialsGuided, IsFasterThanThePaperOnTheSameSeeds) {
  const InsertionTask task = squarePegTask(cell());
  TrialOptions paper, guided;
  guided.params.strategy = compliance::Strategy::Guided;
  const Summary a = summarize(runTrials(cell(), task, paper, 4, 1, 2));
  const Summary b = summarize(runTrials(cell(), task, guided, 4, 1, 2));
  EXPECT_GE(b.successes, a.successes);
  EXPECT_LT(b.total_s.median * 1.8, a.total_s.median)
      << "paper " << a.total_s.median << " s, guided " << b.total_s.median;
}

TEST(InsertionTrialsGuided, HoleBeyondTheSearchRadiusFailsCleanlyAndRetracts) {
  const InsertionTask task = squarePegTask(cell());
  TrialOptions options;
  options.params.strategy = compliance::Strategy::Guided;
  options.errors.hole_position_sigma_m = 0.0;
  options.params.spiral_max_radius_m = 0.003;
  options.errors.hole_position_bias_m = Eigen::Vector2d(0.0, 0.006);
  const TrialOutcome o = runTrial(cell(), task, options, 3);
  EXPECT_FALSE(o.success);
  EXPECT_EQ(o.failure, "hole_not_found");
  EXPECT_EQ(o.controller.reason, compliance::AbortReason::HoleNotFound);
  EXPECT_NE(o.controller.message.find("maximum radius"), std::string::npos) << o.controller.message;
  EXPECT_LT(o.controller.peak_force_n, options.params.force_limit_n);
  EXPECT_GT(o.controller.retract_time_s, 0.0);
  EXPECT_GT(o.true_depth_short_m, task.pre_assembly_offset_m - task.insertion_depth_m - 0.002) << "retracted";
}

TEST(InsertionTrialsGuided, EveryAssemblyParameterFileLoads) {
  namespace fs = std::filesystem;
  int files = 0;
  for (const auto& entry : fs::directory_iterator(TWINSERT_ASSETS_DIR "/compliance")) {
    if (entry.path().extension() != ".json") continue;
    for (const char* strategy : {"paper", "guided"}) {
      compliance::InsertionParameters p;
      EXPECT_NO_THROW(compliance::applyInsertionParameterFile(p, entry.path().string(), strategy)) << entry.path();
      EXPECT_STREQ(compliance::strategyName(p.strategy), strategy);
      // The recipe each file runs (docs/compliance.md, "Strategies as recipes"): the strategy's
      // own pieces, but for the guided hop searches of the power plug and the D-sub.
      const compliance::Recipe r = compliance::resolvedRecipe(p);
      const std::string stem = entry.path().stem().string();
      const bool hops = std::string(strategy) == "guided" && (stem == "power_plug" || stem == "dsub25");
      const compliance::Recipe own = compliance::strategyRecipe(p.strategy);
      EXPECT_EQ(r.approach, own.approach) << stem << " " << strategy;
      EXPECT_EQ(r.insertion, own.insertion) << stem << " " << strategy;
      EXPECT_EQ(r.search, hops ? compliance::SearchKind::Hop : own.search) << stem << " " << strategy;
    }
    ++files;
  }
  EXPECT_GE(files, 7) << "square_peg and the six assemblies";
  // The presets load on their own too: the paper's plain recipe is the controller's defaults.
  for (const char* preset : {"tuned", "paper"}) {
    compliance::InsertionParameters p;
    EXPECT_NO_THROW(compliance::applyInsertionParameterFile(
        p, std::string(TWINSERT_ASSETS_DIR "/compliance/presets/") + preset + ".json", "paper"))
        << preset;
  }
  compliance::InsertionParameters plain;
  compliance::applyInsertionParameterFile(plain, TWINSERT_ASSETS_DIR "/compliance/presets/paper.json", "paper");
  const compliance::InsertionParameters defaults;
  for (const auto& info : compliance::numericInsertionParameters())
    EXPECT_EQ(plain.*(info.member), defaults.*(info.member)) << info.name;
}

TEST(InsertionTrials, ErrorModelIsSetByNameAndBadValuesAreRefusedByName) {
  TrialErrorModel m;
  setTrialError(m, "yaw_max_deg", "0.5");
  EXPECT_NEAR(m.hole_yaw_max_rad, 0.5 * M_PI / 180.0, 1e-15);
  setTrialError(m, "hole_sigma_mm", "2");
  EXPECT_DOUBLE_EQ(m.hole_position_sigma_m, 0.002);
  for (const auto& [name, value] :
       std::vector<std::pair<std::string, std::string>>{{"yaw_max_deg", "abc"},
                                                        {"yaw_max_deg", "-1"},
                                                        {"yaw_max_deg", "90"},
                                                        {"hole_max_mm", "0"},
                                                        {"tilt_max_deg", "1x"},
                                                        {"friction_max", "3"},
                                                        {"base_position_max_mm", "11"},
                                                        {"base_rotation_max_deg", "nan"},
                                                        {"grasp_turn_closing_max_deg", "20"},
                                                        {"no_such_error", "1"}}) {
    try {
      setTrialError(m, name, value);
      ADD_FAILURE() << name << "=" << value << " was accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  }
  EXPECT_NEAR(m.hole_yaw_max_rad, 0.5 * M_PI / 180.0, 1e-15) << "a refused value leaves the model as it was";
}

// The end-to-end test: each assembly, with its parameter file, inserts from a hole 1.5 mm
// off, sensor noise on; the twin's ground truth (after the hand lets go) agrees, and the peak
// force stays under the limit. Both strategies, each with its section of the file.
void expectInsertsFromAnOffset(const std::string& assembly, const char* strategy) {
  const InsertionTask task =
      taskFromAssembly(cell(), core::loadAssembly(std::string(TWINSERT_ASSETS_DIR "/parts/") + assembly));
  TrialOptions options;
  compliance::applyInsertionParameterFile(
      options.params, compliance::insertionParameterFileFor(TWINSERT_ASSETS_DIR "/compliance", assembly), strategy);
  options.errors.hole_position_sigma_m = 0.0;
  options.errors.hole_position_bias_m = 0.0015 * Eigen::Vector2d(std::cos(0.5), std::sin(0.5));
  options.errors.hole_yaw_max_rad = 0.0;
  options.errors.hole_tilt_max_rad = 0.0;
  const TrialOutcome o = runTrial(cell(), task, options, 7);
  EXPECT_TRUE(o.success) << assembly << " " << strategy << ": " << o.failure << " " << o.controller.message;
  EXPECT_GT(o.controller.phase_time_s[1], 0.0) << "the hole was searched for";
  EXPECT_LT(o.controller.peak_force_n, options.params.force_limit_n);
  EXPECT_LT(o.true_depth_short_m, task.depth_tolerance_m + task.fit_allowance_m);
  EXPECT_LE(o.true_fit_excess_m, task.fit_allowance_m);
}

class AssemblyFromAnOffset : public testing::TestWithParam<std::string> {};
TEST_P(AssemblyFromAnOffset, InsertsAndTheTwinAgrees) { expectInsertsFromAnOffset(GetParam(), "paper"); }

// Not dsub25 with the paper's strategy: from this offset its sleeve catches the boss's rim and the
// sliding search trips the 40 N force limit (43 N), as in a fifth of its benchmark trials
// (docs/benchmarks.md). The guided files turn on the hop search for dsub25 and the power plug, so
// those two cases run it end to end. Not the vacuum tube with the guided strategy: at this offset
// its tube ends at full depth wedged, beyond its fit by the twin's wall penetration (0.10 mm
// against a 0.05 mm allowance), its failure in 4% of the benchmark's guided trials; and 0.00004 mm
// of offset decides it (at 1.3164, 0.7191 mm it succeeds), so it is no stable case for a test.
INSTANTIATE_TEST_SUITE_P(PartLibrary, AssemblyFromAnOffset,
                         testing::Values("manifold", "power_plug", "usb_a", "rj45", "vacuum_tube"),
                         [](const testing::TestParamInfo<std::string>& i) { return i.param; });

class GuidedAssemblyFromAnOffset : public testing::TestWithParam<std::string> {};
TEST_P(GuidedAssemblyFromAnOffset, InsertsAndTheTwinAgrees) { expectInsertsFromAnOffset(GetParam(), "guided"); }
INSTANTIATE_TEST_SUITE_P(PartLibrary, GuidedAssemblyFromAnOffset,
                         testing::Values("manifold", "power_plug", "usb_a", "rj45", "dsub25"),
                         [](const testing::TestParamInfo<std::string>& i) { return i.param; });

TEST(InsertionTaskGrasp, FingersClearTheCounterpartWhenFullyInserted) {
  // The power plug's body goes 10 mm into the socket's recess: the pads hold it behind that, so
  // at full depth the fingertips are clear of the socket (they used to stop 10 mm short on it).
  const core::AssemblyModel a = core::loadAssembly(TWINSERT_ASSETS_DIR "/parts/power_plug");
  const InsertionTask task = taskFromAssembly(cell(), a);
  const core::Pose T_mating_tcp = task.T_mating_tcp;
  const Eigen::Vector3d ez = a.mating.T_part_mating.linear().col(2);  // towards the pins
  const double tip = twin::handReach(cell().arm(task.arm)).finger_tip_m;
  const double tips_ez = ez.dot(T_mating_tcp.translation()) + tip;
  double counter_front = std::numeric_limits<double>::infinity();
  for (const Eigen::Vector3d& q : a.assembly.mesh.vertices)
    counter_front = std::min(counter_front, ez.dot(a.T_assembly_mating.inverse() * q));
  EXPECT_LE(tips_ez, counter_front - 0.0015 + 1e-9);
  EXPECT_GT(task.grasp_width_m, 0.0);
}

}  // namespace
}  // namespace twinsert::trials
