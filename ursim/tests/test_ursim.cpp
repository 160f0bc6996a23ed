// twinsert-ursim over real loopback sockets, driven with raw TcpStream and the shared codecs (the
// PC-side UrCell is tested against the emulator elsewhere). Waits are on the controller's clock
// (UrEmulator::waitForCycle) or on socket reads with deadlines, never sleeps.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "twinsert/core/cell.hpp"
#include "twinsert/protocol/jsonrpc.hpp"
#include "twinsert/protocol/line_decoder.hpp"
#include "twinsert/ur/control_script.hpp"
#include "twinsert/ur/dashboard.hpp"
#include "twinsert/ur/ft300.hpp"
#include "twinsert/ur/reverse_interface.hpp"
#include "twinsert/ur/robotiq.hpp"
#include "twinsert/ur/rtde.hpp"
#include "twinsert/ur/tcp.hpp"
#include "twinsert/ur/ur_config.hpp"
#include "twinsert/ursim/emulator.hpp"

namespace twinsert::ursim {
namespace {

using protocol::Json;
using Clock = std::chrono::steady_clock;

const core::CellDescription& testCell() {
  static const core::CellDescription cell = core::loadCell(std::string(TWINSERT_ASSETS_DIR) + "/cells/dual_ur3.json");
  return cell;
}

struct Sim {
  explicit Sim(EmulatorOptions o = {}) {
    o.free_ports = true;
    o.log = [this](std::string_view line) {
      std::lock_guard l(m);
      logs.emplace_back(line);
    };
    emu = std::make_unique<UrEmulator>(testCell(), std::move(o));
    emu->start();
  }
  ~Sim() { emu->stop(); }
  ur::TcpStream connect(int port, int arm = 0) const {
    ur::TcpStream s;
    const ur::TcpStatus st = ur::TcpStream::connect({emu->address(arm), port}, 2.0, s);
    EXPECT_TRUE(st.ok()) << st.message;
    return s;
  }
  // Runs `cycles` more controller cycles.
  void cycles(std::int64_t n) const { ASSERT_TRUE(emu->waitForCycle(emu->cycleCount() + n, 20.0)); }
  Json state() { return emu->control(Json{{"method", "state"}}); }
  Json arm(int i) { return state()["arms"][static_cast<std::size_t>(i)]; }
  std::mutex m;
  std::vector<std::string> logs;
  std::unique_ptr<UrEmulator> emu;
};

EmulatorOptions running(Pacing pacing = Pacing::Realtime) {
  EmulatorOptions o;
  o.initial_state = InitialRobotState::Running;
  o.pacing = pacing;
  return o;
}

// --- RTDE client side, from the codecs

struct Rtde {
  ur::TcpStream s;
  ur::RtdeDecoder dec;
  std::deque<ur::RtdeEvent> events;
  std::optional<ur::RtdeRecipe> recipe;
  bool closed = false;

  void send(const std::vector<std::uint8_t>& b) { ASSERT_TRUE(s.writeAll(b, 2.0).ok()); }
  // The next package, of `type` if given (others are skipped). nullopt on timeout or close.
  std::optional<ur::RtdePackage> next(std::optional<ur::RtdePackageType> type = {}, double timeout_s = 3.0) {
    const auto deadline = Clock::now() + std::chrono::duration<double>(timeout_s);
    for (;;) {
      while (!events.empty()) {
        ur::RtdeEvent e = events.front();
        events.pop_front();
        if (e.kind != ur::RtdeEvent::Kind::Package) continue;
        if (!type || e.package.type == *type) return e.package;
      }
      const double left = std::chrono::duration<double>(deadline - Clock::now()).count();
      if (left <= 0) return std::nullopt;
      std::array<std::uint8_t, 4096> buf{};
      std::size_t n = 0;
      const ur::TcpStatus st = s.readSome(buf, left, n);
      if (!st.ok()) {
        closed = st.kind != ur::TcpStatus::Kind::Timeout;
        if (closed) return std::nullopt;
        continue;
      }
      std::vector<ur::RtdeEvent> out;
      dec.feed(std::span<const std::uint8_t>(buf.data(), n), out);
      for (auto& e : out) events.push_back(e);
    }
  }
  std::optional<ur::RtdeState> state(double timeout_s = 3.0) {
    auto p = next(ur::RtdePackageType::Data, timeout_s);
    if (!p) return std::nullopt;
    auto r = ur::decodeRtdeState(*p, *recipe);
    EXPECT_TRUE(r.ok()) << r.message;
    return r.value;
  }
  // Text messages until one contains `what`.
  bool waitText(const std::string& what, double timeout_s = 3.0) {
    const auto deadline = Clock::now() + std::chrono::duration<double>(timeout_s);
    while (Clock::now() < deadline) {
      auto p = next(ur::RtdePackageType::TextMessage, std::chrono::duration<double>(deadline - Clock::now()).count());
      if (!p) return false;
      auto t = ur::parseRtdeTextMessage(*p);
      if (t.ok() && t.value->message.find(what) != std::string::npos) return true;
    }
    return false;
  }
};

Rtde startRtde(const Sim& sim, int arm = 0, double hz = 125.0) {
  Rtde r;
  r.s = sim.connect(sim.emu->ports(arm).rtde, arm);
  r.send(ur::encodeRtde(ur::RtdeProtocolVersionRequest{2}));
  auto v = r.next(ur::RtdePackageType::RequestProtocolVersion);
  EXPECT_TRUE(v && ur::parseRtdeProtocolVersionReply(*v).value->accepted);
  const auto names = ur::rtdeStateFieldNames();
  r.send(ur::encodeRtde(ur::RtdeSetupOutputsRequest{hz, names}));
  auto setup = r.next(ur::RtdePackageType::SetupOutputs);
  EXPECT_TRUE(setup.has_value());
  if (setup) {
    auto rec = ur::parseRtdeSetupReply(*setup, ur::RtdePackageType::SetupOutputs, names);
    EXPECT_TRUE(rec.ok()) << rec.message;
    r.recipe = rec.value;
  }
  r.send(ur::encodeRtde(ur::RtdeStartRequest{}));
  auto st = r.next(ur::RtdePackageType::Start);
  EXPECT_TRUE(st && ur::parseRtdeStartReply(*st).value->accepted);
  return r;
}

// --- line protocols

struct Lines {
  ur::TcpStream s;
  protocol::LineDecoder dec{1 << 16};
  std::deque<std::string> lines;
  std::optional<std::string> line(double timeout_s = 3.0) {
    const auto deadline = Clock::now() + std::chrono::duration<double>(timeout_s);
    while (lines.empty()) {
      const double left = std::chrono::duration<double>(deadline - Clock::now()).count();
      if (left <= 0) return std::nullopt;
      std::array<std::uint8_t, 4096> buf{};
      std::size_t n = 0;
      const ur::TcpStatus st = s.readSome(buf, left, n);
      if (!st.ok()) {
        if (st.kind != ur::TcpStatus::Kind::Timeout) return std::nullopt;
        continue;
      }
      std::vector<protocol::DecodedLine> out;
      dec.feed(std::string_view(reinterpret_cast<const char*>(buf.data()), n), out);
      for (auto& l : out) lines.push_back(l.text);
    }
    std::string l = lines.front();
    lines.pop_front();
    return l;
  }
  std::string ask(const std::string& command) {
    EXPECT_TRUE(s.writeAll(command + "\n", 2.0).ok());
    return line().value_or("<nothing>");
  }
};

Lines dashboard(const Sim& sim, int arm = 0) {
  Lines d;
  d.s = sim.connect(sim.emu->ports(arm).dashboard, arm);
  EXPECT_EQ(d.line(), std::string(ur::kDashboardBanner));
  return d;
}

// Robotiq replies come without a newline: a reply is what arrives until the socket is quiet.
struct Gripper {
  ur::TcpStream s;
  std::string ask(const std::string& request) {
    EXPECT_TRUE(s.writeAll(request, 2.0).ok());
    std::string got;
    double wait = 3.0;
    for (;;) {
      std::array<std::uint8_t, 512> buf{};
      std::size_t n = 0;
      if (!s.readSome(buf, wait, n).ok()) break;
      got.append(reinterpret_cast<const char*>(buf.data()), n);
      wait = 0.05;  // the rest of a reply split across reads
    }
    return got;
  }
  int get(const char* var) {
    const auto v = ur::robotiqVarFromName(var);
    const ur::RobotiqCheck c = ur::checkRobotiqGetReply(*v, ask(ur::formatRobotiqGet(*v)));
    EXPECT_TRUE(c.ok()) << c.why;
    return c.value;
  }
};

// --- the PC's reverse side

struct Pc {
  ur::TcpListener listener;
  ur::TcpStream reverse;
  Pc() { EXPECT_TRUE(ur::TcpListener::listen({"127.0.0.1", 0}, listener).ok()); }
  void sendProgram(const Sim& sim, int arm = 0) {
    ur::TcpStream primary = sim.connect(sim.emu->ports(arm).primary, arm);
    ur::ControlScriptParameters p;
    p.pc_address = "127.0.0.1";
    p.reverse_port = listener.endpoint().port;
    ASSERT_TRUE(primary.writeAll(ur::makeControlScript(p), 2.0).ok());
    ASSERT_TRUE(listener.accept(3.0, reverse).ok());
    EXPECT_EQ(reverse.peer().address, sim.emu->address(arm));  // from the robot's address (fact 1)
  }
  void servo(const core::Joint6& q, std::int32_t timeout_ms = 20) {
    const ur::ReverseBuild b = ur::makeReverseMessage(timeout_ms, q, ur::ControlMode::Servoj);
    ASSERT_TRUE(b.ok());
    const auto bytes = ur::encodeReverseMessage(b.message);
    ASSERT_TRUE(reverse.writeAll(std::span<const std::uint8_t>(bytes), 2.0).ok());
  }
  void send(const ur::ReverseMessage& m) {
    const auto bytes = ur::encodeReverseMessage(m);
    ASSERT_TRUE(reverse.writeAll(std::span<const std::uint8_t>(bytes), 2.0).ok());
  }
  // True when the robot closed the reverse socket within the timeout.
  bool closedByRobot(double timeout_s = 3.0) {
    std::array<std::uint8_t, 64> buf{};
    std::size_t n = 0;
    const auto deadline = Clock::now() + std::chrono::duration<double>(timeout_s);
    while (Clock::now() < deadline) {
      const ur::TcpStatus st = reverse.readSome(buf, 0.2, n);
      if (st.kind == ur::TcpStatus::Kind::Closed || st.kind == ur::TcpStatus::Kind::Error) return true;
    }
    return false;
  }
};

// ---------------------------------------------------------------------------------------------

TEST(UrSimRtde, HandshakeBytesAndStateStreamAtTheRate) {
  Sim sim;
  Rtde r;
  r.s = sim.connect(sim.emu->ports(0).rtde);
  r.send(ur::encodeRtde(ur::RtdeProtocolVersionRequest{1}));  // only v2 is accepted
  auto v1 = r.next(ur::RtdePackageType::RequestProtocolVersion);
  ASSERT_TRUE(v1);
  EXPECT_EQ(v1->payload, std::vector<std::uint8_t>{0});
  r.send(ur::encodeRtde(ur::RtdeProtocolVersionRequest{2}));
  auto v2 = r.next(ur::RtdePackageType::RequestProtocolVersion);
  ASSERT_TRUE(v2);
  EXPECT_EQ(v2->payload, std::vector<std::uint8_t>{1});
  r.send(ur::encodeRtde(ur::RtdeUrControlVersionRequest{}));
  auto ver = r.next(ur::RtdePackageType::GetUrControlVersion);
  ASSERT_TRUE(ver);
  const auto version = ur::parseRtdeUrControlVersion(*ver);
  ASSERT_TRUE(version.ok());
  EXPECT_EQ(version.value->major, 3u);
  EXPECT_EQ(version.value->minor, 15u);
  // 62.5 Hz on a 125 Hz controller: every second cycle.
  const auto names = ur::rtdeStateFieldNames();
  r.send(ur::encodeRtde(ur::RtdeSetupOutputsRequest{62.5, names}));
  auto setup = r.next(ur::RtdePackageType::SetupOutputs);
  ASSERT_TRUE(setup);
  EXPECT_EQ(setup->payload[0], 1);  // recipe ids start at 1
  auto rec = ur::parseRtdeSetupReply(*setup, ur::RtdePackageType::SetupOutputs, names);
  ASSERT_TRUE(rec.ok()) << rec.message;
  EXPECT_EQ(*rec.value, ur::rtdeStateRecipe(1));
  r.recipe = rec.value;
  r.send(ur::encodeRtde(ur::RtdeStartRequest{}));
  auto st = r.next(ur::RtdePackageType::Start);
  ASSERT_TRUE(st);
  EXPECT_EQ(st->payload, std::vector<std::uint8_t>{1});
  std::vector<double> t;
  for (int i = 0; i < 10; ++i) {
    auto s = r.state();
    ASSERT_TRUE(s);
    t.push_back(s->timestamp_s);
    EXPECT_EQ(s->robot_mode, ur::RtdeRobotMode::PowerOff);
    EXPECT_EQ(s->safety_mode, ur::RtdeSafetyMode::Normal);
    EXPECT_EQ(s->runtime_state, ur::RtdeRuntimeState::Stopped);
    EXPECT_DOUBLE_EQ(s->speed_scaling, 1.0);
  }
  EXPECT_GT(t.front(), 40.0);  // URCL's boot check (fact 17)
  for (std::size_t i = 1; i < t.size(); ++i) EXPECT_NEAR(t[i] - t[i - 1], 0.016, 1e-9);
  // The TCP pose is the arm's kinematics in its base frame.
  auto s = r.state();
  ASSERT_TRUE(s);
  const core::ArmDescription& arm = testCell().arms[0];
  const core::Pose T = arm.urKinematics().forward(s->actual_q_rad) * arm.T_flange_tcp;
  EXPECT_NEAR((s->actual_tcp_pose_m_rad.head<3>() - T.translation()).norm(), 0.0, 1e-9);
  // Pause stops the stream.
  r.send(ur::encodeRtde(ur::RtdePauseRequest{}));
  ASSERT_TRUE(r.next(ur::RtdePackageType::Pause));
}

TEST(UrSimRtde, BadFrequencyGetsATextMessageAndESeriesStreamsAt500) {
  Sim sim;
  Rtde r;
  r.s = sim.connect(sim.emu->ports(1).rtde, 1);
  const auto names = ur::rtdeStateFieldNames();
  r.send(ur::encodeRtde(ur::RtdeSetupOutputsRequest{500.0, names}));  // CB3: at most 125
  auto text = r.next(ur::RtdePackageType::TextMessage);
  ASSERT_TRUE(text);
  auto t = ur::parseRtdeTextMessage(*text);
  ASSERT_TRUE(t.ok());
  EXPECT_NE(t.value->message.find("125"), std::string::npos) << t.value->message;
  auto setup = r.next(ur::RtdePackageType::SetupOutputs);
  ASSERT_TRUE(setup);
  EXPECT_FALSE(ur::parseRtdeSetupReply(*setup, ur::RtdePackageType::SetupOutputs, names).ok());

  EmulatorOptions e;
  e.generation = ur::ControllerGeneration::ESeries;
  Sim es(e);
  EXPECT_DOUBLE_EQ(es.emu->controlPeriod(), 0.002);
  Rtde r5 = startRtde(es, 0, 500.0);
  auto a = r5.state(), b = r5.state();
  ASSERT_TRUE(a && b);
  EXPECT_NEAR(b->timestamp_s - a->timestamp_s, 0.002, 1e-9);
}

TEST(UrSimRtde, SecondWriterOfAnInputIsInUseAndFramingErrorsClose) {
  Sim sim;
  Rtde a, b;
  a.s = sim.connect(sim.emu->ports(0).rtde);
  b.s = sim.connect(sim.emu->ports(0).rtde);
  const std::vector<std::string> names = {"input_int_register_24", "input_double_register_24"};
  a.send(ur::encodeRtde(ur::RtdeSetupInputsRequest{names}));
  auto ra = a.next(ur::RtdePackageType::SetupInputs);
  ASSERT_TRUE(ra);
  ASSERT_TRUE(ur::parseRtdeSetupReply(*ra, ur::RtdePackageType::SetupInputs, names).ok());
  b.send(ur::encodeRtde(ur::RtdeSetupInputsRequest{{"input_double_register_24"}}));
  auto rb = b.next(ur::RtdePackageType::SetupInputs);
  ASSERT_TRUE(rb);
  const std::vector<std::string> one = {"input_double_register_24"};
  const auto pb = ur::parseRtdeSetupReply(*rb, ur::RtdePackageType::SetupInputs, one);
  EXPECT_EQ(pb.error, ur::RtdeError::VariableInUse);
  // An output recipe cannot be setup as input (NOT_FOUND), and a size field of 1 is fatal.
  const std::vector<std::uint8_t> bad = {0x00, 0x01, 'V'};
  b.send(bad);
  EXPECT_TRUE(b.waitText("framing"));
  EXPECT_FALSE(b.next(std::nullopt, 2.0));
  EXPECT_TRUE(b.closed);
  // Once A leaves, the input is free again.
  a.s.close();
  Rtde c;
  c.s = sim.connect(sim.emu->ports(0).rtde);
  for (int i = 0; i < 100; ++i) {
    c.send(ur::encodeRtde(ur::RtdeSetupInputsRequest{one}));
    auto rc = c.next(ur::RtdePackageType::SetupInputs);
    ASSERT_TRUE(rc);
    if (ur::parseRtdeSetupReply(*rc, ur::RtdePackageType::SetupInputs, one).ok()) return;
    sim.cycles(1);  // A's session is still ending
  }
  FAIL() << "the input stayed in use";
}

TEST(UrSimDashboard, StartUpSequenceAndExactReplies) {
  Sim sim;
  Lines d = dashboard(sim);
  const auto v = ur::parsePolyscopeVersionReply(d.ask("PolyscopeVersion"));
  ASSERT_TRUE(v);
  EXPECT_EQ(v->major, 3);
  EXPECT_EQ(d.ask("robotmode"), "Robotmode: POWER_OFF");
  EXPECT_EQ(d.ask("safetymode"), "Safetymode: NORMAL");
  EXPECT_EQ(d.ask("is in remote control"), "true");
  EXPECT_EQ(d.ask("running"), "Program running: false");
  EXPECT_EQ(d.ask("programState"), "STOPPED <unnamed>");
  EXPECT_EQ(d.ask("load /programs/x.urp"), "Loading program: /programs/x.urp");
  EXPECT_EQ(d.ask("programState"), "STOPPED /programs/x.urp");
  EXPECT_EQ(d.ask("play"), "Failed to execute: play");  // nothing it can run yet
  EXPECT_EQ(d.ask("fly away"), "could not understand: 'fly away'");
  EXPECT_EQ(d.ask("power on"), "Powering on");
  // URCL polls robotmode until IDLE after power on, RUNNING after brake release (fact 19).
  std::string mode;
  for (int i = 0; i < 200 && mode != "Robotmode: IDLE"; ++i) {
    mode = d.ask("robotmode");
    if (mode != "Robotmode: IDLE") {
      EXPECT_EQ(mode, "Robotmode: POWER_ON");
      sim.cycles(5);
    }
  }
  EXPECT_EQ(mode, "Robotmode: IDLE");
  EXPECT_EQ(d.ask("brake release"), "Brake releasing");
  for (int i = 0; i < 200 && mode != "Robotmode: RUNNING"; ++i) {
    mode = d.ask("robotmode");
    if (mode != "Robotmode: RUNNING") sim.cycles(5);
  }
  EXPECT_EQ(mode, "Robotmode: RUNNING");
  EXPECT_EQ(d.ask("stop"), "Stopped");
  EXPECT_EQ(d.ask("close popup"), "closing popup");
  EXPECT_EQ(d.ask("close safety popup"), "closing safety popup");
  EXPECT_EQ(d.ask("unlock protective stop"), "Protective stop releasing");
  EXPECT_EQ(d.ask("power off"), "Powering off");
  EXPECT_EQ(d.ask("robotmode"), "Robotmode: POWER_OFF");
}

TEST(UrSimDashboard, UnlockIsRefusedForFiveSecondsOfControllerTime) {
  EmulatorOptions o = running(Pacing::Lockstep);
  o.idle_time_scale = 10.0;
  Sim sim(o);
  Lines d = dashboard(sim);
  ASSERT_TRUE(sim.emu->control(Json{{"method", "protective_stop"}, {"params", {{"arm", 0}}}}).contains("ok"));
  EXPECT_EQ(d.ask("safetymode"), "Safetymode: PROTECTIVE_STOP");
  EXPECT_EQ(d.ask("robotmode"), "Robotmode: RUNNING");
  const double t_stop = sim.emu->controllerTime();
  EXPECT_EQ(d.ask("unlock protective stop"), std::string(ur::kUnlockRefusalText));
  sim.cycles(static_cast<std::int64_t>(4.5 / sim.emu->controlPeriod()));
  if (sim.emu->controllerTime() - t_stop < 5.0 - 0.05) {
    EXPECT_EQ(d.ask("unlock protective stop"), std::string(ur::kUnlockRefusalText));
  }
  sim.cycles(static_cast<std::int64_t>(0.6 / sim.emu->controlPeriod()));
  EXPECT_EQ(d.ask("unlock protective stop"), "Protective stop releasing");
  EXPECT_EQ(d.ask("safetymode"), "Safetymode: NORMAL");
  EXPECT_EQ(d.ask("safetymode"), "Safetymode: NORMAL");
  // The other arm never stopped.
  Lines d1 = dashboard(sim, 1);
  EXPECT_EQ(d1.ask("safetymode"), "Safetymode: NORMAL");
}

TEST(UrSimGripper, ActivationThenMoveWithObjSequencing) {
  Sim sim;
  Gripper g{sim.connect(sim.emu->ports(0).gripper)};
  EXPECT_EQ(g.get("STA"), 0);
  EXPECT_EQ(g.ask("SET ACT 0\n"), "ack");
  EXPECT_EQ(g.ask("SET ATR 0\n"), "ack");
  EXPECT_EQ(g.ask("GET ACT\nGET STA\n"), "ACT 0\nSTA 0");  // several requests, one joined reply
  EXPECT_EQ(g.ask("SET ACT 1\n"), "ack");
  EXPECT_EQ(g.get("STA"), 1);
  int sta = 1;
  for (int i = 0; i < 300 && sta != 3; ++i) {
    sim.cycles(5);
    sta = g.get("STA");
  }
  EXPECT_EQ(sta, 3);
  EXPECT_EQ(g.get("ACT"), 1);
  // Move to a width: PRE echoes at once and OBJ reads 0 until the twin has the command.
  const ur::GripperCalibration cal;
  const int pos = cal.countFromWidth(0.04);
  const std::vector<ur::RobotiqAssignment> move = {
      {ur::RobotiqVar::Pos, pos}, {ur::RobotiqVar::Spe, 255}, {ur::RobotiqVar::For, 100}, {ur::RobotiqVar::Gto, 1}};
  EXPECT_EQ(g.ask(ur::formatRobotiqSet(move)), "ack");
  EXPECT_EQ(g.ask("GET PRE\nGET OBJ\n"), "PRE " + std::to_string(pos) + "\nOBJ 0");
  int obj = 0;
  for (int i = 0; i < 500 && obj == 0; ++i) {
    sim.cycles(2);
    obj = g.get("OBJ");
  }
  EXPECT_EQ(obj, 3);  // at target, nothing in the hand
  EXPECT_NEAR(g.get("POS"), pos, 1);
  EXPECT_NEAR(sim.arm(0)["gripper"]["width_m"].get<double>(), 0.04, 0.4e-3);
  EXPECT_EQ(g.get("SPE"), 255);
  EXPECT_EQ(g.get("FLT"), 0);
  // During an e-stop a GET answers '?'.
  ASSERT_TRUE(sim.emu->control(Json{{"method", "estop"}, {"params", {{"arm", 0}}}}).contains("ok"));
  EXPECT_EQ(g.ask("GET POS\n"), "POS ?");
}

TEST(UrSimFt300, FramesParseAtTheRateReflectTheTwinAndStall) {
  Sim sim;
  ur::TcpStream ft = sim.connect(sim.emu->ports(1).ft300, 1);
  ur::Ft300Decoder dec;
  std::vector<ur::Ft300Event> ev;
  auto collect = [&](std::int64_t cycles) {
    ev.clear();
    const std::int64_t end = sim.emu->cycleCount() + cycles;
    while (sim.emu->cycleCount() < end) {
      std::array<std::uint8_t, 4096> buf{};
      std::size_t n = 0;
      if (ft.readSome(buf, 0.05, n).ok()) dec.feed(std::string_view(reinterpret_cast<const char*>(buf.data()), n), ev);
    }
  };
  collect(1);   // connected mid-stream
  collect(50);  // 0.4 s of controller time at 100 Hz
  int frames = 0;
  for (const auto& e : ev) {
    ASSERT_EQ(e.kind, ur::Ft300Event::Kind::Wrench);
    ++frames;
  }
  EXPECT_NEAR(frames, 40, 3);
  // The twin's sensor reading, unzeroed (the hanging tool's weight); the twin's FT300 model is
  // noisy, so the mean of the frames is compared with the mean of the twin's readings.
  ASSERT_FALSE(ev.empty());
  core::Vector6d frames_mean = core::Vector6d::Zero(), twin_mean = core::Vector6d::Zero();
  for (const auto& e : ev) frames_mean += e.wrench / static_cast<double>(ev.size());
  for (int k = 0; k < 20; ++k) {
    const Json w = sim.arm(1)["wrench_sensor"];
    for (int i = 0; i < 6; ++i) twin_mean[i] += w[static_cast<std::size_t>(i)].get<double>() / 20.0;
    sim.cycles(1);
  }
  EXPECT_LT((frames_mean - twin_mean).head<3>().norm(), 0.3)
      << frames_mean.transpose() << " vs " << twin_mean.transpose();
  EXPECT_LT((frames_mean - twin_mean).tail<3>().norm(), 0.05);
  EXPECT_GT(frames_mean.head<3>().norm(), 1.0);
  ASSERT_TRUE(sim.emu->control(Json{{"method", "ft.stall"}, {"params", {{"arm", 1}, {"on", true}}}}).contains("ok"));
  collect(25);  // a frame in flight may still come
  collect(25);
  EXPECT_TRUE(ev.empty());
  ASSERT_TRUE(sim.emu->control(Json{{"method", "ft.stall"}, {"params", {{"arm", 1}, {"on", false}}}}).contains("ok"));
  collect(25);
  EXPECT_GE(ev.size(), 15u);
}

TEST(UrSimProgram, ControlScriptConnectsBackAndServojMovesTheJoints) {
  Sim sim(running(Pacing::Lockstep));
  Rtde r = startRtde(sim);
  Pc pc;
  pc.sendProgram(sim);
  auto s = r.state();
  ASSERT_TRUE(s);
  for (int i = 0; i < 20 && s->runtime_state != ur::RtdeRuntimeState::Playing; ++i) s = r.state();
  EXPECT_EQ(s->runtime_state, ur::RtdeRuntimeState::Playing);
  EXPECT_TRUE(ur::isSet(s->robot_status_bits, ur::RtdeRobotStatusBit::ProgramRunning));
  const core::Joint6 q0 = s->actual_q_rad;
  core::Joint6 q = q0;
  // 0.25 rad/s on joint 0, one target per state (lockstep: one cycle per message).
  for (int k = 0; k < 150; ++k) {
    if (k < 100) q[0] += 0.002;
    pc.servo(q);
    s = r.state();
    ASSERT_TRUE(s);
  }
  EXPECT_NEAR(s->actual_q_rad[0] - q0[0], 0.2, 0.01);
  EXPECT_NEAR(s->target_q_rad[0], q[0], 1e-6);
  const auto stats = sim.emu->servoStats(0);
  EXPECT_GE(stats.messages, 150);
  EXPECT_EQ(stats.missed_cycles, 0);
  EXPECT_GT(stats.latency_p50_s, 0.0);
  // STOPPED ends the program and closes the reverse socket.
  pc.send(ur::stopMessage());
  EXPECT_TRUE(pc.closedByRobot());
  for (int i = 0; i < 50 && s->runtime_state != ur::RtdeRuntimeState::Stopped; ++i) s = r.state();
  EXPECT_EQ(s->runtime_state, ur::RtdeRuntimeState::Stopped);
  const Json st = sim.emu->control(Json{{"method", "stats"}});
  EXPECT_TRUE(st.contains("ok"));
  EXPECT_GE(st["arms"][0]["messages"].get<long>(), 150);
}

TEST(UrSimProgram, WatchdogHaltsTheArmWhenMessagesStop) {
  Sim sim(running());
  Rtde r = startRtde(sim);
  Pc pc;
  pc.sendProgram(sim);
  auto s = r.state();
  ASSERT_TRUE(s);
  core::Joint6 q = s->actual_q_rad;
  for (int k = 0; k < 40; ++k) {
    q[1] += 0.002;
    pc.servo(q, 20);
    s = r.state();
    ASSERT_TRUE(s);
  }
  // Silence: after 20 ms of controller time the program stops itself (fact 3).
  EXPECT_TRUE(r.waitText("Socket timed out waiting for command on reverse_socket"));
  EXPECT_TRUE(pc.closedByRobot());
  for (int i = 0; i < 200 && (s->runtime_state != ur::RtdeRuntimeState::Stopped || s->actual_qd_rad_s.norm() > 1e-6);
       ++i)
    s = r.state();
  EXPECT_EQ(s->runtime_state, ur::RtdeRuntimeState::Stopped);
  EXPECT_LT(s->actual_qd_rad_s.norm(), 1e-6);
  EXPECT_EQ(s->safety_mode, ur::RtdeSafetyMode::Normal);
}

TEST(UrSimSafety, JumpGuardIgnoresAndTooFastTargetIsAProtectiveStop) {
  Sim sim(running(Pacing::Lockstep));
  Rtde r = startRtde(sim);
  Pc pc;
  pc.sendProgram(sim);
  auto s = r.state();
  ASSERT_TRUE(s);
  core::Joint6 q = s->actual_q_rad;
  pc.servo(q);
  s = r.state();
  // 0.5 rad in 8 ms is 62 rad/s: over the 20 rad/s guard, ignored (fact 5).
  core::Joint6 far = q;
  far[0] += 0.5;
  pc.servo(far);
  EXPECT_TRUE(r.waitText("speed limit"));
  pc.servo(q);
  s = r.state();
  ASSERT_TRUE(s);
  EXPECT_EQ(s->safety_mode, ur::RtdeSafetyMode::Normal);
  // 0.05 rad in 8 ms is 6.25 rad/s: under the guard, over the UR3's joint speed: protective stop.
  core::Joint6 fast = q;
  fast[0] += 0.05;
  pc.servo(fast);
  EXPECT_TRUE(pc.closedByRobot());
  for (int i = 0; i < 50 && s->safety_mode != ur::RtdeSafetyMode::ProtectiveStop; ++i) s = r.state();
  EXPECT_EQ(s->safety_mode, ur::RtdeSafetyMode::ProtectiveStop);
  EXPECT_TRUE(ur::isSet(s->safety_status_bits, ur::RtdeSafetyStatusBit::ProtectiveStop));
  EXPECT_EQ(s->robot_mode, ur::RtdeRobotMode::Running);
  EXPECT_EQ(s->runtime_state, ur::RtdeRuntimeState::Stopped);
  EXPECT_NEAR(s->actual_q_rad[0], q[0], 0.02);  // it braked, it did not jump
}

TEST(UrSimProgram, OtherProgramsAreRefusedAndStopExternalControl) {
  Sim sim(running(Pacing::Lockstep));
  Rtde r = startRtde(sim);
  Pc pc;
  pc.sendProgram(sim);
  ur::TcpStream primary = sim.connect(sim.emu->secondaryPort(0));
  ASSERT_TRUE(primary.writeAll(std::string("def other():\n  textmsg(\"hi\")\nend\n"), 2.0).ok());
  EXPECT_TRUE(r.waitText("refused"));
  EXPECT_TRUE(pc.closedByRobot());
  // Starting without a running robot is refused as well.
  Lines d = dashboard(sim);
  EXPECT_EQ(d.ask("power off"), "Powering off");
  Pc pc2;
  ur::TcpStream p2 = sim.connect(sim.emu->ports(0).primary);
  ur::ControlScriptParameters params;
  params.reverse_port = pc2.listener.endpoint().port;
  ASSERT_TRUE(p2.writeAll(ur::makeControlScript(params), 2.0).ok());
  EXPECT_TRUE(r.waitText("Cannot start program"));
}

TEST(UrSimFaults, EachFaultDoesWhatItSays) {
  Sim sim(running());
  // drop
  Lines d = dashboard(sim);
  Json r = sim.emu->control(Json{{"method", "drop"}, {"params", {{"arm", 0}, {"socket", "dashboard"}}}});
  ASSERT_TRUE(r.contains("ok")) << r.dump();
  EXPECT_EQ(r["dropped"], 1);
  EXPECT_FALSE(d.line(2.0));
  // split: replies still decode
  ASSERT_TRUE(sim.emu->control(Json{{"method", "split"}, {"params", {{"arm", 0}, {"on", true}}}}).contains("ok"));
  Lines d2 = dashboard(sim);
  EXPECT_EQ(d2.ask("robotmode"), "Robotmode: RUNNING");
  Rtde rs = startRtde(sim);
  ASSERT_TRUE(rs.state());
  ASSERT_TRUE(sim.emu->control(Json{{"method", "split"}, {"params", {{"on", false}}}}).contains("ok"));
  // garbage
  r = sim.emu->control(Json{{"method", "garbage"}, {"params", {{"arm", 0}, {"socket", "dashboard"}, {"bytes", 100}}}});
  ASSERT_TRUE(r.contains("ok")) << r.dump();
  EXPECT_EQ(r["connections"], 1);
  std::size_t got = 0;
  for (;;) {
    std::array<std::uint8_t, 256> buf{};
    std::size_t n = 0;
    if (!d2.s.readSome(buf, 0.5, n).ok()) break;
    got += n;
  }
  EXPECT_EQ(got, 100u);
  // RTDE delay: states come late by at least the delay
  ASSERT_TRUE(
      sim.emu->control(Json{{"method", "rtde.delay"}, {"params", {{"arm", 0}, {"delay_s", 0.3}, {"jitter_s", 0.01}}}})
          .contains("ok"));
  while (rs.state(0.05)) {
  }
  const auto t0 = Clock::now();
  Rtde late = startRtde(sim);
  ASSERT_TRUE(late.state());
  EXPECT_GE(std::chrono::duration<double>(Clock::now() - t0).count(), 0.29);
  ASSERT_TRUE(sim.emu->control(Json{{"method", "rtde.delay"}, {"params", {{"delay_s", 0.0}}}}).contains("ok"));
  // e-stop and release
  Lines d3 = dashboard(sim, 1);
  ASSERT_TRUE(sim.emu->control(Json{{"method", "estop"}, {"params", {{"arm", "right"}}}}).contains("ok"));
  EXPECT_EQ(d3.ask("safetymode"), "Safetymode: ROBOT_EMERGENCY_STOP");
  EXPECT_EQ(d3.ask("robotmode"), "Robotmode: POWER_OFF");
  ASSERT_TRUE(sim.emu->control(Json{{"method", "estop.release"}, {"params", {{"arm", 1}}}}).contains("ok"));
  EXPECT_EQ(d3.ask("safetymode"), "Safetymode: NORMAL");
  EXPECT_EQ(d3.ask("robotmode"), "Robotmode: POWER_OFF");
  // scene.reset: the server's params, the parts' true poses back
  r = sim.emu->control(Json{{"method", "scene.reset"}, {"params", {{"scenario", "square_hole"}, {"seed", 3}}}});
  ASSERT_TRUE(r.contains("ok")) << r.dump();
  ASSERT_EQ(r["parts"].size(), 1u);
  EXPECT_EQ(r["parts"][0]["name"], "hole_block");
  EXPECT_EQ(r["parts"][0]["position"].size(), 3u);
  EXPECT_EQ(r["parts"][0]["quaternion_xyzw"].size(), 4u);
  EXPECT_EQ(r["reset"]["scenario"], "square_hole");
  const Json st = sim.state();
  EXPECT_EQ(st["parts"].size(), 1u);
  EXPECT_EQ(st["arms"].size(), 2u);
  EXPECT_EQ(st["arms"][1]["safety_mode"], "NORMAL");
  // bad scene params are an error, the scene stays
  r = sim.emu->control(Json{{"method", "scene.reset"}, {"params", {{"scenario", "moon"}}}});
  EXPECT_TRUE(r.contains("error"));
  EXPECT_EQ(sim.state()["parts"].size(), 1u);
}

TEST(UrSimControl, HostileInputOnTheControlSocketIsAnsweredWithErrors) {
  Sim sim;
  const ur::TcpEndpoint at = sim.emu->controlEndpoint();
  ASSERT_GT(at.port, 0);
  Lines c;
  ASSERT_TRUE(ur::TcpStream::connect(at, 2.0, c.s).ok());
  auto ask = [&](const std::string& line) {
    EXPECT_TRUE(c.s.writeAll(line + "\n", 2.0).ok());
    const auto reply = c.line();
    if (!reply) return Json();
    const auto p = protocol::parseJson(*reply);
    return p.value.value_or(Json());
  };
  for (const std::string& bad : std::vector<std::string>{
           "garbage", "[]", "42", "{\"method\":5}", "{\"method\":\"nope\"}", "{\"method\":\"drop\",\"params\":[]}",
           "{\"method\":\"drop\",\"params\":{\"socket\":\"x\"}}",
           "{\"method\":\"drop\",\"params\":{\"arm\":7,\"socket\":\"rtde\"}}",
           "{\"method\":\"garbage\",\"params\":{\"socket\":\"rtde\",\"bytes\":5}}",
           "{\"method\":\"rtde.delay\",\"params\":{\"delay_s\":-1}}", "{\"method\":\"state\",\"params\":{\"x\":1}}",
           "{\"method\":\"a\",\"method\":\"b\"}", std::string(100, '[') + std::string(100, ']'),
           "{\"method\":\"scene.reset\",\"params\":{\"seed\":\"x\"}}"}) {
    const Json r = ask(bad);
    EXPECT_TRUE(r.is_object() && r.contains("error")) << bad << " -> " << r.dump();
  }
  const std::string huge(70000, 'x');
  EXPECT_TRUE(ask(huge).contains("error"));
  const Json ok = ask("{\"method\":\"state\",\"id\":7}");
  EXPECT_TRUE(ok.contains("ok")) << ok.dump();
  EXPECT_EQ(ok["id"], 7);
  EXPECT_EQ(sim.emu->control(Json("text"))["error"].is_string(), true);
}

TEST(UrSimConfig, WrittenCellFileNamesTheBoundPorts) {
  Sim sim;
  const std::string in = std::string(TWINSERT_ASSETS_DIR) + "/cells/dual_ur3.json";
  const std::string out = (std::filesystem::temp_directory_path() / "ursim_test_cell.json").string();
  sim.emu->writeCellFile(in, out);
  const core::CellDescription cell = core::loadCell(out);
  const ur::UrCellConfig cfg = ur::loadUrCellConfig(out, cell);
  ASSERT_EQ(cfg.arms.size(), 2u);
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(cfg.arms[static_cast<std::size_t>(i)].ports, sim.emu->ports(i));
    EXPECT_EQ(cfg.arms[static_cast<std::size_t>(i)].robot_address, "127.0.0." + std::to_string(2 + i));
  }
  EXPECT_NE(cfg.arms[0].reverse_port, cfg.arms[1].reverse_port);
  const Json ready = sim.emu->readyInfo();
  EXPECT_EQ(ready["ready"], true);
  EXPECT_EQ(ready["arms"][1]["ports"]["rtde"], sim.emu->ports(1).rtde);
  std::filesystem::remove(out);
}

}  // namespace
}  // namespace twinsert::ursim
