#include <gtest/gtest.h>

#include <unistd.h>
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>

#include "twinsert/compliance/parameters.hpp"

namespace twinsert::compliance {
namespace {

// The message of the std::invalid_argument `f` throws, or "" when it does not throw.
template <class F>
std::string errorOf(F f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(Parameters, StrategyIsSelectedThroughTheTable) {
  InsertionParameters p;
  EXPECT_EQ(p.strategy, Strategy::Paper);
  setInsertionParameter(p, "strategy", "guided");
  EXPECT_EQ(p.strategy, Strategy::Guided);
  EXPECT_EQ(choiceInsertionParameter(p, "strategy"), "guided");
  setInsertionParameter(p, "strategy", "paper");
  EXPECT_EQ(p.strategy, Strategy::Paper);
  const std::string e = errorOf([&] { setInsertionParameter(p, "strategy", "blind"); });
  EXPECT_NE(e.find("strategy"), std::string::npos) << e;
  EXPECT_NE(e.find("guided"), std::string::npos) << e;
  EXPECT_NE(e.find("blind"), std::string::npos) << e;
  const auto names = insertionParameterNames();
  EXPECT_NE(std::find(names.begin(), names.end(), "strategy"), names.end());
  EXPECT_NE(std::find(names.begin(), names.end(), "guided_search_speed_mps"), names.end());
  EXPECT_EQ(parseStrategy("guided"), Strategy::Guided);
  EXPECT_STREQ(strategyName(Strategy::Guided), "guided");
}

TEST(Parameters, EveryNumericDefaultIsInsideItsRange) {
  const InsertionParameters p;
  for (const NumericParameterInfo& n : numericInsertionParameters()) {
    EXPECT_GE(p.*(n.member), n.min) << n.name;
    EXPECT_LE(p.*(n.member), n.max) << n.name;
  }
}

TEST(Parameters, FileIsAppliedWithTheChosenStrategySection) {
  const std::string text = R"({"format": "twinsert-compliance-1", "assembly": "x",
    "parameters": {"contact_force_n": 9.5, "impedance_law": "spring_to_start"},
    "strategies": {"paper": {"spiral_pitch_m": 0.0004}, "guided": {"guided_pitch_m": 0.0003}}})";
  InsertionParameters p;
  applyInsertionParameterText(p, text, "x.json", "guided");
  EXPECT_EQ(p.strategy, Strategy::Guided);
  EXPECT_DOUBLE_EQ(p.contact_force_n, 9.5);
  EXPECT_EQ(p.impedance_law, ImpedanceLaw::SpringToStart);
  EXPECT_DOUBLE_EQ(p.guided_pitch_m, 0.0003);
  EXPECT_DOUBLE_EQ(p.spiral_pitch_m, InsertionParameters{}.spiral_pitch_m) << "the paper's section is not applied";
  InsertionParameters q;
  applyInsertionParameterText(q, text, "x.json");  // the strategy q already has: paper
  EXPECT_EQ(q.strategy, Strategy::Paper);
  EXPECT_DOUBLE_EQ(q.spiral_pitch_m, 0.0004);
}

TEST(Parameters, FileLoaderNamesUnknownKeys) {
  InsertionParameters p;
  const InsertionParameters before = p;
  std::string e = errorOf([&] {
    applyInsertionParameterText(
        p, R"({"format": "twinsert-compliance-1", "parameters": {"contact_force_n": 9, "spiral_pich_m": 0.0004}})",
        "usb_a.json");
  });
  EXPECT_NE(e.find("usb_a.json"), std::string::npos) << e;
  EXPECT_NE(e.find("spiral_pich_m"), std::string::npos) << e;
  EXPECT_NE(e.find("not an insertion parameter"), std::string::npos) << e;
  EXPECT_DOUBLE_EQ(p.contact_force_n, before.contact_force_n) << "nothing applied from a bad file";
  e = errorOf([&] { applyInsertionParameterText(p, R"({"format": "twinsert-compliance-1", "paramters": {}})", "f"); });
  EXPECT_NE(e.find("paramters"), std::string::npos) << e;
  e = errorOf([&] {
    applyInsertionParameterText(p, R"({"format": "twinsert-compliance-1", "strategies": {"fast": {}}})", "f");
  });
  EXPECT_NE(e.find("fast"), std::string::npos) << e;
  e = errorOf([&] {
    applyInsertionParameterText(
        p, R"({"format": "twinsert-compliance-1", "strategies": {"guided": {"guided_pitch": 1e-4}}})", "f", "paper");
  });
  EXPECT_NE(e.find("strategies.guided.guided_pitch"), std::string::npos) << "every section is checked: " << e;
  e = errorOf([&] { applyInsertionParameterText(p, R"({"parameters": {}})", "f"); });
  EXPECT_NE(e.find("format"), std::string::npos) << e;
}

TEST(Parameters, FileLoaderNamesOutOfRangeAndMistypedValues) {
  InsertionParameters p;
  std::string e = errorOf([&] {
    applyInsertionParameterText(p, R"({"format": "twinsert-compliance-1", "parameters": {"force_limit_n": 400}})",
                                "rj45.json");
  });
  EXPECT_NE(e.find("rj45.json"), std::string::npos) << e;
  EXPECT_NE(e.find("force_limit_n"), std::string::npos) << e;
  EXPECT_NE(e.find("must be in"), std::string::npos) << e;
  EXPECT_NE(e.find("400"), std::string::npos) << e;
  e = errorOf([&] {
    applyInsertionParameterText(p, R"({"format": "twinsert-compliance-1", "parameters": {"force_limit_n": "40"}})",
                                "f");
  });
  EXPECT_NE(e.find("force_limit_n needs a number"), std::string::npos) << e;
  e = errorOf([&] {
    applyInsertionParameterText(p, R"({"format": "twinsert-compliance-1", "parameters": {"strategy": 1}})", "f");
  });
  EXPECT_NE(e.find("strategy needs a string"), std::string::npos) << e;
  e = errorOf([&] { applyInsertionParameterText(p, "{not json", "f.json"); });
  EXPECT_NE(e.find("f.json"), std::string::npos) << e;
  e = errorOf([&] { applyInsertionParameterFile(p, "/nonexistent/x.json"); });
  EXPECT_NE(e.find("/nonexistent/x.json"), std::string::npos) << e;
}

// A folder with one assembly file and its presets/ beside it.
class PresetDir {
 public:
  PresetDir() : root_(std::filesystem::temp_directory_path() / ("twinsert-presets-" + std::to_string(::getpid()))) {
    std::filesystem::create_directories(root_ / "presets");
  }
  ~PresetDir() { std::filesystem::remove_all(root_); }
  std::string write(const std::string& rel, const std::string& text) const {
    std::ofstream(root_ / rel) << text;
    return (root_ / rel).string();
  }

 private:
  std::filesystem::path root_;
};

TEST(Parameters, APresetIsAppliedFirstAndTheFileOverIt) {
  PresetDir dir;
  dir.write("presets/shared.json", R"({"format": "twinsert-compliance-1",
    "parameters": {"contact_force_n": 9.0, "force_limit_n": 35.0, "spiral_dip_hold_s": 1.0},
    "strategies": {"paper": {"spiral_edge_ratio": 0.9}, "guided": {"guided_search_speed_mps": 0.012}}})");
  const std::string file = dir.write("a.json", R"({"format": "twinsert-compliance-1", "assembly": "a",
    "extends": "shared", "parameters": {"force_limit_n": 30.0},
    "strategies": {"guided": {"spiral_dip_hold_s": 0.0}}})");
  InsertionParameters paper;
  applyInsertionParameterFile(paper, file, "paper");
  EXPECT_DOUBLE_EQ(paper.contact_force_n, 9.0) << "from the preset";
  EXPECT_DOUBLE_EQ(paper.force_limit_n, 30.0) << "the file over the preset";
  EXPECT_DOUBLE_EQ(paper.spiral_edge_ratio, 0.9) << "the preset's section of the strategy";
  EXPECT_DOUBLE_EQ(paper.spiral_dip_hold_s, 1.0);
  InsertionParameters guided;
  applyInsertionParameterFile(guided, file, "guided");
  EXPECT_DOUBLE_EQ(guided.spiral_dip_hold_s, 0.0) << "the file's section over the preset's common part";
  EXPECT_DOUBLE_EQ(guided.guided_search_speed_mps, 0.012);
  EXPECT_DOUBLE_EQ(guided.spiral_edge_ratio, InsertionParameters{}.spiral_edge_ratio) << "not the paper's section";
}

TEST(Parameters, APresetIsNamedByAPlainWordAndExtendsNothing) {
  PresetDir dir;
  dir.write("presets/chained.json", R"({"format": "twinsert-compliance-1", "extends": "other"})");
  dir.write("presets/bad.json", R"({"format": "twinsert-compliance-1", "parameters": {"force_limit_n": 1e9}})");
  InsertionParameters p;
  const auto with = [&](const std::string& extends) {
    return errorOf([&] {
      applyInsertionParameterFile(
          p, dir.write("a.json", R"({"format": "twinsert-compliance-1", "extends": )" + extends + "}"), "paper");
    });
  };
  EXPECT_NE(with(R"("../../etc/passwd")").find("is not a preset name"), std::string::npos);
  EXPECT_NE(with(R"("presets/x")").find("is not a preset name"), std::string::npos);
  EXPECT_NE(with(R"("")").find("is not a preset name"), std::string::npos);
  EXPECT_NE(with("7").find("extends must be a string"), std::string::npos);
  EXPECT_NE(with(R"("missing")").find("cannot read the preset"), std::string::npos);
  EXPECT_NE(with(R"("chained")").find("a preset extends nothing"), std::string::npos);
  const std::string bad = with(R"("bad")");
  EXPECT_NE(bad.find("bad.json"), std::string::npos) << "the preset's own errors name it: " << bad;
  EXPECT_NE(bad.find("force_limit_n"), std::string::npos) << bad;
  EXPECT_DOUBLE_EQ(p.force_limit_n, InsertionParameters{}.force_limit_n) << "all or nothing";
  EXPECT_NE(errorOf([&] {
              applyInsertionParameterText(p, R"({"format": "twinsert-compliance-1", "extends": "shared"})", "text");
            }).find("beside a parameter file only"),
            std::string::npos);
}

}  // namespace
}  // namespace twinsert::compliance
