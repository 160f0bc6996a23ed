#include <gtest/gtest.h>

#include "twinsert/core/cell.hpp"
#include "twinsert/server/insert_request.hpp"

namespace twinsert::server {
namespace {

using protocol::Json;
using protocol::ParamReader;
using protocol::ProtocolError;

const core::CellDescription& cell() {
  static const core::CellDescription c = core::loadCell(TWINSERT_ASSETS_DIR "/cells/dual_ur3.json");
  return c;
}
const std::string kParts = TWINSERT_ASSETS_DIR "/parts";

InsertSpec parse(const Json& j) { return parseInsertRequest(ParamReader(j), cell(), kParts); }

TEST(InsertRequest, StrategyIsChosenByNameOrThroughTheParameterTable) {
  EXPECT_EQ(parse(Json{{"arm", "right"}, {"assembly", "usb_a"}}).parameters.strategy, compliance::Strategy::Paper);
  EXPECT_EQ(parse(Json{{"arm", "right"}, {"assembly", "usb_a"}, {"strategy", "guided"}}).parameters.strategy,
            compliance::Strategy::Guided);
  EXPECT_EQ(
      parse(Json{{"arm", "right"}, {"assembly", "rj45"}, {"parameters", {{"strategy", "guided"}}}}).parameters.strategy,
      compliance::Strategy::Guided);
  try {
    parse(Json{{"arm", "right"}, {"assembly", "usb_a"}, {"strategy", "blind"}});
    FAIL() << "an unknown strategy must be refused";
  } catch (const ProtocolError& e) {
    EXPECT_NE(std::string(e.what()).find("strategy"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("guided"), std::string::npos) << "names the known ones: " << e.what();
  }
  EXPECT_THROW(
      parse(Json{
          {"arm", "right"}, {"assembly", "usb_a"}, {"strategy", "paper"}, {"parameters", {{"strategy", "guided"}}}}),
      ProtocolError);
  const Json j = insertionParametersToJson(
      parse(Json{{"arm", "right"}, {"assembly", "usb_a"}, {"strategy", "guided"}}).parameters);
  EXPECT_EQ(j["strategy"], "guided");
  EXPECT_TRUE(j.contains("guided_search_speed_mps"));
}

}  // namespace
}  // namespace twinsert::server
