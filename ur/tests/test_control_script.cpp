#include <gtest/gtest.h>

#include <stdexcept>
#include <string>
#include <vector>

#include "twinsert/ur/control_script.hpp"

namespace twinsert::ur {
namespace {

TEST(ControlScript, RoundTripsItsParameters) {
  ControlScriptParameters p;
  p.pc_address = "192.168.1.2";
  p.reverse_port = 50011;
  p.servoj_lookahead_time_s = 0.05;
  p.servoj_gain = 1000.0;
  const std::string program = makeControlScript(p);
  EXPECT_EQ(program.rfind("def twinsertControl():\n", 0), 0u);
  EXPECT_EQ(program.substr(program.size() - 4), "end\n");
  EXPECT_NE(program.find("socket_open(\"192.168.1.2\", 50011, \"reverse_socket\")"), std::string::npos);
  // The watchdog (fact 3) and the jump guard (fact 5) are in the program.
  EXPECT_NE(program.find("stopj(4.0)\n      halt"), std::string::npos);
  EXPECT_NE(program.find("JOINT_IGNORE_SPEED = 20"), std::string::npos);
  const ControlScriptParse r = parseControlScript(program);
  ASSERT_TRUE(r.ok()) << r.error;
  EXPECT_EQ(*r.parameters, p);
}

TEST(ControlScript, RefusesBadParameters) {
  ControlScriptParameters p;
  p.pc_address = "pc.local";
  EXPECT_THROW(makeControlScript(p), std::invalid_argument);
  p = {};
  p.reverse_port = 0;
  EXPECT_THROW(makeControlScript(p), std::invalid_argument);
  p = {};
  p.servoj_gain = 50.0;
  EXPECT_THROW(makeControlScript(p), std::invalid_argument);
  p = {};
  p.servoj_lookahead_time_s = 0.5;
  EXPECT_THROW(makeControlScript(p), std::invalid_argument);
}

TEST(ControlScript, OtherProgramsAreNotOurs) {
  EXPECT_FALSE(parseControlScript("def externalControl():\n  textmsg(\"hi\")\nend\n").ok());
  EXPECT_FALSE(parseControlScript("").ok());
  std::string program = makeControlScript({});
  std::string no_socket = program;
  no_socket.replace(no_socket.find("socket_open"), 11, "socket_shut");
  EXPECT_FALSE(parseControlScript(no_socket).ok());
  std::string bad_port = program;
  bad_port.replace(bad_port.find("50001"), 5, "99999");
  const ControlScriptParse r = parseControlScript(bad_port);
  EXPECT_FALSE(r.ok());
  EXPECT_NE(r.error.find("reverse_port"), std::string::npos) << r.error;
}

TEST(ProgramReceiver, FindsProgramsAndCommandsSplitAtEveryByte) {
  const std::string program = makeControlScript({});
  const std::string stream = "stop program\n" + program + "\n" + program;
  for (std::size_t split = 0; split <= stream.size(); ++split) {
    ProgramReceiver rx;
    std::vector<PrimaryEvent> out;
    rx.feed(std::string_view(stream).substr(0, split), out);
    rx.feed(std::string_view(stream).substr(split), out);
    ASSERT_EQ(out.size(), 3u) << "split at " << split;
    EXPECT_EQ(out[0].kind, PrimaryEvent::Kind::Command);
    EXPECT_EQ(out[0].text, "stop program");
    EXPECT_EQ(out[1].kind, PrimaryEvent::Kind::Program);
    EXPECT_EQ(out[1].text, program);
    EXPECT_EQ(out[2].text, program);
    EXPECT_EQ(rx.pending(), 0u);
  }
}

TEST(ProgramReceiver, AnOversizeProgramIsReportedOnceAndSkipped) {
  ProgramReceiver rx;
  std::vector<PrimaryEvent> out;
  std::string big = "def flood():\n";
  const std::string line(1000, 'x');
  while (big.size() < kMaxProgramBytes + 5000) big += line + "\n";
  big += "end\n";
  rx.feed(big, out);
  rx.feed(makeControlScript({}), out);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0].kind, PrimaryEvent::Kind::Oversize);
  EXPECT_EQ(out[1].kind, PrimaryEvent::Kind::Program);
  // A line without a newline never holds more than a program's bound.
  ProgramReceiver endless;
  endless.feed(std::string(3 * kMaxProgramBytes, 'y'), out);
  EXPECT_LE(endless.pending(), kMaxProgramBytes);
}

}  // namespace
}  // namespace twinsert::ur
