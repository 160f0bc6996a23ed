#include <gtest/gtest.h>

#include <array>
#include <string>
#include <vector>

#include "fake_robot.hpp"
#include "twinsert/ur/clients.hpp"
#include "twinsert/ur/rtde_client.hpp"

namespace twinsert::ur {
namespace {

using testing::FakeRobot;
using testing::readExactly;
using testing::readLine;

std::vector<std::uint8_t> asBytes(const std::string& s) { return {s.begin(), s.end()}; }

// Reads one RTDE package (header and payload) from the client.
RtdePackage readPackage(TcpStream& s) {
  const std::string head = readExactly(s, 3);
  if (head.size() < 3) return {};
  const std::size_t size = (static_cast<unsigned char>(head[0]) << 8) | static_cast<unsigned char>(head[1]);
  const std::string body = readExactly(s, size - 3);
  RtdePackage p;
  p.type = static_cast<RtdePackageType>(static_cast<unsigned char>(head[2]));
  p.payload.assign(body.begin(), body.end());
  return p;
}

// Answers the handshake like a CB3 controller; `on_setup` may replace the setup reply.
void serveHandshake(TcpStream& s,
                    const std::function<std::vector<std::uint8_t>(const RtdeSetupOutputsRequest&)>& on_setup) {
  ASSERT_EQ(readPackage(s).type, RtdePackageType::RequestProtocolVersion);
  ASSERT_TRUE(s.writeAll(encodeRtde(RtdeProtocolVersionReply{true}), 1.0).ok());
  ASSERT_EQ(readPackage(s).type, RtdePackageType::GetUrControlVersion);
  ASSERT_TRUE(s.writeAll(encodeRtde(RtdeUrControlVersion{3, 15, 7, 106331}), 1.0).ok());
  const auto setup = parseRtdeSetupOutputsRequest(readPackage(s));
  ASSERT_TRUE(setup.ok());
  ASSERT_TRUE(s.writeAll(on_setup(*setup.value), 1.0).ok());
}

std::vector<std::uint8_t> acceptSetup(const RtdeSetupOutputsRequest& r) {
  return encodeRtde(answerRtdeSetup(RtdePackageType::SetupOutputs, 1, r.names).reply);
}

TEST(RtdeClient, HandshakesAndFollowsTheStateStream) {
  FakeRobot robot([](TcpStream& s) {
    serveHandshake(s, acceptSetup);
    ASSERT_EQ(readPackage(s).type, RtdePackageType::Start);
    std::vector<std::uint8_t> bytes = encodeRtde(RtdeStartReply{true});
    for (int k = 0; k < 3; ++k) {
      RtdeState st;
      st.timestamp_s = 42.0 + 0.008 * k;
      st.actual_q_rad[0] = 0.1 * k;
      st.robot_mode = RtdeRobotMode::Running;
      const auto d = encodeRtdeState(1, st);
      bytes.insert(bytes.end(), d.begin(), d.end());
    }
    // Everything in one write, the start reply and three packages: none may be lost.
    ASSERT_TRUE(s.writeAll(bytes, 1.0).ok());
    readExactly(s, 1, 5.0);  // until the client goes
  });
  RtdeClient c;
  ASSERT_EQ(c.connect(robot.endpoint()), "");
  EXPECT_TRUE(c.controllerVersion().isCb3());
  EXPECT_DOUBLE_EQ(c.frequencyHz(), 125.0);
  std::uint64_t seq = 0;
  for (int k = 0; k < 3; ++k) {
    const auto s = c.waitForState(seq, 2.0);
    ASSERT_TRUE(s) << c.lostReason();
    seq = s->sequence;
    if (seq == 3) {
      EXPECT_DOUBLE_EQ(s->state.actual_q_rad[0], 0.2);
      break;
    }
  }
  EXPECT_EQ(seq, 3u);
  EXPECT_FALSE(c.waitForState(seq, 0.02));  // no fourth package
  c.disconnect();
  EXPECT_FALSE(c.connected());
}

TEST(RtdeClient, NotFoundIsANamedError) {
  FakeRobot robot([](TcpStream& s) {
    serveHandshake(s, [](const RtdeSetupOutputsRequest& r) {
      RtdeSetupReply reply;
      reply.recipe_id = 0;
      for (const auto& n : r.names) reply.types.push_back(n == "target_speed_fraction" ? "NOT_FOUND" : "DOUBLE");
      return encodeRtde(reply);
    });
  });
  RtdeClient c;
  const std::string why = c.connect(robot.endpoint());
  EXPECT_NE(why.find("variable_not_found"), std::string::npos) << why;
  EXPECT_NE(why.find("target_speed_fraction"), std::string::npos) << why;
  EXPECT_FALSE(c.connected());
}

TEST(RtdeClient, ATextMessageInPlaceOfAReplyIsTheControllersRefusal) {
  FakeRobot robot([](TcpStream& s) {
    serveHandshake(s, [](const RtdeSetupOutputsRequest&) {
      return encodeRtde(RtdeTextMessage{"frequency too high", "RTDE", 3});
    });
  });
  RtdeClient c;
  const std::string why = c.connect(robot.endpoint());
  EXPECT_NE(why.find("frequency too high"), std::string::npos) << why;
}

TEST(RtdeClient, AFramingErrorEndsTheStreamWithItsReason) {
  FakeRobot robot([](TcpStream& s) {
    serveHandshake(s, acceptSetup);
    readPackage(s);
    std::vector<std::uint8_t> bytes = encodeRtde(RtdeStartReply{true});
    bytes.insert(bytes.end(), {0x00, 0x01, 0x55});  // size 1: impossible
    ASSERT_TRUE(s.writeAll(bytes, 1.0).ok());
    readExactly(s, 1, 5.0);
  });
  RtdeClient c;
  ASSERT_EQ(c.connect(robot.endpoint()), "");
  EXPECT_FALSE(c.waitForState(0, 5.0));
  EXPECT_FALSE(c.connected());
  EXPECT_NE(c.lostReason().find("framing"), std::string::npos) << c.lostReason();
}

TEST(RtdeClient, ASilentControllerTimesOut) {
  FakeRobot robot([](TcpStream& s) { readExactly(s, 1000, 3.0); });
  RtdeClient c;
  RtdeClientOptions o;
  o.handshake_timeout_s = 0.1;
  const std::string why = c.connect(robot.endpoint(), o);
  EXPECT_NE(why.find("no reply"), std::string::npos) << why;
}

TEST(DashboardClient, ReadsTheBannerAndChecksReplies) {
  FakeRobot robot([](TcpStream& s) {
    ASSERT_TRUE(s.writeAll(formatDashboardBanner(), 1.0).ok());
    EXPECT_EQ(readLine(s), "power on");
    ASSERT_TRUE(s.writeAll(std::string_view("Powering on\n"), 1.0).ok());
    EXPECT_EQ(readLine(s), "robotmode");
    // The reply split in two writes.
    ASSERT_TRUE(s.writeAll(std::string_view("Robotmode: RUN"), 1.0).ok());
    ASSERT_TRUE(s.writeAll(std::string_view("NING\n"), 1.0).ok());
    EXPECT_EQ(readLine(s), "unlock protective stop");
    ASSERT_TRUE(s.writeAll(formatUnlockRefusal(), 1.0).ok());
    EXPECT_EQ(readLine(s), "brake release");
  });
  DashboardClient d;
  ASSERT_EQ(d.connect(robot.endpoint(), 1.0), "");
  EXPECT_TRUE(d.request(DashboardCommand::PowerOn, 1.0).ok());
  const DashboardReply mode = d.request(DashboardCommand::RobotMode, 1.0);
  ASSERT_TRUE(mode.ok()) << mode.why;
  EXPECT_EQ(mode.robot_mode, core::RobotMode::Running);
  EXPECT_EQ(d.request(DashboardCommand::UnlockProtectiveStop, 1.0).error, DashboardError::UnlockTooSoon);
  // The fake closes after reading the last command: no reply is a named failure, not a hang.
  const DashboardReply gone = d.request(DashboardCommand::BrakeRelease, 2.0);
  EXPECT_FALSE(gone.ok());
  EXPECT_NE(gone.why.find("no reply"), std::string::npos) << gone.why;
  EXPECT_FALSE(d.connected());
}

TEST(DashboardClient, AWrongBannerIsRefused) {
  FakeRobot robot([](TcpStream& s) {
    ASSERT_TRUE(s.writeAll(std::string_view("SSH-2.0-OpenSSH_9.2\n"), 1.0).ok());
    readLine(s, 2.0);
  });
  DashboardClient d;
  const std::string why = d.connect(robot.endpoint(), 1.0);
  EXPECT_NE(why.find("banner"), std::string::npos) << why;
}

TEST(RobotiqClient, TakesRepliesWithAndWithoutNewline) {
  FakeRobot robot([](TcpStream& s) {
    EXPECT_EQ(readLine(s), "SET POS 128 SPE 255 FOR 150 GTO 1");
    ASSERT_TRUE(s.writeAll(std::string_view("ack"), 1.0).ok());
    EXPECT_EQ(readLine(s), "GET POS");
    ASSERT_TRUE(s.writeAll(std::string_view("POS 128"), 1.0).ok());
    EXPECT_EQ(readLine(s), "GET OBJ");
    ASSERT_TRUE(s.writeAll(std::string_view("OBJ 2\n"), 1.0).ok());
    EXPECT_EQ(readLine(s), "GET STA");
    ASSERT_TRUE(s.writeAll(std::string_view("STA ?"), 1.0).ok());
    EXPECT_EQ(readLine(s), "GET PRE");
    ASSERT_TRUE(s.writeAll(std::string_view("ack"), 1.0).ok());
    readLine(s, 2.0);
  });
  RobotiqClient g;
  ASSERT_EQ(g.connect(robot.endpoint(), 1.0), "");
  const RobotiqAssignment set[] = {
      {RobotiqVar::Pos, 128}, {RobotiqVar::Spe, 255}, {RobotiqVar::For, 150}, {RobotiqVar::Gto, 1}};
  EXPECT_TRUE(g.set(set, 1.0).ok());
  const RobotiqCheck pos = g.get(RobotiqVar::Pos, 1.0);
  ASSERT_TRUE(pos.ok()) << pos.why;
  EXPECT_EQ(pos.value, 128);
  EXPECT_EQ(g.get(RobotiqVar::Obj, 1.0).value, 2);
  EXPECT_EQ(g.get(RobotiqVar::Sta, 1.0).error, RobotiqError::Unavailable);
  EXPECT_EQ(g.get(RobotiqVar::Pre, 1.0).error, RobotiqError::UnexpectedReply);
}

TEST(RobotiqClient, SpeedAndForceCountsSpanTheDatasheetRanges) {
  EXPECT_EQ(robotiqSpeedCount(0.02), 0);
  EXPECT_EQ(robotiqSpeedCount(0.15), 255);
  EXPECT_EQ(robotiqSpeedCount(1.0), 255);
  EXPECT_EQ(robotiqForceCount(20.0), 0);
  EXPECT_EQ(robotiqForceCount(235.0), 255);
  for (int c = 0; c <= 255; ++c) {
    EXPECT_EQ(robotiqSpeedCount(robotiqSpeedFromCount(c)), c);
    EXPECT_EQ(robotiqForceCount(robotiqForceFromCount(c)), c);
  }
  EXPECT_THROW(robotiqSpeedCount(std::nan("")), std::invalid_argument);
}

TEST(Ft300Client, KeepsTheLatestWrenchFromAStreamSplitAnywhere) {
  FakeRobot robot([](TcpStream& s) {
    std::string stream;
    for (int k = 1; k <= 20; ++k) {
      core::Vector6d w;
      w << k, -k, 2.0 * k, 0.1 * k, 0.0, -0.5;
      stream += formatFt300Frame(w);
    }
    stream += "(1 , 2 , x , 4 , 5 , 6)";  // one bad frame, counted and skipped
    core::Vector6d last;
    last << 7.5, 0, 0, 0, 0, 0.25;
    stream += formatFt300Frame(last);
    for (std::size_t i = 0; i < stream.size(); i += 7)
      ASSERT_TRUE(s.writeAll(std::string_view(stream).substr(i, 7), 1.0).ok());
    readExactly(s, 1, 5.0);
  });
  Ft300Client ft;
  ASSERT_EQ(ft.connect(robot.endpoint(), 1.0), "");
  Ft300Client::Reading r;
  const auto start = std::chrono::steady_clock::now();
  while ((r = ft.latest()).frames < 21 && std::chrono::steady_clock::now() - start < std::chrono::seconds(5))
    std::this_thread::yield();
  EXPECT_EQ(r.frames, 21u);
  EXPECT_EQ(r.malformed, 1u);
  EXPECT_DOUBLE_EQ(r.wrench[0], 7.5);
  EXPECT_DOUBLE_EQ(r.wrench[5], 0.25);
}

TEST(ReverseServer, SendsMessagesToTheProgramAndNoticesItLeave) {
  ReverseServer server;
  ASSERT_EQ(server.listen({"127.0.0.1", 0}), "");
  EXPECT_FALSE(server.send(keepaliveMessage(), 0.1));  // nobody connected: nothing sent
  TcpStream program;
  ASSERT_TRUE(TcpStream::connect(server.endpoint(), 1.0, program).ok());
  ASSERT_TRUE(server.waitForConnection(0, 5.0));
  core::Joint6 q;
  q << 0.1, -1.2, 1.3, -0.4, 0.5, -3.0;
  const ReverseBuild m = makeReverseMessage(32, q, ControlMode::Servoj);
  ASSERT_TRUE(m.ok());
  ASSERT_TRUE(server.send(m.message, 0.1));
  const std::string bytes = readExactly(program, kReverseMessageBytes);
  const ReverseDecode d = decodeReverseMessage(asBytes(bytes));
  ASSERT_TRUE(d.ok());
  EXPECT_EQ(d.message, m.message);
  program.close();
  bool sent = true;
  for (int i = 0; i < 100 && sent; ++i) sent = server.send(m.message, 0.1);
  EXPECT_FALSE(sent);
  EXPECT_FALSE(server.robotConnected());
}

}  // namespace
}  // namespace twinsert::ur
