// The trace's one format: JSON samples (job.trace, the journal) and the CSV export.
#include "twinsert/compliance/trace.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <sstream>
#include <string>

namespace twinsert::compliance {
namespace {

TraceSample sample() {
  TraceSample s{};
  s.t_s = 0.123456789012;
  s.phase = Phase::SpiralSearch;
  s.p_world_tcp = Eigen::Vector3d(0.1, -0.2, 1.3);
  s.q_world_tcp = Eigen::Vector4d(0.0, 0.0, std::sqrt(0.5), std::sqrt(0.5));
  s.p_world_command = Eigen::Vector3d(0.1000001, -0.2, 1.2999);
  s.wrench_sensor << 1.5, -2.25, 8.125, 0.01, -0.02, 0.003;
  s.force_world = Eigen::Vector3d(-1.5, 2.25, -8.125);
  return s;
}

TEST(Trace, EveryPhaseHasANameThatParsesBack) {
  for (const Phase p : {Phase::Idle, Phase::LinearSearch, Phase::SpiralSearch, Phase::Impedance, Phase::Retract,
                        Phase::Succeeded, Phase::Failed, Phase::Stopped}) {
    ASSERT_TRUE(parsePhase(phaseName(p)).has_value()) << phaseName(p);
    EXPECT_EQ(*parsePhase(phaseName(p)), p);
  }
  EXPECT_FALSE(parsePhase("spiralling").has_value());
  EXPECT_FALSE(parsePhase("").has_value());
}

TEST(Trace, AJsonSampleRoundTripsExactlyThroughItsText) {
  const TraceSample s = sample();
  const nlohmann::json j = traceSampleToJson(s);
  EXPECT_EQ(j["phase"], "spiral");
  for (const char* key : {"t", "phase", "p", "q", "p_cmd", "wrench", "force_world"})
    EXPECT_TRUE(j.contains(key)) << key;
  const TraceSample back = traceSampleFromJson(nlohmann::json::parse(j.dump()));
  EXPECT_EQ(back.t_s, s.t_s);
  EXPECT_EQ(back.phase, s.phase);
  EXPECT_EQ(back.p_world_tcp, s.p_world_tcp);
  EXPECT_EQ(back.q_world_tcp, s.q_world_tcp);
  EXPECT_EQ(back.p_world_command, s.p_world_command);
  EXPECT_EQ(back.wrench_sensor, s.wrench_sensor);
  EXPECT_EQ(back.force_world, s.force_world);
}

TEST(Trace, AMalformedSampleIsRefusedNamingTheKey) {
  const nlohmann::json good = traceSampleToJson(sample());
  auto refused = [](const nlohmann::json& j, const std::string& key) {
    try {
      (void)traceSampleFromJson(j);
      ADD_FAILURE() << "accepted " << j.dump();
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
    }
  };
  for (const char* key : {"t", "phase", "p", "q", "p_cmd", "wrench", "force_world"}) {
    nlohmann::json j = good;
    j.erase(key);
    refused(j, key);
  }
  nlohmann::json j = good;
  j["phase"] = "spiralling";
  refused(j, "spiralling");
  j = good;
  j["q"] = {0.0, 0.0, 1.0};
  refused(j, "\"q\"");
  j = good;
  j["wrench"][2] = "8";
  refused(j, "\"wrench\"");
  refused(nlohmann::json::array(), "object");
}

TEST(Trace, TheCsvHasOneColumnPerNumberNamedAfterTheJsonKeys) {
  std::ostringstream out;
  writeTraceCsv({sample(), sample()}, out);
  const std::string text = out.str();
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 3);
  const std::string header = text.substr(0, text.find('\n'));
  EXPECT_EQ(header,
            "t,phase,p_x,p_y,p_z,q_x,q_y,q_z,q_w,p_cmd_x,p_cmd_y,p_cmd_z,wrench_fx,wrench_fy,wrench_fz,wrench_mx,"
            "wrench_my,wrench_mz,force_world_x,force_world_y,force_world_z");
  const std::string row = text.substr(header.size() + 1, text.find('\n', header.size() + 1) - header.size() - 1);
  EXPECT_EQ(std::count(row.begin(), row.end(), ','), std::count(header.begin(), header.end(), ','));
  EXPECT_EQ(row.rfind("0.123456789,spiral,0.1,-0.2,1.3,", 0), 0u) << row;
}

}  // namespace
}  // namespace twinsert::compliance
