// The control requests: fault injection, scene reset, state and stats (docs/ursim.md lists them).
// Every request is answered {"ok":true,...} or {"error":"..."}; nothing a client sends may throw
// out of control().
#include <Eigen/Geometry>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <stdexcept>

#include "emulator_impl.hpp"
#include "twinsert/ur/modes.hpp"
#include "twinsert/ur/robotiq.hpp"

namespace twinsert::ursim {

namespace {

using protocol::Json;
using protocol::ParamReader;

Json vec(const Eigen::VectorXd& v) {
  Json a = Json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) a.push_back(v[i]);
  return a;
}

std::string_view programStateName(ProgramState s) {
  switch (s) {
    case ProgramState::None:
      return "stopped";
    case ProgramState::Connecting:
      return "connecting";
    case ProgramState::Running:
      return "running";
    case ProgramState::Paused:
      return "paused";
  }
  return "unknown";
}

Json statsJson(const ServoTimingStats& s) {
  return Json{{"messages", s.messages},
              {"cycles", s.cycles},
              {"missed_cycles", s.missed_cycles},
              {"interval_s", {{"p50", s.interval_p50_s}, {"p99", s.interval_p99_s}, {"max", s.interval_max_s}}},
              {"latency_s", {{"p50", s.latency_p50_s}, {"p99", s.latency_p99_s}, {"max", s.latency_max_s}}}};
}

}  // namespace

Json UrEmulator::Impl::partPoses() const {
  std::vector<server::PartPose> poses;
  backend->truePartPoses(poses);
  Json out = Json::array();
  for (const auto& p : poses) {
    const Eigen::Quaterniond q(p.T_world_part.linear());
    out.push_back(Json{{"name", p.name},
                       {"position", vec(p.T_world_part.translation())},
                       {"quaternion_xyzw", Json::array({q.x(), q.y(), q.z(), q.w()})}});
  }
  return out;
}

Json UrEmulator::Impl::stateJson() {
  return runOnCycle([this] {
    Json parts = partPoses();
    std::lock_guard l(m);
    Json arms_json = Json::array();
    for (const auto& ap : arms) {
      const ArmCtl& a = *ap;
      const ur::GripperCalibration cal = a.cfg.gripper_calibration;
      arms_json.push_back(Json{
          {"name", a.cfg.arm},
          {"q", vec(a.snap.q)},
          {"qd", vec(a.snap.qd)},
          {"q_target", vec(a.snap.q_target)},
          {"robot_mode", ur::robotModeName(a.robot_mode)},
          {"safety_mode", ur::safetyModeName(a.safety)},
          {"program", programStateName(a.program)},
          {"program_running", a.program == ProgramState::Running},
          {"reverse_connected", a.reverse != nullptr},
          {"control_mode", ur::controlModeName(a.mode)},
          {"wrench_sensor", vec(a.snap.wrench_sensor)},
          {"gripper",
           {{"width_m", a.snap.gripper_width_m},
            {"status", static_cast<int>(a.snap.gripper_status)},
            {"sta", a.gripper.sta},
            {"pos", cal.countFromWidth(a.snap.gripper_width_m)},
            {"pre", a.gripper.pre},
            {"obj", objRegister(a)}}},
      });
    }
    return Json{{"controller_time_s", now()}, {"cycle", cycle}, {"arms", arms_json}, {"parts", parts}};
  });
}

Json UrEmulator::Impl::control(const Json& request) {
  Json reply;
  try {
    if (!request.is_object()) return Json{{"error", "a request must be a JSON object"}};
    if (!request.contains("method") || !request["method"].is_string())
      return Json{{"error", "a request needs a string \"method\""}};
    const std::string method = request["method"].get<std::string>();
    const Json params = request.contains("params") ? request["params"] : Json::object();
    if (!params.is_object()) return Json{{"error", "\"params\" must be an object"}};
    const ParamReader p(params);
    const int n = static_cast<int>(arms.size());
    // "arm": an index or an arm name; absent means every arm unless one is required.
    auto armsOf = [&](bool required) {
      std::vector<int> out;
      if (!p.has("arm")) {
        if (required) p.fail("arm", "is required");
        for (int i = 0; i < n; ++i) out.push_back(i);
        return out;
      }
      const Json& v = p.raw("arm");
      if (v.is_string()) {
        const int i = cell.armIndex(v.get<std::string>());
        if (i < 0) p.fail("arm", "names no arm of the cell");
        out.push_back(i);
      } else {
        out.push_back(static_cast<int>(p.integer("arm", 0, n - 1)));
      }
      return out;
    };
    auto socketOf = [&] {
      const std::string name = p.choice("socket", {"rtde", "dashboard", "primary", "gripper", "ft300", "reverse"});
      return *socketKindFromName(name);
    };

    if (method == "state") {
      p.allowOnly({});
      reply = stateJson();
    } else if (method == "info") {
      p.allowOnly({});
      std::lock_guard l(m);
      reply = Json{{"generation", ur::generationName(generation)},
                   {"control_period_s", period},
                   {"pacing", opt.pacing == Pacing::Realtime ? "realtime" : "lockstep"},
                   {"overruns", overruns}};
    } else if (method == "stats" || method == "stats.reset") {
      p.allowOnly({"reset"});
      const bool reset = method == "stats.reset" || p.optionalBoolean("reset").value_or(false);
      std::lock_guard l(m);
      Json a = Json::array();
      for (auto& arm : arms) {
        a.push_back(statsJson(stats(*arm)));
        a.back()["name"] = arm->cfg.arm;
        if (reset) resetStats(*arm);
      }
      reply = Json{{"arms", a}, {"overruns", overruns}, {"controller_time_s", now()}};
      if (reset) overruns = 0;
    } else if (method == "drop") {
      p.allowOnly({"arm", "socket"});
      const std::vector<int> which = armsOf(false);
      const SocketKind kind = socketOf();
      int dropped = 0;
      std::lock_guard l(m);
      for (auto& c : connections)
        if (c->kind() == kind && std::find(which.begin(), which.end(), c->arm()) != which.end() && !c->closed()) {
          c->close();
          ++dropped;
        }
      reply = Json{{"dropped", dropped}};
    } else if (method == "rtde.delay") {
      p.allowOnly({"arm", "delay_s", "jitter_s"});
      const std::vector<int> which = armsOf(false);
      const double delay = p.optionalNumber("delay_s", 0.0, 10.0).value_or(0.0);
      const double jitter = p.optionalNumber("jitter_s", 0.0, 10.0).value_or(0.0);
      std::lock_guard l(m);
      for (int i : which) {
        arms[static_cast<std::size_t>(i)]->rtde_delay_s = delay;
        arms[static_cast<std::size_t>(i)]->rtde_jitter_s = jitter;
      }
      reply = Json{{"delay_s", delay}, {"jitter_s", jitter}};
    } else if (method == "split") {
      p.allowOnly({"arm", "on"});
      const std::vector<int> which = armsOf(false);
      const bool on = p.optionalBoolean("on").value_or(true);
      for (int i : which) arms[static_cast<std::size_t>(i)]->split = on;
      reply = Json{{"on", on}};
    } else if (method == "ft.stall") {
      p.allowOnly({"arm", "on", "seconds"});
      const std::vector<int> which = armsOf(false);
      const auto seconds = p.optionalNumber("seconds", 0.0, 3600.0);
      const bool on = p.optionalBoolean("on").value_or(true);
      std::lock_guard l(m);
      for (int i : which) {
        ArmCtl& a = *arms[static_cast<std::size_t>(i)];
        a.ft_stalled = on;
        a.ft_stall_until = on && seconds ? now() + *seconds : -1.0;
      }
      reply = Json{{"on", on}};
      if (seconds) reply["seconds"] = *seconds;
    } else if (method == "protective_stop") {
      p.allowOnly({"arm"});
      const std::vector<int> which = armsOf(false);
      std::lock_guard l(m);
      for (int i : which) protectiveStop(*arms[static_cast<std::size_t>(i)], "Protective stop (injected)");
      reply = Json::object();
    } else if (method == "estop" || method == "estop.release") {
      p.allowOnly({"arm"});
      const std::vector<int> which = armsOf(false);
      std::lock_guard l(m);
      for (int i : which) {
        ArmCtl& a = *arms[static_cast<std::size_t>(i)];
        if (method == "estop") {
          emergencyStop(a);
        } else {
          releaseEmergencyStop(a);
        }
      }
      reply = Json::object();
    } else if (method == "garbage") {
      p.allowOnly({"arm", "socket", "bytes"});
      const std::vector<int> which = armsOf(true);
      const SocketKind kind = socketOf();
      const auto count = static_cast<std::size_t>(p.integer("bytes", 1, 65536));
      std::lock_guard l(m);
      ArmCtl& a = *arms[static_cast<std::size_t>(which.front())];
      std::string bytes(count, '\0');
      std::uniform_int_distribution<int> byte(0, 255);
      for (char& ch : bytes) ch = static_cast<char>(byte(a.rng));
      int sent = 0;
      for (auto& c : connections)
        if (c->kind() == kind && c->arm() == which.front() && c->send(bytes)) ++sent;
      reply = Json{{"connections", sent}, {"bytes", count}};
    } else if (method == "scene.reset") {
      // The server's scene.reset params, validated by the twin backend itself.
      reply = runOnCycle([this, params] {
        {
          std::lock_guard l(m);
          for (auto& a : arms) {
            if (a->program != ProgramState::None) text(*a, "the scene was reset", 2);
            stopProgram(*a, "scene reset", false);
            a->brake_pending = false;
            a->gripper.move_pending = false;
            a->gripper.applied = a->gripper.requested;
          }
        }
        Json summary = backend->reset(ParamReader(params));
        Json parts = partPoses();
        std::lock_guard l(m);
        refreshSnapshots();
        for (auto& a : arms) {
          a->limits = backend->cell().limits(static_cast<int>(&a - &arms.front()));
          a->gripper.pre = ur::GripperCalibration(a->cfg.gripper_calibration).countFromWidth(a->snap.gripper_width_m);
        }
        return Json{{"reset", summary}, {"parts", parts}};
      });
    } else {
      return Json{{"error", "unknown method '" + protocol::brief(method) + "'"}};
    }
    if (!reply.is_object()) reply = Json{{"result", reply}};
    reply["ok"] = true;
  } catch (const std::exception& e) {
    reply = Json{{"error", std::string(e.what())}};
  }
  if (request.is_object() && request.contains("id")) reply["id"] = request["id"];
  return reply;
}

// --- ready line and cell file

Json UrEmulator::readyInfo() const {
  Json arms = Json::array();
  for (int i = 0; i < armCount(); ++i) {
    const ur::UrArmConfig& a = armConfig(i);
    arms.push_back(Json{{"name", a.arm},
                        {"address", a.robot_address},
                        {"ports",
                         {{"dashboard", a.ports.dashboard},
                          {"primary", a.ports.primary},
                          {"rtde", a.ports.rtde},
                          {"gripper", a.ports.gripper},
                          {"ft300", a.ports.ft300}}}});
    if (secondaryPort(i) >= 0) arms.back()["ports"]["secondary"] = secondaryPort(i);
  }
  const ur::TcpEndpoint c = controlEndpoint();
  return Json{{"ready", true}, {"control", c.port > 0 ? Json(c.text()) : Json(nullptr)}, {"arms", arms}};
}

void UrEmulator::writeCellFile(const std::string& cell_path, const std::string& out_path) const {
  std::ifstream in(cell_path);
  if (!in) throw std::runtime_error("cannot read " + cell_path);
  std::stringstream text;
  text << in.rdbuf();
  const protocol::JsonParse parsed = protocol::parseJson(text.str());
  if (!parsed.value || !parsed.value->is_object() || !(*parsed.value)["arms"].is_array())
    throw std::runtime_error(cell_path + ": not a cell file (" + parsed.error + ")");
  Json cellj = *parsed.value;
  const std::filesystem::path dir = std::filesystem::absolute(cell_path).parent_path();
  Json& arms = cellj["arms"];
  if (static_cast<int>(arms.size()) != armCount())
    throw std::runtime_error(cell_path + ": arm count differs from the emulated cell");
  for (int i = 0; i < armCount(); ++i) {
    Json& arm = arms[static_cast<std::size_t>(i)];
    if (arm.contains("urdf") && arm["urdf"].is_string()) {
      const std::filesystem::path u(arm["urdf"].get<std::string>());
      if (u.is_relative()) arm["urdf"] = (dir / u).lexically_normal().string();
    }
    const ur::UrArmConfig& a = armConfig(i);
    const ur::GripperCalibration& g = a.gripper_calibration;
    arm["ur"] = Json{{"robot_address", a.robot_address},
                     {"generation", ur::generationName(generation())},
                     {"pc_address", a.pc_address},
                     {"reverse_port", a.reverse_port},
                     {"ports",
                      {{"dashboard", a.ports.dashboard},
                       {"primary", a.ports.primary},
                       {"rtde", a.ports.rtde},
                       {"gripper", a.ports.gripper},
                       {"ft300", a.ports.ft300}}},
                     {"gripper_calibration",
                      {{"open_count", g.openCount()},
                       {"open_width_m", g.openWidth_m()},
                       {"closed_count", g.closedCount()},
                       {"closed_width_m", g.closedWidth_m()}}}};
  }
  std::ofstream out(out_path);
  out << cellj.dump(2) << "\n";
  if (!out) throw std::runtime_error("cannot write " + out_path);
}

}  // namespace twinsert::ursim
