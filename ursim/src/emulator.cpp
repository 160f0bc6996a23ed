// The cycle thread and the controller model: start-up, programs, the External Control loop
// (facts 2-5), safety (facts 20, 26-27), the gripper registers (facts 22-24) and the FT300 stream
// (fact 25). docs/ursim.md describes the model and every choice the facts leave open.
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>
#include <stdexcept>

#include "emulator_impl.hpp"
#include "twinsert/server/twin_backend.hpp"
#include "twinsert/ur/dashboard.hpp"
#include "twinsert/ur/ft300.hpp"
#include "twinsert/ur/realtime.hpp"
#include "twinsert/ur/robotiq.hpp"

namespace twinsert::ursim {

namespace {

constexpr std::size_t kMaxStatSamples = 200000;  // per series; older samples are kept, newer dropped

void pushSample(std::vector<double>& v, double x) {
  if (v.size() < kMaxStatSamples) v.push_back(x);
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(std::ceil(p * static_cast<double>(v.size()))) - 1;
  return v[std::min(i, v.size() - 1)];
}

double maxAbsStep(const core::Joint6& a, const core::Joint6& b) { return (a - b).cwiseAbs().maxCoeff(); }

}  // namespace

std::vector<ur::UrArmConfig> defaultArmConfigs(const core::CellDescription& cell) {
  std::vector<ur::UrArmConfig> out;
  for (std::size_t i = 0; i < cell.arms.size(); ++i) {
    ur::UrArmConfig a;
    a.arm = cell.arms[i].name;
    a.robot_address = "127.0.0." + std::to_string(2 + i);
    a.pc_address = "127.0.0.1";
    a.reverse_port = 50001 + 10 * static_cast<int>(i);
    out.push_back(a);
  }
  return out;
}

std::vector<ur::UrArmConfig> loadEmulatorArms(const std::string& cell_path, const core::CellDescription& cell) {
  // Only the presence of a "ur" section is looked at here; loadUrCellConfig checks everything.
  bool any = false;
  try {
    std::ifstream in(cell_path);
    std::stringstream text;
    text << in.rdbuf();
    const protocol::JsonParse p = protocol::parseJson(text.str());
    if (p.value && p.value->contains("arms") && (*p.value)["arms"].is_array())
      for (const auto& a : (*p.value)["arms"])
        if (a.is_object() && a.contains("ur")) any = true;
  } catch (const std::exception&) {
    any = true;  // let the loader name the problem
  }
  if (!any) return defaultArmConfigs(cell);
  return ur::loadUrCellConfig(cell_path, cell).arms;
}

UrEmulator::Impl::Impl(const core::CellDescription& cell_in, EmulatorOptions options)
    : cell(cell_in), opt(std::move(options)) {
  if (opt.arms.empty()) opt.arms = defaultArmConfigs(cell);
  if (opt.arms.size() != cell.arms.size())
    throw std::invalid_argument("the emulator has " + std::to_string(opt.arms.size()) + " UR configurations for " +
                                std::to_string(cell.arms.size()) + " arms");
  generation = opt.generation ? *opt.generation : opt.arms.front().generation;
  period = ur::controlPeriodOf(generation);
  step_ms = static_cast<std::int32_t>(std::lround(period * 1000.0));
  // CB3 3.15.7, e-Series 5.12.0 (URControl major < 5 is CB3, fact 15).
  urcontrol_version = generation == ur::ControllerGeneration::Cb3 ? ur::RtdeUrControlVersion{3, 15, 7, 106331}
                                                                  : ur::RtdeUrControlVersion{5, 12, 0, 1101534};
  max_rtde_hz = ur::rtdeMaxFrequencyHz(urcontrol_version);
  if (!(opt.ft_rate_hz > 0.0) || opt.ft_rate_hz > 1.0 / period + 1e-9)
    throw std::invalid_argument("ft_rate_hz must be in (0, " + std::to_string(1.0 / period) + "]");
  if (!(opt.lockstep_grace_s > 0.0) || opt.lockstep_grace_s > 60.0)
    throw std::invalid_argument("lockstep_grace_s must be in (0, 60]");
  if (!(opt.idle_time_scale >= 1.0) || opt.idle_time_scale > 1000.0)
    throw std::invalid_argument("idle_time_scale must be in [1, 1000]");
  if (!(opt.start_time_s >= 0.0)) throw std::invalid_argument("start_time_s must be >= 0");
  backend = server::makeTwinBackend(cell, period);
  if (!opt.scene.is_object()) throw std::invalid_argument("scene params must be a JSON object");
  if (!opt.scene.empty()) backend->reset(protocol::ParamReader(opt.scene));
  for (std::size_t i = 0; i < cell.arms.size(); ++i) {
    auto a = std::make_unique<ArmCtl>();
    a->cfg = opt.arms[i];
    a->cfg.arm = cell.arms[i].name;
    a->cfg.generation = generation;  // armConfig() and the written cell file tell what is served
    if (opt.free_ports) a->cfg.ports = ur::RobotPorts{0, 0, 0, 0, 0};
    a->limits = backend->cell().limits(static_cast<int>(i));
    a->ur_kin = cell.arms[i].urKinematics();
    a->T_flange_tcp = cell.arms[i].T_flange_tcp;
    a->rng.seed(opt.fault_seed + 7919 * i);
    if (opt.initial_state == InitialRobotState::Running) {
      a->robot_mode = core::RobotMode::Running;
      a->gripper.act = 1;
      a->gripper.sta = 3;
    }
    a->ft_next = opt.start_time_s;
    arms.push_back(std::move(a));
  }
  refreshSnapshots();
  for (auto& a : arms)
    a->gripper.pre = ur::GripperCalibration(a->cfg.gripper_calibration).countFromWidth(a->snap.gripper_width_m);
}

void UrEmulator::Impl::log(const std::string& line) const {
  if (opt.log) {
    opt.log(line);
  } else {
    std::cerr << "twinsert-ursim: " << line << "\n";
  }
}

void UrEmulator::Impl::start() {
  {
    std::lock_guard l(m);
    if (running || stopping) throw std::runtime_error("the emulator was already started");
  }
  openListeners();  // throws before any thread runs
  std::lock_guard l(m);
  running = true;
  cycle_thread = std::thread([this] { cycleLoop(); });
  for (std::size_t i = 0; i < arms.size(); ++i)
    connectors.emplace_back([this, i] { connectorLoop(static_cast<int>(i)); });
}

void UrEmulator::Impl::stop() {
  {
    std::lock_guard l(m);
    if (stopping) return;
    stopping = true;
    for (auto& lst : listeners) lst->shutdown();
    for (auto& c : connections) c->close();
    for (auto& t : tasks) {
      t->error = std::make_exception_ptr(std::runtime_error("the emulator is stopping"));
      t->done = true;
    }
    tasks.clear();
  }
  cv.notify_all();
  task_cv.notify_all();
  cycle_cv.notify_all();
  if (cycle_thread.joinable()) cycle_thread.join();
  for (auto& t : connectors)
    if (t.joinable()) t.join();
  for (auto& t : acceptors)
    if (t.joinable()) t.join();
  std::vector<std::unique_ptr<Connection>> all;
  {
    std::lock_guard l(m);
    for (auto& c : connections) c->close();
    all.swap(connections);
    running = false;
  }
  for (auto& c : all)
    if (c->reader.joinable()) c->reader.join();
  all.clear();
  for (auto& lst : listeners) lst->close();
}

// --- tasks: work that must run on the cycle thread (it owns the twin)

protocol::Json UrEmulator::Impl::runOnCycle(std::function<protocol::Json()> fn) {
  auto task = std::make_shared<Task>();
  task->run = std::move(fn);
  std::unique_lock l(m);
  if (!running || stopping) {
    // No cycle thread (before start() or after stop()): the caller is the only one at the twin.
    l.unlock();
    return task->run();
  }
  tasks.push_back(task);
  cv.notify_all();
  task_cv.wait(l, [&] { return task->done; });
  if (task->error) std::rethrow_exception(task->error);
  return *task->result;
}

void UrEmulator::Impl::runTasks() {
  for (;;) {
    std::shared_ptr<Task> t;
    {
      std::lock_guard l(m);
      if (tasks.empty()) return;
      t = tasks.front();
      tasks.pop_front();
    }
    try {
      t->result = t->run();
    } catch (...) {
      t->error = std::current_exception();
    }
    {
      std::lock_guard l(m);
      t->done = true;
    }
    task_cv.notify_all();
  }
}

// --- the cycle

void UrEmulator::Impl::refreshSnapshots() {
  core::Cell& c = backend->cell();
  for (std::size_t i = 0; i < arms.size(); ++i) arms[i]->snap = c.read(static_cast<int>(i));
}

void UrEmulator::Impl::cycleLoop() {
  if (opt.realtime_priority > 0)
    if (const std::string why = ur::setThreadRealtimePriority(opt.realtime_priority); !why.empty())
      log("cycle thread: " + why);
  const auto P = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(period));
  const auto Pidle =
      std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(period / opt.idle_time_scale));
  Clock::time_point cycle_start = Clock::now();
  for (;;) {
    const auto before_tasks = Clock::now();
    runTasks();
    // A long task (a scene reset) would leave the deadlines behind: start afresh after one.
    if (Clock::now() - before_tasks > P) cycle_start = Clock::now();
    bool any_waited = false;
    {
      std::unique_lock l(m);
      if (stopping) return;
      const auto sent_at = Clock::now();
      for (std::size_t i = 0; i < arms.size(); ++i) beginCycle(*arms[i], static_cast<int>(i), sent_at);
      state_sent_at[static_cast<std::size_t>(cycle) % state_sent_at.size()] = sent_at;
      last_state_cycle = cycle;

      // Step 3: wait for one reverse message from each arm whose program has sent its first one.
      auto waitedArm = [&](const ArmCtl& a) {
        return a.program == ProgramState::Running && a.reverse != nullptr && a.got_first;
      };
      for (const auto& a : arms) any_waited = any_waited || waitedArm(*a);
      if (any_waited) {
        const auto deadline = opt.pacing == Pacing::Realtime
                                  ? cycle_start + P * 3 / 4
                                  : Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                                       std::chrono::duration<double>(opt.lockstep_grace_s));
        // In lockstep the message this cycle waits for answers this cycle's state: it came after
        // the state was sent. One that came earlier answers an earlier state (a PC one package behind) and
        // is applied, but does not let the cycle run ahead of the PC.
        auto answered = [&](const ArmCtl& a) {
          if (a.inbox.empty()) return false;
          return opt.pacing == Pacing::Realtime || a.inbox.back().state_cycle >= cycle;
        };
        cv.wait_until(l, deadline, [&] {
          if (stopping) return true;
          for (const auto& a : arms)
            if (waitedArm(*a) && !answered(*a)) return false;
          return true;
        });
        if (stopping) return;
      }
      // Step 4-6 (before the step): the External Control loop, brakes, gripper commands.
      for (std::size_t i = 0; i < arms.size(); ++i) processArm(*arms[i], static_cast<int>(i), waitedArm(*arms[i]));
    }
    backend->cell().waitForNextCycle();
    {
      std::lock_guard l(m);
      refreshSnapshots();
      for (auto& a : arms) ++a->gripper.steps_since_apply;
      ++cycle;
    }
    cycle_cv.notify_all();
    // Pacing: fixed absolute deadlines, except lockstep while some arm's program is being served.
    cycle_start += opt.pacing == Pacing::Lockstep ? Pidle : P;
    const auto t = Clock::now();
    if (opt.pacing == Pacing::Lockstep && any_waited) {
      cycle_start = t;
      continue;
    }
    if (t > cycle_start + 5 * P) {
      // Far behind (an overloaded machine): re-anchor rather than burst states to catch up.
      std::lock_guard l(m);
      ++overruns;
      cycle_start = t;
      continue;
    }
    // Control tasks that come while waiting run at once, without moving the next deadline.
    for (;;) {
      std::unique_lock l(m);
      cv.wait_until(l, cycle_start, [&] { return stopping || !tasks.empty(); });
      if (stopping) return;
      if (tasks.empty() || Clock::now() >= cycle_start) break;
      l.unlock();
      const auto t0 = Clock::now();
      runTasks();
      if (Clock::now() - t0 > P) cycle_start = Clock::now();
    }
  }
}

void UrEmulator::Impl::beginCycle(ArmCtl& a, int index, Clock::time_point sent_at) {
  (void)index;
  const double t = now();
  // Start-up timers.
  if (a.mode_after && t + 1e-9 >= a.mode_at) {
    a.robot_mode = *a.mode_after;
    a.mode_after.reset();
    if (a.robot_mode == core::RobotMode::Idle && a.release_after_power_on) {
      a.release_after_power_on = false;
      a.mode_after = core::RobotMode::Running;
      a.mode_at = t + opt.brake_release_delay_s;
    }
  }
  if (a.gripper.sta == 1 && a.gripper.activation_done_at >= 0.0 && t + 1e-9 >= a.gripper.activation_done_at) {
    a.gripper.sta = 3;
    a.gripper.activation_done_at = -1.0;
  }
  // The twin's own protective stop (its force limit) is the controller's.
  if (a.snap.safety_mode == core::SafetyMode::ProtectiveStop && a.safety == core::SafetyMode::Normal)
    protectiveStop(a, "Protective stop: the force limit was exceeded");

  const ur::RtdeState s = rtdeState(a);
  sendState(a, s, sent_at);

  // Step 2: FT300 frames when controller time crosses the next 1/rate boundary.
  if (a.ft_stalled && a.ft_stall_until >= 0.0 && t + 1e-9 >= a.ft_stall_until) {
    a.ft_stalled = false;
    a.ft_stall_until = -1.0;
  }
  if (t + 1e-9 >= a.ft_next) {
    const double dt = 1.0 / opt.ft_rate_hz;
    a.ft_next += dt;
    if (a.ft_next + 1e-9 < t) a.ft_next = t + dt;
    if (!a.ft_stalled) {
      core::Vector6d w = a.snap.wrench_sensor;
      for (int i = 0; i < 6; ++i)
        w[i] = std::isfinite(w[i]) ? std::clamp(w[i], -ur::kFt300MaxAbsValue, ur::kFt300MaxAbsValue) : 0.0;
      const std::string frame = ur::formatFt300Frame(w);
      for (auto& c : connections)
        if (c->kind() == SocketKind::Ft300 && &*arms[static_cast<std::size_t>(c->arm())] == &a) c->send(frame);
    }
  }
}

ur::RtdeState UrEmulator::Impl::rtdeState(const ArmCtl& a) const {
  ur::RtdeState s;
  s.timestamp_s = now();
  s.actual_q_rad = a.snap.q;
  s.actual_qd_rad_s = a.snap.qd;
  s.target_q_rad = a.snap.q_target;
  const core::Pose T_base_tcp = a.ur_kin.forward(a.snap.q) * a.T_flange_tcp;
  const Eigen::AngleAxisd aa(T_base_tcp.linear());
  s.actual_tcp_pose_m_rad.head<3>() = T_base_tcp.translation();
  s.actual_tcp_pose_m_rad.tail<3>() = aa.angle() * aa.axis();
  s.robot_mode = ur::toRtdeRobotMode(a.robot_mode);
  s.safety_mode = ur::toRtdeSafetyMode(a.safety);
  const bool playing = a.program == ProgramState::Running || a.program == ProgramState::Connecting;
  s.runtime_state = playing                             ? ur::RtdeRuntimeState::Playing
                    : a.program == ProgramState::Paused ? ur::RtdeRuntimeState::Paused
                                                        : ur::RtdeRuntimeState::Stopped;
  const int rm = static_cast<int>(a.robot_mode);
  if (rm >= static_cast<int>(core::RobotMode::PowerOn))
    s.robot_status_bits |= ur::bitMask(ur::RtdeRobotStatusBit::PowerOn);
  if (playing) s.robot_status_bits |= ur::bitMask(ur::RtdeRobotStatusBit::ProgramRunning);
  if (a.safety == core::SafetyMode::ProtectiveStop)
    s.safety_status_bits |= ur::bitMask(ur::RtdeSafetyStatusBit::ProtectiveStop);
  if (a.safety == core::SafetyMode::RobotEmergencyStop || a.safety == core::SafetyMode::SystemEmergencyStop)
    s.safety_status_bits |= ur::bitMask(ur::RtdeSafetyStatusBit::EmergencyStop);
  s.speed_scaling = 1.0;
  s.target_speed_fraction = 1.0;
  return s;
}

ur::RtdeValue UrEmulator::Impl::rtdeValue(const ArmCtl& a, const ur::RtdeState& s, const std::string& name,
                                          ur::RtdeType type) const {
  auto v6 = [](const Eigen::Matrix<double, 6, 1>& v) {
    std::array<double, 6> out{};
    for (int i = 0; i < 6; ++i) out[static_cast<std::size_t>(i)] = v[i];
    return out;
  };
  if (name == "timestamp") return s.timestamp_s;
  if (name == "actual_q") return v6(s.actual_q_rad);
  if (name == "actual_qd") return v6(s.actual_qd_rad_s);
  if (name == "target_q") return v6(s.target_q_rad);
  if (name == "actual_TCP_pose") return v6(s.actual_tcp_pose_m_rad);
  if (name == "actual_TCP_force" || name == "ft_raw_wrench") return v6(a.snap.wrench_sensor);
  if (name == "actual_current") return std::array<double, 6>{};
  if (name == "robot_mode") return static_cast<std::int32_t>(s.robot_mode);
  if (name == "safety_mode" || name == "safety_status") return static_cast<std::int32_t>(s.safety_mode);
  if (name == "runtime_state") return static_cast<std::uint32_t>(s.runtime_state);
  if (name == "robot_status_bits") return s.robot_status_bits;
  if (name == "safety_status_bits") return s.safety_status_bits;
  if (name == "speed_scaling") return s.speed_scaling;
  if (name == "target_speed_fraction") return s.target_speed_fraction;
  if (auto it = a.inputs.find(name); it != a.inputs.end() && ur::rtdeTypeOf(it->second) == type) return it->second;
  // Output registers and unwritten inputs read zero.
  switch (type) {
    case ur::RtdeType::Bool:
      return false;
    case ur::RtdeType::Uint8:
      return std::uint8_t{0};
    case ur::RtdeType::Uint32:
      return std::uint32_t{0};
    case ur::RtdeType::Uint64:
      return std::uint64_t{0};
    case ur::RtdeType::Int32:
      return std::int32_t{0};
    case ur::RtdeType::Double:
      return 0.0;
    case ur::RtdeType::Vector3d:
      return std::array<double, 3>{};
    case ur::RtdeType::Vector6d:
      return std::array<double, 6>{};
    case ur::RtdeType::Vector6Int32:
      return std::array<std::int32_t, 6>{};
    case ur::RtdeType::Vector6Uint32:
      return std::array<std::uint32_t, 6>{};
  }
  return 0.0;
}

void UrEmulator::Impl::sendState(ArmCtl& a, const ur::RtdeState& s, Clock::time_point sent_at) {
  for (auto& [conn, out] : a.rtde_out) {
    if (!out.started || !out.recipe || cycle % out.every_n != 0) continue;
    std::vector<ur::RtdeValue> values;
    values.reserve(out.recipe->names.size());
    for (std::size_t i = 0; i < out.recipe->names.size(); ++i)
      values.push_back(rtdeValue(a, s, out.recipe->names[i], out.recipe->types[i]));
    Clock::time_point due{};
    if (a.rtde_delay_s > 0.0 || a.rtde_jitter_s > 0.0) {
      const double jitter = std::uniform_real_distribution<double>(0.0, a.rtde_jitter_s)(a.rng);
      due =
          sent_at + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(a.rtde_delay_s + jitter));
    }
    conn->send(ur::encodeRtdeData(*out.recipe, values), due);
  }
}

void UrEmulator::Impl::processArm(ArmCtl& a, int index, bool waited) {
  core::Cell& c = backend->cell();
  if (a.brake_pending) {
    a.brake_pending = false;
    (void)c.write(index, core::ArmCommand::stop());
  }
  // Gripper: the commands received since the last cycle (step 6).
  if (a.gripper.move_pending) {
    a.gripper.move_pending = false;
    core::ArmCommand g;
    g.gripper = a.gripper.command;
    const core::WriteResult r = c.write(index, g);
    if (!r.ok()) log(a.cfg.arm + ": gripper command refused by the twin: " + r.message);
    a.gripper.applied = a.gripper.requested;
    a.gripper.steps_since_apply = 0;
  }

  const bool serving = a.program == ProgramState::Running && a.reverse != nullptr;
  if (waited) {
    ++a.waited_cycles;
    if (a.inbox.empty()) ++a.missed_cycles;
  }
  std::optional<core::Joint6> new_target;
  bool stopped = false;
  while (!a.inbox.empty()) {
    const ReverseInbox msg = a.inbox.front();
    a.inbox.pop_front();
    ++a.messages;
    if (a.last_msg_at) pushSample(a.intervals, std::chrono::duration<double>(msg.at - *a.last_msg_at).count());
    a.last_msg_at = msg.at;
    if (msg.state_cycle >= 0 && last_state_cycle - msg.state_cycle < static_cast<std::int64_t>(state_sent_at.size())) {
      const auto sent = state_sent_at[static_cast<std::size_t>(msg.state_cycle) % state_sent_at.size()];
      pushSample(a.latencies, std::chrono::duration<double>(msg.at - sent).count());
    }
    if (!serving) continue;
    const ur::ReverseMessage& rm = msg.decode.message;
    a.got_first = true;
    a.last_msg_cycle = cycle;
    a.read_timeout_ms = ur::effectiveReadTimeoutMs(rm.mode, rm.read_timeout_ms, step_ms);
    const ur::ControlMode previous = a.mode;
    a.mode = rm.mode;
    if (rm.mode == ur::ControlMode::Stopped) {
      stopped = true;
      break;
    }
    if (rm.mode == ur::ControlMode::Servoj) {
      if (previous != ur::ControlMode::Servoj) {
        // Fact 4: entering SERVOJ starts from where the arm is.
        a.cmd_q = a.snap.q;
        a.prev_cmd_q = a.snap.q;
      }
      const core::Joint6 target = rm.values();
      // Fact 5: the jump guard, from the last command and from the actual position.
      const double limit = ur::kJointIgnoreSpeedRadPerS * period;
      if (maxAbsStep(target, new_target.value_or(a.cmd_q)) > limit || maxAbsStep(target, a.snap.q) > limit) {
        if (!a.jump_warned) {
          a.jump_warned = true;
          text(a, "External Control speed limit: a servo target that needs more than 20 rad/s was ignored", 2);
        }
        continue;
      }
      new_target = target;
    } else if (rm.mode != ur::ControlMode::Idle && a.unsupported_warned.insert(static_cast<int>(rm.mode)).second) {
      text(a,
           "twinsert-ursim does not emulate control mode " + std::string(ur::controlModeName(rm.mode)) +
               "; the arm holds",
           2);
    }
  }
  if (!serving || a.safety != core::SafetyMode::Normal || a.robot_mode != core::RobotMode::Running) return;
  if (stopped) {
    stopProgram(a, "External Control: the PC stopped control", true);
    processArm(a, index, false);  // sends the brake now
    return;
  }
  // The watchdog (fact 3): controller time since the last message against that message's timeout.
  if (a.got_first && a.read_timeout_ms > 0 &&
      static_cast<double>(cycle - a.last_msg_cycle) * period * 1000.0 > static_cast<double>(a.read_timeout_ms) + 1e-6) {
    text(a, "Socket timed out waiting for command on reverse_socket", 1);
    stopProgram(a, "watchdog: no command within " + std::to_string(a.read_timeout_ms) + " ms", true);
    processArm(a, index, false);
    return;
  }
  if (a.mode != ur::ControlMode::Servoj) return;  // IDLE and the others hold
  if (new_target) {
    a.prev_cmd_q = a.cmd_q;
    a.cmd_q = *new_target;
  } else if (waited && a.inbox.empty()) {
    // Fact 4: a cycle without a new target extrapolates at the target speed.
    const core::Joint6 step = a.cmd_q - a.prev_cmd_q;
    a.prev_cmd_q = a.cmd_q;
    a.cmd_q += step;
  }
  applyServo(a, index, a.cmd_q);
}

void UrEmulator::Impl::applyServo(ArmCtl& a, int index, const core::Joint6& q) {
  const core::WriteResult r = backend->cell().write(index, core::ArmCommand::servo(q));
  if (r.ok()) return;
  if (r.error == core::CommandError::NotReady) return;  // the twin stopped itself; beginCycle follows it
  // A controller stops on a setpoint it cannot follow (fact 26).
  protectiveStop(a, "Protective stop: " + r.message);
  (void)backend->cell().write(index, core::ArmCommand::stop());
  a.brake_pending = false;
}

// --- controller actions (under m)

void UrEmulator::Impl::text(ArmCtl& a, const std::string& message, std::uint8_t level) {
  log(a.cfg.arm + ": " + message);
  ur::RtdeTextMessage t;
  t.message = message.substr(0, 255);
  t.source = "twinsert-ursim";
  t.warning_level = level;
  const auto bytes = ur::encodeRtde(t);
  for (auto& [conn, out] : a.rtde_out) conn->send(bytes);
}

void UrEmulator::Impl::startProgram(ArmCtl& a, const ur::ControlScriptParameters& params, const std::string& name) {
  if (a.program != ProgramState::None) stopProgram(a, "replaced by a new program", true);
  if (a.robot_mode != core::RobotMode::Running || a.safety != core::SafetyMode::Normal) {
    text(a,
         "Cannot start program " + name + ": the robot is " + std::string(ur::robotModeName(a.robot_mode)) +
             ", safety " + std::string(ur::safetyModeName(a.safety)),
         1);
    return;
  }
  a.program = ProgramState::Connecting;
  a.program_name = name;
  a.last_script = params;
  a.connect_params = params;
  ++a.program_gen;
  a.got_first = false;
  a.mode = ur::ControlMode::Uninitialized;
  a.read_timeout_ms = 0;
  a.jump_warned = false;
  a.unsupported_warned.clear();
  a.inbox.clear();
  a.last_msg_at.reset();
  log(a.cfg.arm + ": program " + name + " started; connecting to " + params.pc_address + ":" +
      std::to_string(params.reverse_port));
  cv.notify_all();
}

void UrEmulator::Impl::stopProgram(ArmCtl& a, const std::string& why, bool brake) {
  if (a.program == ProgramState::None) return;
  log(a.cfg.arm + ": program " + a.program_name + " stopped: " + why);
  a.program = ProgramState::None;
  a.connect_params.reset();
  ++a.program_gen;
  if (a.reverse) {
    a.reverse->close();
    a.reverse = nullptr;
  }
  a.inbox.clear();
  a.got_first = false;
  a.mode = ur::ControlMode::Uninitialized;
  if (brake) a.brake_pending = true;
  cv.notify_all();
}

void UrEmulator::Impl::protectiveStop(ArmCtl& a, const std::string& why) {
  if (a.safety != core::SafetyMode::Normal) return;
  a.safety = core::SafetyMode::ProtectiveStop;
  a.stop_time = now();
  text(a, why, 1);
  if (a.program != ProgramState::None) {
    stopProgram(a, "protective stop", true);
  } else {
    a.brake_pending = true;
  }
}

void UrEmulator::Impl::emergencyStop(ArmCtl& a) {
  a.safety = core::SafetyMode::RobotEmergencyStop;
  text(a, "Emergency stop", 0);
  stopProgram(a, "emergency stop", true);
  a.brake_pending = true;
  // The arm's power is cut: robot_mode POWER_OFF until it is powered on again after the release.
  a.robot_mode = core::RobotMode::PowerOff;
  a.mode_after.reset();
  a.release_after_power_on = false;
}

void UrEmulator::Impl::releaseEmergencyStop(ArmCtl& a) {
  if (a.safety != core::SafetyMode::RobotEmergencyStop) return;
  a.safety = core::SafetyMode::Normal;
  a.robot_mode = core::RobotMode::PowerOff;
  log(a.cfg.arm + ": emergency stop released");
}

void UrEmulator::Impl::handleProgram(ArmCtl& a, const std::string& program) {
  const ur::ControlScriptParse p = ur::parseControlScript(program);
  if (p.ok()) {
    startProgram(a, *p.parameters, std::string(ur::kControlProgramName));
    return;
  }
  // Fact 6: any other program stops External Control; this emulator cannot run it.
  stopProgram(a, "another program was sent", true);
  std::string first = program.substr(0, program.find('\n'));
  if (first.size() > 60) first = first.substr(0, 60) + "...";
  text(a, "twinsert-ursim refused a program it cannot run (" + first + "): " + p.error, 1);
}

std::string UrEmulator::Impl::dashboardReply(int arm, const std::string& line) {
  using ur::DashboardCommand;
  const auto req = ur::parseDashboardCommand(line);
  std::unique_lock l(m);
  ArmCtl& a = *arms[static_cast<std::size_t>(arm)];
  if (!req) {
    std::string shown = line.substr(0, 80);
    for (char& ch : shown)
      if (static_cast<unsigned char>(ch) < 0x20) ch = ' ';
    return "could not understand: '" + shown + "'\n";
  }
  const double t = now();
  const bool estop = a.safety == core::SafetyMode::RobotEmergencyStop;
  switch (req->command) {
    case DashboardCommand::PowerOn:
      if (estop) return "Failed to execute: power on (emergency stop)\n";
      if (a.robot_mode == core::RobotMode::PowerOff) {
        a.robot_mode = core::RobotMode::PowerOn;
        a.mode_after = core::RobotMode::Idle;
        a.mode_at = t + opt.power_on_delay_s;
      }
      return ur::formatDashboardReply(req->command);
    case DashboardCommand::PowerOff:
      stopProgram(a, "power off", true);
      a.brake_pending = true;
      a.robot_mode = core::RobotMode::PowerOff;
      a.mode_after.reset();
      a.release_after_power_on = false;
      return ur::formatDashboardReply(req->command);
    case DashboardCommand::BrakeRelease:
      if (estop) return "Failed to execute: brake release (emergency stop)\n";
      if (a.robot_mode == core::RobotMode::PowerOff) {
        // Powers on first, then releases (the controller's "brake release" from power off).
        a.robot_mode = core::RobotMode::PowerOn;
        a.mode_after = core::RobotMode::Idle;
        a.mode_at = t + opt.power_on_delay_s;
        a.release_after_power_on = true;
      } else if (a.robot_mode == core::RobotMode::PowerOn) {
        a.release_after_power_on = true;
      } else if (a.robot_mode == core::RobotMode::Idle) {
        a.mode_after = core::RobotMode::Running;
        a.mode_at = t + opt.brake_release_delay_s;
      }
      return ur::formatDashboardReply(req->command);
    case DashboardCommand::Load:
      a.loaded_program = req->program;
      return ur::formatLoadReply(req->program);
    case DashboardCommand::Play:
      if (a.program == ProgramState::Paused) {
        a.program = ProgramState::Running;
        return ur::formatDashboardReply(req->command);
      }
      if (a.program != ProgramState::None) return ur::formatDashboardReply(req->command);
      if (!a.last_script || a.robot_mode != core::RobotMode::Running || a.safety != core::SafetyMode::Normal)
        return "Failed to execute: play\n";
      startProgram(a, *a.last_script,
                   a.loaded_program.empty() ? std::string(ur::kControlProgramName) : a.loaded_program);
      return ur::formatDashboardReply(req->command);
    case DashboardCommand::Stop:
      stopProgram(a, "dashboard stop", true);
      return ur::formatDashboardReply(req->command);
    case DashboardCommand::Pause:
      if (a.program != ProgramState::Running) return "Failed to execute: pause\n";
      a.program = ProgramState::Paused;
      a.brake_pending = true;
      return ur::formatDashboardReply(req->command);
    case DashboardCommand::RobotMode:
      return ur::formatRobotModeReply(a.robot_mode);
    case DashboardCommand::SafetyMode:
      return ur::formatSafetyModeReply(a.safety);
    case DashboardCommand::SafetyStatus:
      return ur::formatSafetyStatusReply(a.safety);
    case DashboardCommand::UnlockProtectiveStop: {
      if (a.safety != core::SafetyMode::ProtectiveStop) {
        return a.safety == core::SafetyMode::Normal ? ur::formatDashboardReply(req->command)
                                                    : "Failed to execute: unlock protective stop\n";
      }
      if (t - a.stop_time < ur::kUnlockDelaySeconds) return ur::formatUnlockRefusal();
      l.unlock();
      // The twin's own stop (if it had one) is released on the cycle thread, which owns it.
      const protocol::Json r = runOnCycle([this, arm] {
        const core::WriteResult w = backend->cell().unlockProtectiveStop(arm);
        std::lock_guard g(m);
        if (!w.ok()) return protocol::Json(w.message);
        arms[static_cast<std::size_t>(arm)]->safety = core::SafetyMode::Normal;
        arms[static_cast<std::size_t>(arm)]->snap.safety_mode = core::SafetyMode::Normal;
        return protocol::Json(nullptr);
      });
      if (!r.is_null()) return ur::formatUnlockRefusal();
      return ur::formatDashboardReply(req->command);
    }
    case DashboardCommand::CloseSafetyPopup:
    case DashboardCommand::ClosePopup:
      return ur::formatDashboardReply(req->command);
    case DashboardCommand::ProgramState: {
      ur::ProgramState ps;
      ps.state = a.program == ProgramState::None     ? ur::ProgramRunState::Stopped
                 : a.program == ProgramState::Paused ? ur::ProgramRunState::Paused
                                                     : ur::ProgramRunState::Playing;
      ps.program = a.program == ProgramState::None ? a.loaded_program : a.program_name;
      if (ps.program.empty()) ps.program = "<unnamed>";
      return ur::formatProgramStateReply(ps);
    }
    case DashboardCommand::Running:
      return ur::formatRunningReply(a.program == ProgramState::Running || a.program == ProgramState::Connecting);
    case DashboardCommand::IsInRemoteControl:
      return ur::formatRemoteControlReply(true);
    case DashboardCommand::PolyscopeVersion: {
      const auto& v = urcontrol_version;
      return ur::formatPolyscopeVersionReply(
          {static_cast<int>(v.major), static_cast<int>(v.minor), static_cast<int>(v.bugfix), static_cast<int>(v.build)},
          generation == ur::ControllerGeneration::Cb3 ? "Jul 21 2021" : "Dec 02 2021");
    }
  }
  return "could not understand: '" + line.substr(0, 80) + "'\n";
}

int UrEmulator::Impl::objRegister(const ArmCtl& a) const {
  if (a.gripper.sta != 3) return 0;
  // After a move request OBJ reads 0 (moving) until the twin has applied it and stepped once.
  if (a.gripper.applied != a.gripper.requested || a.gripper.move_pending || a.gripper.steps_since_apply < 1) return 0;
  return ur::objFromGripperStatus(a.snap.gripper_status);
}

std::string UrEmulator::Impl::gripperReply(ArmCtl& a, const std::string& line) {
  using ur::RobotiqVar;
  const ur::RobotiqRequestParse p = ur::parseRobotiqRequest(line);
  if (!p.ok()) {
    log(a.cfg.arm + ": gripper request refused (" + std::string(ur::robotiqErrorName(p.error)) + "): " + p.why);
    return {};
  }
  const ur::RobotiqRequest& r = *p.request;
  GripperEmu& g = a.gripper;
  const bool estop = a.safety == core::SafetyMode::RobotEmergencyStop;
  const ur::GripperCalibration cal = a.cfg.gripper_calibration;
  if (r.kind == ur::RobotiqRequest::Kind::Get) {
    if (estop) return ur::formatRobotiqUnavailable(r.var_name);
    int v = 0;
    switch (r.var) {
      case RobotiqVar::Act:
        v = g.act;
        break;
      case RobotiqVar::Gto:
        v = g.gto;
        break;
      case RobotiqVar::Atr:
        v = g.atr;
        break;
      case RobotiqVar::Ard:
        v = g.ard;
        break;
      case RobotiqVar::For:
        v = g.force;
        break;
      case RobotiqVar::Spe:
        v = g.speed;
        break;
      case RobotiqVar::Pos:
        v = cal.countFromWidth(a.snap.gripper_width_m);
        break;
      case RobotiqVar::Sta:
        v = g.sta;
        break;
      case RobotiqVar::Pre:
        v = g.pre;
        break;
      case RobotiqVar::Obj:
        v = objRegister(a);
        break;
      case RobotiqVar::Flt:
        v = 0;
        break;
    }
    return ur::formatRobotiqValue(r.var_name, v);
  }
  bool gto_set = false, pos_set = false;
  int pos = g.pre;
  for (const auto& as : r.assignments) {
    switch (as.var) {
      case RobotiqVar::Act:
        if (as.value == 0) {
          g = GripperEmu{};  // reset: STA 0 at once
        } else if (g.act == 0) {
          g.act = 1;
          g.sta = 1;
          g.activation_done_at = now() + opt.gripper_activation_s;
        }
        break;
      case RobotiqVar::Gto:
        g.gto = as.value;
        gto_set = as.value == 1;
        break;
      case RobotiqVar::Atr:
        g.atr = as.value;
        break;
      case RobotiqVar::Ard:
        g.ard = as.value;
        break;
      case RobotiqVar::For:
        g.force = as.value;
        break;
      case RobotiqVar::Spe:
        g.speed = as.value;
        break;
      case RobotiqVar::Pos:
        pos = as.value;
        pos_set = true;
        break;
      default:
        break;  // read-only variables are refused by the parser
    }
  }
  if (pos_set) g.pre = pos;  // PRE echoes the request at once (fact 23: the client polls PRE == p)
  if ((gto_set || (pos_set && g.gto == 1)) && g.sta == 3 && !estop) {
    g.command.width_m = cal.widthFromCount(g.pre);
    g.command.speed_mps = ur::robotiqSpeedFromCount(g.speed);
    g.command.force_n = ur::robotiqForceFromCount(g.force);
    g.move_pending = true;
    ++g.requested;
  }
  return ur::formatRobotiqAck();
}

ServoTimingStats UrEmulator::Impl::stats(const ArmCtl& a) const {
  ServoTimingStats s;
  s.messages = a.messages;
  s.cycles = a.waited_cycles;
  s.missed_cycles = a.missed_cycles;
  s.interval_p50_s = percentile(a.intervals, 0.5);
  s.interval_p99_s = percentile(a.intervals, 0.99);
  s.interval_max_s = a.intervals.empty() ? 0.0 : *std::max_element(a.intervals.begin(), a.intervals.end());
  s.latency_p50_s = percentile(a.latencies, 0.5);
  s.latency_p99_s = percentile(a.latencies, 0.99);
  s.latency_max_s = a.latencies.empty() ? 0.0 : *std::max_element(a.latencies.begin(), a.latencies.end());
  return s;
}

void UrEmulator::Impl::resetStats(ArmCtl& a) {
  a.intervals.clear();
  a.latencies.clear();
  a.messages = a.waited_cycles = a.missed_cycles = 0;
  a.last_msg_at.reset();
}

// --- the reverse-interface connect-back (fact 1: 5 tries, 0.2 s apart)

void UrEmulator::Impl::connectorLoop(int arm) {
  ArmCtl& a = *arms[static_cast<std::size_t>(arm)];
  std::uint64_t handled = 0;
  std::unique_lock l(m);
  for (;;) {
    cv.wait(l, [&] { return stopping || (a.connect_params && a.program_gen != handled); });
    if (stopping) return;
    handled = a.program_gen;
    const ur::ControlScriptParameters params = *a.connect_params;
    const std::string from = a.cfg.robot_address;
    bool connected = false;
    std::string last_error;
    for (int attempt = 0; attempt < 5 && !connected; ++attempt) {
      if (attempt > 0) {
        cv.wait_for(l, std::chrono::duration<double>(opt.reverse_connect_interval_s),
                    [&] { return stopping || a.program_gen != handled; });
      }
      if (stopping) return;
      if (a.program_gen != handled) break;
      l.unlock();
      ur::TcpStream s;
      const ur::TcpStatus st = ur::TcpStream::connect({params.pc_address, params.reverse_port}, 0.2, s, from);
      l.lock();
      if (stopping) return;
      if (a.program_gen != handled) break;  // stopped or replaced meanwhile
      if (!st.ok()) {
        last_error = st.message;
        continue;
      }
      connected = true;
      a.reverse = adopt(std::move(s), SocketKind::Reverse, arm);
      a.program = ProgramState::Running;
      a.connect_params.reset();
      log(a.cfg.arm + ": reverse interface connected to " + params.pc_address + ":" +
          std::to_string(params.reverse_port));
    }
    if (!connected && a.program_gen == handled && a.program == ProgramState::Connecting) {
      text(a,
           "External Control: could not connect to " + params.pc_address + ":" + std::to_string(params.reverse_port) +
               " (" + last_error + ")",
           1);
      stopProgram(a, "reverse interface connection failed", false);
    }
  }
}

// --- UrEmulator

UrEmulator::UrEmulator(const core::CellDescription& cell, EmulatorOptions options)
    : impl_(std::make_unique<Impl>(cell, std::move(options))) {}
UrEmulator::~UrEmulator() { stop(); }
void UrEmulator::start() { impl_->start(); }
void UrEmulator::stop() { impl_->stop(); }
int UrEmulator::armCount() const { return static_cast<int>(impl_->arms.size()); }
ur::RobotPorts UrEmulator::ports(int arm) const { return armConfig(arm).ports; }
int UrEmulator::secondaryPort(int arm) const {
  std::lock_guard l(impl_->m);
  return impl_->arms.at(static_cast<std::size_t>(arm))->secondary_port;
}
std::string UrEmulator::address(int arm) const { return armConfig(arm).robot_address; }
const ur::UrArmConfig& UrEmulator::armConfig(int arm) const {
  std::lock_guard l(impl_->m);
  return impl_->arms.at(static_cast<std::size_t>(arm))->cfg;
}
ur::TcpEndpoint UrEmulator::controlEndpoint() const {
  std::lock_guard l(impl_->m);
  return impl_->control_at;
}
double UrEmulator::controlPeriod() const { return impl_->period; }
ur::ControllerGeneration UrEmulator::generation() const { return impl_->generation; }
protocol::Json UrEmulator::control(const protocol::Json& request) { return impl_->control(request); }
std::int64_t UrEmulator::cycleCount() const {
  std::lock_guard l(impl_->m);
  return impl_->cycle;
}
bool UrEmulator::waitForCycle(std::int64_t target, double timeout_s) const {
  std::unique_lock l(impl_->m);
  return impl_->cycle_cv.wait_for(l, std::chrono::duration<double>(timeout_s), [&] {
    return impl_->cycle >= target || impl_->stopping;
  }) && impl_->cycle >= target;
}
double UrEmulator::controllerTime() const {
  std::lock_guard l(impl_->m);
  return impl_->now();
}
ServoTimingStats UrEmulator::servoStats(int arm) const {
  std::lock_guard l(impl_->m);
  return impl_->stats(*impl_->arms.at(static_cast<std::size_t>(arm)));
}

}  // namespace twinsert::ursim
