#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "twinsert/core/errors.hpp"
#include "twinsert/ur/ur_config.hpp"

namespace twinsert::ur {
namespace {

using nlohmann::json;

const std::string kCellFile = std::string(TWINSERT_ASSETS_DIR) + "/cells/dual_ur3.json";

// The stock cell file with a "ur" section per arm, written beside it so that its relative paths hold.
class UrConfigTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::ifstream in(kCellFile);
    doc = json::parse(in);
    doc["arms"][0]["ur"] = {
        {"robot_address", "127.0.0.2"}, {"generation", "cb3"}, {"pc_address", "127.0.0.1"}, {"reverse_port", 50001}};
    doc["arms"][1]["ur"] = {{"robot_address", "127.0.0.3"},
                            {"generation", "cb3"},
                            {"pc_address", "127.0.0.1"},
                            {"reverse_port", 50011},
                            {"ports", {{"rtde", 31004}}}};
    cell = core::loadCell(kCellFile);
    path = std::filesystem::path(kCellFile).parent_path() /
           ("ur_config_test_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name() + ".json");
  }
  void TearDown() override { std::filesystem::remove(path); }
  UrCellConfig load() {
    std::ofstream(path) << doc.dump();
    return loadUrCellConfig(path.string(), cell);
  }
  // The element a ModelError names, or "" when loading succeeds.
  std::string failingElement() {
    try {
      load();
    } catch (const core::ModelError& e) {
      return e.element();
    }
    return "";
  }
  json doc;
  core::CellDescription cell;
  std::filesystem::path path;
};

TEST_F(UrConfigTest, ReadsEachArmsSection) {
  const UrCellConfig c = load();
  ASSERT_EQ(c.arms.size(), 2u);
  EXPECT_EQ(c.arms[0].arm, "left");
  EXPECT_EQ(c.arms[0].robot_address, "127.0.0.2");
  EXPECT_EQ(c.arms[0].ports, RobotPorts{});
  EXPECT_EQ(c.arms[1].ports.rtde, 31004);
  EXPECT_EQ(c.arms[1].ports.dashboard, 29999);
  EXPECT_EQ(c.arms[1].reverse_port, 50011);
  EXPECT_EQ(c.generation(), ControllerGeneration::Cb3);
  EXPECT_DOUBLE_EQ(c.controlPeriod(), 0.008);
}

TEST_F(UrConfigTest, BadValuesNameTheirField) {
  const json good = doc;
  doc["arms"][1].erase("ur");
  EXPECT_EQ(failingElement(), "arms[1].ur");
  doc = good;
  doc["arms"][0]["ur"]["robot_address"] = "robot.local";
  EXPECT_EQ(failingElement(), "arms[0].ur.robot_address");
  doc = good;
  doc["arms"][0]["ur"].erase("pc_address");
  EXPECT_EQ(failingElement(), "arms[0].ur.pc_address");
  doc = good;
  doc["arms"][1]["ur"]["generation"] = "cb2";
  EXPECT_EQ(failingElement(), "arms[1].ur.generation");
  doc = good;
  doc["arms"][1]["ur"]["generation"] = "e-series";
  EXPECT_EQ(failingElement(), "arms[1].ur.generation");  // one rate for both arms
  doc = good;
  doc["arms"][1]["ur"]["reverse_port"] = 50001;
  EXPECT_EQ(failingElement(), "arms[1].ur.reverse_port");  // the same PC port twice
  doc = good;
  doc["arms"][0]["ur"]["reverse_port"] = 70000;
  EXPECT_EQ(failingElement(), "arms[0].ur.reverse_port");
  doc = good;
  doc["arms"][0]["ur"]["ports"] = {{"rtde", 0}};
  EXPECT_EQ(failingElement(), "arms[0].ur.ports.rtde");
  doc = good;
  doc["arms"][0]["ur"]["ports"] = {{"telnet", 23}};
  EXPECT_EQ(failingElement(), "arms[0].ur.ports.telnet");
  doc = good;
  doc["arms"][0]["ur"]["speed"] = 1;
  EXPECT_EQ(failingElement(), "arms[0].ur.speed");
  doc = good;
  doc["arms"][0]["ur"]["gripper_calibration"] = {
      {"open_count", 200}, {"open_width_m", 0.085}, {"closed_count", 100}, {"closed_width_m", 0.0}};
  EXPECT_EQ(failingElement(), "arms[0].ur.gripper_calibration");
  doc = good;
  doc["arms"][0]["ur"]["reverse_port"] = 0;  // any free port
  EXPECT_EQ(failingElement(), "");
}

}  // namespace
}  // namespace twinsert::ur
