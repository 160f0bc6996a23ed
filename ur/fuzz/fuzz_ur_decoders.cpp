// libFuzzer target: arbitrary bytes through every decoder of the UR cell's protocols (RTDE, the
// reverse interface, dashboard, Robotiq, FT300, and the primary port's program receiver), the way a
// broken or hostile controller, gripper or sensor would send them. The first byte picks the
// protocol, the rest is the stream, fed in three pieces (a decoder must not care where a read
// ends). Any crash, sanitizer report, exception from a decoder, or buffer beyond its stated bound
// is a bug.
#include <cstdint>
#include <cstdlib>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "twinsert/protocol/line_decoder.hpp"
#include "twinsert/ur/control_script.hpp"
#include "twinsert/ur/dashboard.hpp"
#include "twinsert/ur/ft300.hpp"
#include "twinsert/ur/reverse_interface.hpp"
#include "twinsert/ur/robotiq.hpp"
#include "twinsert/ur/rtde.hpp"

using namespace twinsert::ur;
namespace protocol = twinsert::protocol;

namespace {

void check(bool invariant) {
  if (!invariant) std::abort();
}

// Every parser a client or the emulator would apply to a package of this type.
void parsePackage(const RtdePackage& p) {
  (void)parseRtdeProtocolVersionRequest(p);
  (void)parseRtdeUrControlVersionRequest(p);
  (void)parseRtdeSetupOutputsRequest(p);
  (void)parseRtdeSetupInputsRequest(p);
  (void)parseRtdeStartRequest(p);
  (void)parseRtdePauseRequest(p);
  (void)parseRtdeProtocolVersionReply(p);
  (void)parseRtdeUrControlVersion(p);
  (void)parseRtdeStartReply(p);
  (void)parseRtdePauseReply(p);
  (void)parseRtdeTextMessage(p);
  static const std::vector<std::string> names = rtdeStateFieldNames();
  (void)parseRtdeSetupReply(p, RtdePackageType::SetupOutputs, names);
  const auto state = decodeRtdeState(p, rtdeStateRecipe(1));
  check(state.ok() == state.value.has_value());
}

void fuzzRtde(std::span<const std::uint8_t> bytes) {
  RtdeDecoder decoder;
  std::vector<RtdeEvent> events;
  const std::size_t a = bytes.size() / 3, b = 2 * bytes.size() / 3;
  for (auto piece : {bytes.subspan(0, a), bytes.subspan(a, b - a), bytes.subspan(b)}) {
    decoder.feed(piece, events);
    check(decoder.pending() <= decoder.maxPackageBytes());
  }
  for (const RtdeEvent& e : events) {
    if (e.kind == RtdeEvent::Kind::Package) parsePackage(e.package);
  }
}

void fuzzReverse(std::span<const std::uint8_t> bytes) {
  ReverseDecoder decoder;
  std::vector<ReverseDecode> messages;
  decoder.feed(bytes.subspan(0, bytes.size() / 2), messages);
  decoder.feed(bytes.subspan(bytes.size() / 2), messages);
  check(decoder.pending() < kReverseMessageBytes);
  for (const ReverseDecode& m : messages) {
    if (!m.ok()) continue;
    // What decodes re-encodes to the same 32 bytes.
    const ReverseBytes again = encodeReverseMessage(m.message);
    check(decodeReverseMessage(again).message.scaled_values == m.message.scaled_values);
  }
}

std::vector<std::string> lines(std::string_view text, protocol::LineDecoder decoder) {
  std::vector<protocol::DecodedLine> decoded;
  decoder.feed(text.substr(0, text.size() / 2), decoded);
  decoder.feed(text.substr(text.size() / 2), decoded);
  check(decoder.pending() <= decoder.maxLineBytes());
  std::vector<std::string> out;
  for (auto& d : decoded)
    if (d.kind == protocol::DecodedLine::Kind::Line) out.push_back(std::move(d.text));
  if (auto rest = decoder.flush()) out.push_back(std::move(*rest));
  return out;
}

void fuzzDashboard(std::string_view text) {
  for (const std::string& line : lines(text, makeDashboardLineDecoder())) {
    for (int c = 0; c <= static_cast<int>(DashboardCommand::PolyscopeVersion); ++c)
      (void)checkDashboardReply(static_cast<DashboardCommand>(c), line, "prog.urp");
    (void)parseDashboardCommand(line);
    (void)parsePolyscopeVersionReply(line);
  }
}

void fuzzRobotiq(std::string_view text) {
  for (const std::string& line : lines(text, makeRobotiqLineDecoder())) {
    (void)parseRobotiqReply(line);
    (void)checkRobotiqSetReply(line);
    (void)checkRobotiqGetReply(RobotiqVar::Pos, line);
    (void)parseRobotiqRequest(line);
  }
}

void fuzzFt300(std::string_view text) {
  Ft300Decoder decoder;
  std::vector<Ft300Event> events;
  decoder.feed(text.substr(0, text.size() / 2), events);
  decoder.feed(text.substr(text.size() / 2), events);
  check(decoder.pending() <= kFt300MaxFrameBytes);
  for (const Ft300Event& e : events)
    if (e.kind == Ft300Event::Kind::Wrench) check(e.wrench.allFinite());
}

// The primary port as the emulator reads it: programs split out of the stream, each recognised
// or refused.
void fuzzPrimary(std::string_view text) {
  ProgramReceiver rx;
  std::vector<PrimaryEvent> events;
  rx.feed(text.substr(0, text.size() / 3), events);
  rx.feed(text.substr(text.size() / 3), events);
  check(rx.pending() <= 2 * kMaxProgramBytes);
  for (const PrimaryEvent& e : events)
    if (e.kind == PrimaryEvent::Kind::Program) (void)parseControlScript(e.text);
  (void)parseControlScript(text);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const std::span<const std::uint8_t> bytes(data + 1, size - 1);
  const std::string_view text(reinterpret_cast<const char*>(data + 1), size - 1);
  try {
    switch (data[0] % 6) {
      case 0:
        fuzzRtde(bytes);
        break;
      case 1:
        fuzzReverse(bytes);
        break;
      case 2:
        fuzzDashboard(text);
        break;
      case 3:
        fuzzRobotiq(text);
        break;
      case 4:
        fuzzPrimary(text);
        break;
      default:
        fuzzFt300(text);
        break;
    }
  } catch (...) {
    std::abort();  // decoders and parsers never throw on input
  }
  return 0;
}
