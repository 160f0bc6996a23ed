#include "twinsert/ur/ur_cell.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>
#include <stdexcept>
#include <thread>

#include "twinsert/ur/clients.hpp"
#include "twinsert/ur/control_script.hpp"
#include "twinsert/ur/modes.hpp"
#include "twinsert/ur/rtde_client.hpp"

namespace twinsert::ur {

namespace {
using Clock = std::chrono::steady_clock;
using core::GripperStatus;

double secondsSince(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }
std::string versionText(const RtdeUrControlVersion& v) {
  return std::to_string(v.major) + "." + std::to_string(v.minor) + "." + std::to_string(v.bugfix) + "." +
         std::to_string(v.build);
}
}  // namespace

std::string_view urArmPhaseName(UrArmPhase phase) {
  switch (phase) {
    case UrArmPhase::Disconnected:
      return "disconnected";
    case UrArmPhase::Connected:
      return "connected";
    case UrArmPhase::Starting:
      return "starting";
    case UrArmPhase::Ready:
      return "ready";
  }
  return "unknown";
}

struct UrCell::Arm {
  Arm(const core::ArmDescription& d, const UrArmConfig& c)
      : desc(d), kinematics(d.kinematics()), limits(core::armLimitsOf(d)), config(c) {}

  core::ArmDescription desc;
  core::ArmKinematics kinematics;
  core::ArmLimits limits;
  UrArmConfig config;

  RtdeClient rtde;
  DashboardClient dashboard;
  RobotiqClient gripper;
  Ft300Client ft;
  ReverseServer reverse;
  std::thread supervisor;
  std::thread gripper_worker;

  // Shared between the supervisor, the gripper worker and the control thread.
  mutable std::mutex mutex;
  std::condition_variable wake;
  bool stopping = false;
  bool startup_requested = false;
  bool starting = false;
  bool links_up = false;
  bool gripper_active = false;
  std::string supervisor_reason;  // the last connect or start-up failure
  std::string controller_version;
  std::optional<core::GripperCommand> gripper_pending;
  std::uint64_t gripper_requested = 0, gripper_done = 0;
  double gripper_width_m = 0.0;
  bool gripper_width_read = false;  // a position has come back: until then the width is not known
  GripperStatus gripper_status = GripperStatus::AtTarget;
  bool ready = false;  // written by the control thread, read by status()
  // A start-up succeeded on the supervisor's side and the control thread has not yet confirmed
  // the arm Ready (or given up after kConfirmCycles): status() still says Starting.
  bool confirm_pending = false;
  std::string ready_reason;  // idem

  // Control thread only.
  std::uint64_t rtde_connection = 0;  // RtdeClient::connectionCount() the sequence below belongs to
  int confirm_cycles = 0;
  std::uint64_t last_sequence = 0;
  std::uint64_t last_advance = 0;  // packages the last cycle moved on by (1 when in step)
  bool have_sample = false;
  bool stale = false;
  RtdeState sample;
  core::ArmState state;
  core::Joint6 target = core::Joint6::Zero(), sent_target = core::Joint6::Zero(), velocity = core::Joint6::Zero();
  bool have_target = false;
  bool braking = false;
  std::uint64_t seeded_connection = 0;
  core::Vector6d wrench_offset = core::Vector6d::Zero();
  std::uint64_t ft_frames = 0;
  double ft_last_frame_time_s = -1.0;
  std::uint64_t missed_count = 0;
  std::uint64_t missed_packages = 0;  // shared copy of missed_count

  TcpEndpoint robot(int port) const { return {config.robot_address, port}; }
};

UrCell::UrCell(const core::CellDescription& cell, const UrCellConfig& config, const UrCellOptions& options)
    : period_(config.controlPeriod()), options_(options) {
  if (config.arms.size() != cell.arms.size())
    throw std::invalid_argument("the UR configuration has " + std::to_string(config.arms.size()) + " arms, the cell " +
                                std::to_string(cell.arms.size()));
  for (std::size_t i = 0; i < cell.arms.size(); ++i) {
    names_.push_back(cell.arms[i].name);
    auto a = std::make_unique<Arm>(cell.arms[i], config.arms[i]);
    a->state.q = cell.arms[i].home_q;
    a->state.q_target = cell.arms[i].home_q;
    a->state.T_world_tcp = a->kinematics.tcpInWorld(a->state.q);
    a->state.robot_mode = core::RobotMode::Disconnected;
    a->state.gripper_width_m = cell.arms[i].jaw_max_width;
    a->ready_reason = "not connected yet";
    const std::string why = a->reverse.listen({config.arms[i].pc_address, config.arms[i].reverse_port});
    if (!why.empty()) throw std::invalid_argument(names_.back() + " arm: " + why);
    arms_.push_back(std::move(a));
  }
  for (auto& a : arms_) {
    Arm* p = a.get();
    p->supervisor = std::thread([this, p] { supervise(*p); });
    p->gripper_worker = std::thread([this, p] {
      // The gripper worker: runs the URCap's move sequence for each new command and otherwise
      // polls POS and OBJ, so that read() reports the width and the grasp without blocking.
      for (;;) {
        std::optional<core::GripperCommand> command;
        std::uint64_t sequence = 0;
        {
          std::unique_lock lock(p->mutex);
          p->wake.wait_for(lock, std::chrono::duration<double>(options_.gripper_poll_s),
                           [&] { return p->stopping || p->gripper_requested > p->gripper_done; });
          if (p->stopping) return;
          if (!p->gripper_active) continue;
          if (p->gripper_requested > p->gripper_done) {
            command = p->gripper_pending;
            sequence = p->gripper_requested;
          }
        }
        const double t = options_.request_timeout_s;
        auto publish = [&](std::optional<int> obj, std::optional<int> pos) {
          std::lock_guard lock(p->mutex);
          if (pos) {
            p->gripper_width_m = p->config.gripper_calibration.widthFromCount(*pos);
            p->gripper_width_read = true;
          }
          if (obj)
            if (auto s = gripperStatusFromObj(*obj)) p->gripper_status = *s;
        };
        auto poll = [&]() -> std::optional<int> {
          const RobotiqCheck obj = p->gripper.get(RobotiqVar::Obj, t);
          const RobotiqCheck pos = p->gripper.get(RobotiqVar::Pos, t);
          publish(obj.ok() ? std::optional(obj.value) : std::nullopt,
                  pos.ok() ? std::optional(pos.value) : std::nullopt);
          return obj.ok() ? std::optional(obj.value) : std::nullopt;
        };
        if (!command) {
          poll();
          continue;
        }
        const int count = p->config.gripper_calibration.countFromWidth(command->width_m);
        const RobotiqAssignment set[] = {{RobotiqVar::Pos, count},
                                         {RobotiqVar::Spe, robotiqSpeedCount(command->speed_mps)},
                                         {RobotiqVar::For, robotiqForceCount(command->force_n)},
                                         {RobotiqVar::Gto, 1}};
        bool done = p->gripper.set(set, t).ok();
        // Fact 23: the request is taken once PRE echoes it; the motion ends when OBJ leaves 0.
        const auto start = Clock::now();
        while (done && secondsSince(start) < options_.gripper_move_timeout_s) {
          const RobotiqCheck pre = p->gripper.get(RobotiqVar::Pre, t);
          if (!pre.ok()) {
            done = false;
            break;
          }
          if (pre.value == count) break;
        }
        while (done && secondsSince(start) < options_.gripper_move_timeout_s) {
          {
            std::lock_guard lock(p->mutex);
            if (p->stopping || p->gripper_requested != sequence) break;  // a newer command replaces it
          }
          const std::optional<int> obj = poll();
          if (!obj) {
            done = false;
            break;
          }
          if (*obj != 0) break;
          std::this_thread::sleep_for(std::chrono::milliseconds(1));  // the URCap's polling pace
        }
        std::lock_guard lock(p->mutex);
        if (p->gripper_requested == sequence) p->gripper_done = sequence;
      }
    });
  }
}

UrCell::~UrCell() {
  for (auto& a : arms_) {
    {
      std::lock_guard lock(a->mutex);
      a->stopping = true;
    }
    a->wake.notify_all();
    // Tell the program to end, as URCL's stopControl does, so the arm stops at once.
    a->reverse.send(stopMessage(), 0.05);
    // Shut every link down first: a supervisor in a start-up step or a worker in a request then
    // returns at once instead of at its timeout, so the server stops promptly.
    a->reverse.close();
    a->rtde.disconnect();
    a->gripper.shutdown();
    a->dashboard.shutdown();
    a->ft.disconnect();
  }
  for (auto& a : arms_) {
    if (a->supervisor.joinable()) a->supervisor.join();
    if (a->gripper_worker.joinable()) a->gripper_worker.join();
    a->gripper.disconnect();
    a->dashboard.disconnect();
  }
}

UrCell::Arm& UrCell::arm(int index) {
  if (index < 0 || index >= static_cast<int>(arms_.size()))
    throw std::out_of_range("the UR cell has no arm " + std::to_string(index));
  return *arms_[static_cast<std::size_t>(index)];
}
const UrCell::Arm& UrCell::arm(int index) const { return const_cast<UrCell*>(this)->arm(index); }

core::ArmLimits UrCell::limits(int index) const { return arm(index).limits; }
core::ArmState UrCell::read(int index) const { return arm(index).state; }

// --- supervisor -----------------------------------------------------------------------------------

namespace {

// Connects every robot-side link of an arm; the reason of the first failure, empty on success.
std::string connectLinks(RtdeClient& rtde, DashboardClient& dashboard, RobotiqClient& gripper, Ft300Client& ft,
                         const UrArmConfig& c, const UrCellOptions& o, std::string& version) {
  const TcpEndpoint rtde_at{c.robot_address, c.ports.rtde};
  RtdeClientOptions ro;
  ro.handshake_timeout_s = o.connect_timeout_s;
  if (std::string why = rtde.connect(rtde_at, ro); !why.empty()) return why;
  const bool cb3 = rtde.controllerVersion().isCb3();
  if (cb3 != (c.generation == ControllerGeneration::Cb3)) {
    rtde.disconnect();
    return "the controller at " + c.robot_address + " is " + (cb3 ? "a CB3" : "an e-Series") +
           " controller, the cell file says " + std::string(generationName(c.generation));
  }
  version = versionText(rtde.controllerVersion());
  if (std::string why = dashboard.connect({c.robot_address, c.ports.dashboard}, o.connect_timeout_s); !why.empty())
    return why;
  if (std::string why = gripper.connect({c.robot_address, c.ports.gripper}, o.connect_timeout_s); !why.empty())
    return why;
  if (std::string why = ft.connect({c.robot_address, c.ports.ft300}, o.connect_timeout_s); !why.empty()) return why;
  return {};
}

}  // namespace

void UrCell::supervise(Arm& a) {
  double backoff = options_.reconnect_min_s;
  auto waitOrStop = [&](double s) {
    std::unique_lock lock(a.mutex);
    a.wake.wait_for(lock, std::chrono::duration<double>(s), [&] { return a.stopping || a.startup_requested; });
    return !a.stopping;
  };
  auto setReason = [&](const std::string& why) {
    std::lock_guard lock(a.mutex);
    a.supervisor_reason = why;
  };
  // Waits for an RTDE robot mode, failing on a safety stop or the timeout.
  auto waitForMode = [&](core::RobotMode wanted, const char* step) -> std::string {
    const auto start = Clock::now();
    std::uint64_t seq = 0;
    while (secondsSince(start) < options_.startup_step_timeout_s) {
      const auto s = a.rtde.waitForState(seq, 0.5);
      if (!s) {
        if (!a.rtde.connected()) return std::string(step) + ": RTDE lost (" + a.rtde.lostReason() + ")";
        continue;
      }
      seq = s->sequence;
      if (static_cast<int>(s->state.robot_mode) == static_cast<int>(wanted)) return {};
      if (s->state.safety_mode != RtdeSafetyMode::Normal && s->state.safety_mode != RtdeSafetyMode::Reduced)
        return std::string(step) + ": safety mode " + std::string(rtdeSafetyModeName(s->state.safety_mode));
    }
    return std::string(step) + ": the robot did not reach " + std::string(robotModeName(wanted)) + " within " +
           std::to_string(options_.startup_step_timeout_s) + " s";
  };
  auto runStartup = [&]() -> std::string {
    const double t = options_.request_timeout_s;
    if (a.config.generation == ControllerGeneration::ESeries) {
      const DashboardReply remote = a.dashboard.request(DashboardCommand::IsInRemoteControl, t);
      if (remote.ok() && remote.flag && !*remote.flag)
        return "the robot is in local control: switch the teach pendant to remote control";
    }
    const auto latest = a.rtde.waitForState(0, options_.startup_step_timeout_s);
    if (!latest) return "no RTDE state within " + std::to_string(options_.startup_step_timeout_s) + " s";
    // Right after an unlock the newest package may still show the stop: give it a moment.
    auto normal = [](const RtdeState& st) {
      return st.safety_mode == RtdeSafetyMode::Normal || st.safety_mode == RtdeSafetyMode::Reduced;
    };
    RtdeClient::Sample current = *latest;
    for (const auto since = Clock::now(); !normal(current.state) && secondsSince(since) < 2.0;) {
      const auto next = a.rtde.waitForState(current.sequence, 0.5);
      if (!next) break;
      current = *next;
    }
    const RtdeState& s = current.state;
    if (!normal(s))
      return "safety mode " + std::string(rtdeSafetyModeName(s.safety_mode)) +
             ": unlock the protective stop or release the emergency stop first";
    if (s.robot_mode == RtdeRobotMode::PowerOff) {
      if (const DashboardReply r = a.dashboard.request(DashboardCommand::PowerOn, t); !r.ok())
        return "power on: " + r.why;
      if (std::string why = waitForMode(core::RobotMode::Idle, "power on"); !why.empty()) return why;
    }
    if (a.rtde.latest() && a.rtde.latest()->state.robot_mode != RtdeRobotMode::Running) {
      if (const DashboardReply r = a.dashboard.request(DashboardCommand::BrakeRelease, t); !r.ok())
        return "brake release: " + r.why;
      if (std::string why = waitForMode(core::RobotMode::Running, "brake release"); !why.empty()) return why;
    }
    bool active = false;
    {
      std::lock_guard lock(a.mutex);
      active = a.gripper_active;
    }
    if (!active) {
      if (const RobotiqCheck g = a.gripper.run(robotiqActivationSequence(), options_.startup_step_timeout_s); !g.ok())
        return "gripper activation: " + g.why;
      std::lock_guard lock(a.mutex);
      a.gripper_active = true;
    }
    if (!a.reverse.robotConnected()) {
      const std::uint64_t before = a.reverse.connections();
      ControlScriptParameters p;
      p.pc_address = a.config.pc_address;
      p.reverse_port = a.reverse.endpoint().port;
      if (std::string why = sendProgram(a.robot(a.config.ports.primary), makeControlScript(p), t); !why.empty())
        return "program: " + why;
      if (!a.reverse.waitForConnection(before, options_.startup_step_timeout_s)) {
        const std::string text = a.rtde.lastTextMessage();
        return "the program did not connect back to " + a.reverse.endpoint().text() + " within " +
               std::to_string(options_.startup_step_timeout_s) + " s" +
               (text.empty() ? "" : " (controller: " + text + ")");
      }
    }
    return {};
  };

  for (;;) {
    {
      std::lock_guard lock(a.mutex);
      if (a.stopping) return;
    }
    const bool lost = !a.rtde.connected() || !a.ft.connected() || !a.dashboard.connected() || !a.gripper.connected();
    if (lost) {
      std::string why = a.rtde.connected() ? std::string{} : a.rtde.lostReason();
      if (why.empty() && !a.ft.connected()) why = a.ft.lostReason();
      a.rtde.disconnect();
      a.ft.disconnect();
      a.dashboard.disconnect();
      a.gripper.disconnect();
      a.reverse.dropRobot();  // without state, nothing is sent to the arm; the program halts itself
      {
        std::lock_guard lock(a.mutex);
        if (a.links_up) a.supervisor_reason = "connection lost" + (why.empty() ? "" : ": " + why);
        a.links_up = false;
        a.gripper_active = false;
      }
      std::string version;
      if (std::string err = connectLinks(a.rtde, a.dashboard, a.gripper, a.ft, a.config, options_, version);
          !err.empty()) {
        a.rtde.disconnect();
        a.ft.disconnect();
        a.dashboard.disconnect();
        a.gripper.disconnect();
        setReason(err);
        if (!waitOrStop(backoff)) return;
        backoff = std::min(2.0 * backoff, options_.reconnect_max_s);
        continue;
      }
      backoff = options_.reconnect_min_s;
      std::lock_guard lock(a.mutex);
      a.links_up = true;
      a.controller_version = version;
      a.supervisor_reason = "connected; not started (cell.startup)";
    }
    bool start = false;
    {
      std::lock_guard lock(a.mutex);
      start = a.startup_requested;
      a.startup_requested = false;
      a.starting = start;
    }
    if (start) {
      const std::string why = runStartup();
      std::lock_guard lock(a.mutex);
      a.starting = false;
      a.supervisor_reason = why.empty() ? "" : "start-up failed: " + why;
      a.confirm_pending = why.empty();
    }
    if (!waitOrStop(0.05)) return;
  }
}

void UrCell::requestStartup(int index) {
  for (int i = 0; i < static_cast<int>(arms_.size()); ++i) {
    if (index != -1 && index != i) continue;
    Arm& a = *arms_[static_cast<std::size_t>(i)];
    {
      std::lock_guard lock(a.mutex);
      a.startup_requested = true;
    }
    a.wake.notify_all();
  }
}

std::string UrCell::startup(double timeout_s) {
  requestStartup(-1);
  const auto start = Clock::now();
  int in_step_cycles = 0;
  // The supervisors work while this thread cycles: the program's first message must come from here.
  while (secondsSince(start) < timeout_s) {
    waitForNextCycle();
    if (allReady()) {
      bool busy = false;
      for (auto& a : arms_) {
        std::lock_guard lock(a->mutex);
        busy = busy || a->starting || a->startup_requested || a->confirm_pending;
      }
      // Ready, and in step with the controllers: a few cycles of exactly one package each, so the
      // first cycles after start-up do not skip a package that came before the loop's rhythm.
      bool in_step = true;
      for (auto& a : arms_) in_step = in_step && a->last_advance == 1;
      in_step_cycles = in_step ? in_step_cycles + 1 : 0;
      if (!busy && in_step_cycles >= 5) return {};
    }
  }
  std::string reasons;
  for (std::size_t i = 0; i < arms_.size(); ++i) {
    const UrArmStatus s = status(static_cast<int>(i));
    if (s.phase != UrArmPhase::Ready) reasons += (reasons.empty() ? "" : "; ") + s.arm + ": " + s.reason;
  }
  return reasons.empty() ? "start-up did not finish" : reasons;
}

bool UrCell::allReady() const {
  for (const auto& a : arms_) {
    std::lock_guard lock(a->mutex);
    if (!a->ready) return false;
  }
  return true;
}

UrArmStatus UrCell::status(int index) const {
  const Arm& a = arm(index);
  UrArmStatus s;
  s.arm = a.desc.name;
  s.robot_address = a.config.robot_address;
  s.rtde = a.rtde.connected();
  s.ft300 = a.ft.connected();
  s.gripper = a.gripper.connected();
  s.dashboard = a.dashboard.connected();
  s.program = a.reverse.robotConnected();
  s.last_text_message = a.rtde.lastTextMessage();
  std::lock_guard lock(a.mutex);
  s.controller_version = a.controller_version;
  s.missed_packages = a.missed_packages;
  if (a.ready) {
    s.phase = UrArmPhase::Ready;
  } else {
    s.phase = a.starting || a.startup_requested || a.confirm_pending ? UrArmPhase::Starting
              : a.links_up                                           ? UrArmPhase::Connected
                                                                     : UrArmPhase::Disconnected;
    s.reason = a.ready_reason;
    if (!a.supervisor_reason.empty() && (!a.links_up || s.reason.find("not running") != std::string::npos ||
                                         s.reason.find("not connected") != std::string::npos))
      s.reason += " (" + a.supervisor_reason + ")";
  }
  return s;
}

// --- control thread -------------------------------------------------------------------------------

core::WriteResult UrCell::write(int index, const core::ArmCommand& command) {
  if (index < 0 || index >= static_cast<int>(arms_.size()))
    return core::WriteResult::fail(core::CommandError::UnknownArm, "no arm with index " + std::to_string(index));
  Arm& a = *arms_[static_cast<std::size_t>(index)];
  const core::Joint6 reference = a.have_target ? a.target : a.state.q;
  if (core::WriteResult r = core::validateArmCommand(command, a.limits, reference, period_); !r.ok()) return r;
  const bool acts = command.motion == core::MotionCommand::Servo || command.gripper.has_value();
  bool ready = false;
  std::string why;
  {
    std::lock_guard lock(a.mutex);
    ready = a.ready;
    why = a.ready_reason;
  }
  if (acts && !ready)
    return core::WriteResult::fail(core::CommandError::NotReady, "the " + a.desc.name + " arm is not ready: " + why);
  if (command.motion == core::MotionCommand::Servo) {
    a.target = command.q_servo;
    a.braking = false;
  } else if (command.motion == core::MotionCommand::Stop && a.have_target) {
    a.braking = true;
  }
  if (command.gripper) {
    {
      std::lock_guard lock(a.mutex);
      a.gripper_pending = *command.gripper;
      ++a.gripper_requested;
    }
    a.wake.notify_all();
    a.state.gripper_status = GripperStatus::Moving;
  }
  // Zeroing is the backend's (UR_PROTOCOLS fact 25): the raw reading now becomes the offset.
  if (command.zero_wrist_sensor) a.wrench_offset = a.ft.latest().wrench;
  return {};
}

namespace {

// One cycle of the PC-side brake: every joint's speed shrinks by deceleration × period toward 0.
bool brakeStep(core::Joint6& target, core::Joint6& velocity, double deceleration, double period) {
  bool moving = false;
  for (int j = 0; j < 6; ++j) {
    const double v = velocity[j];
    const double slower = std::max(0.0, std::abs(v) - deceleration * period);
    velocity[j] = std::copysign(slower, v);
    target[j] += velocity[j] * period;
    moving = moving || slower > 0.0;
  }
  return moving;
}

}  // namespace

void UrCell::waitForNextCycle() {
  const double timeout_s = std::max(options_.read_timeout_periods * period_, options_.read_timeout_min_s);
  const int timeout_ms = std::max(1, static_cast<int>(std::lround(timeout_s * 1000.0)));
  for (auto& ap : arms_) {
    Arm& a = *ap;
    if (!a.reverse.robotConnected() || !a.have_sample || a.stale) {
      a.have_target = false;  // re-seed from actual_q when the program runs again
      continue;
    }
    const std::uint64_t connection = a.reverse.connections();
    if (!a.have_target || connection != a.seeded_connection) {
      a.target = a.state.q;
      a.sent_target = a.state.q;
      a.velocity.setZero();
      a.braking = false;
      a.have_target = true;
      a.seeded_connection = connection;
    }
    if (a.braking) {
      a.braking = brakeStep(a.target, a.velocity, options_.brake_deceleration_rad_s2, period_);
    } else {
      a.velocity = (a.target - a.sent_target) / period_;
    }
    a.sent_target = a.target;
    const ReverseBuild m = makeReverseMessage(timeout_ms, a.target, ControlMode::Servoj);
    if (!m.ok() || !a.reverse.send(m.message, period_)) a.have_target = false;
  }
  bool any = false;
  for (auto& ap : arms_) {
    Arm& a = *ap;
    const double wait_s = a.config.stale_timeout_s > 0.0 ? a.config.stale_timeout_s : options_.stale_periods * period_;
    if (!a.rtde.connected()) {
      a.have_sample = false;
      continue;
    }
    any = true;
    if (a.rtde.connectionCount() != a.rtde_connection) {
      // A new stream: its packages count from 1 again, and nothing of the old one holds.
      a.rtde_connection = a.rtde.connectionCount();
      a.last_sequence = 0;
      a.have_sample = false;
    }
    const auto s = a.rtde.waitForState(a.last_sequence, wait_s);
    if (!s) {
      a.stale = true;
      continue;
    }
    if (a.have_sample && s->sequence > a.last_sequence + 1) a.missed_count += s->sequence - a.last_sequence - 1;
    a.last_advance = a.have_sample ? s->sequence - a.last_sequence : 1;
    a.last_sequence = s->sequence;
    a.sample = s->state;
    a.have_sample = true;
    a.stale = false;
  }
  // A package that came while this loop waited on another arm is taken too: the newest state of
  // every arm, so that no arm trails the others by a package for good.
  for (auto& ap : arms_) {
    Arm& a = *ap;
    if (!a.have_sample || a.rtde.connectionCount() != a.rtde_connection) continue;
    const auto s = a.rtde.latest();
    if (!s || s->sequence <= a.last_sequence) continue;
    a.missed_count += s->sequence - a.last_sequence - 1;
    a.last_advance += s->sequence - a.last_sequence;
    a.last_sequence = s->sequence;
    a.sample = s->state;
  }
  // Without a controller there is no clock to follow: keep the loop at its period.
  if (!any) std::this_thread::sleep_for(std::chrono::duration<double>(period_));

  for (auto& ap : arms_) {
    Arm& a = *ap;
    core::ArmState& st = a.state;
    std::string why;
    if (!a.rtde.connected()) {
      st.robot_mode = core::RobotMode::Disconnected;
      why = "RTDE not connected" + (a.rtde.lostReason().empty() ? "" : " (" + a.rtde.lostReason() + ")");
    } else if (a.have_sample) {
      const RtdeState& s = a.sample;
      st.time_s = s.timestamp_s;
      st.q = s.actual_q_rad;
      st.qd = s.actual_qd_rad_s;
      st.T_world_tcp = a.kinematics.tcpInWorld(st.q);
      st.robot_mode = toCoreRobotMode(s.robot_mode).value_or(core::RobotMode::Disconnected);
      st.safety_mode = toCoreSafetyMode(s.safety_mode).value_or(core::SafetyMode::Fault);
      if (a.stale) {
        why = a.config.stale_timeout_s > 0.0
                  ? "RTDE stream stale: no package for " + std::to_string(a.config.stale_timeout_s) + " s"
                  : "RTDE stream stale: no package for " + std::to_string(options_.stale_periods) + " periods";
      } else if (st.safety_mode != core::SafetyMode::Normal && st.safety_mode != core::SafetyMode::Reduced) {
        why = "safety mode " + std::string(safetyModeName(st.safety_mode));
      } else if (st.robot_mode != core::RobotMode::Running) {
        why = "robot mode " + std::string(robotModeName(st.robot_mode));
      }
    } else {
      why = "no RTDE state yet";
    }
    st.q_target = a.have_target ? a.target : a.sample.target_q_rad;
    // Hold the wrench of the last frame; a stream that stops is a reason, not a zero.
    const Ft300Client::Reading ft = a.ft.latest();
    if (ft.frames != a.ft_frames) {
      a.ft_frames = ft.frames;
      a.ft_last_frame_time_s = st.time_s;
    }
    st.wrench_sensor = ft.wrench - a.wrench_offset;
    if (why.empty() && !a.ft.connected()) why = "FT300 stream not connected";
    if (why.empty() && (a.ft_last_frame_time_s < 0.0 || st.time_s - a.ft_last_frame_time_s > options_.ft_stale_s))
      why = "FT300 stream stale";
    if (why.empty() && !a.reverse.robotConnected()) {
      const std::string text = a.rtde.lastTextMessage();
      why = "the control program is not running" + (text.empty() ? "" : " (controller: " + text + ")");
    }
    std::lock_guard lock(a.mutex);
    if (why.empty() && !a.gripper_active) why = "the gripper is not activated";
    if (why.empty() && !a.gripper.connected()) why = "gripper not connected";
    if (why.empty() && !a.gripper_width_read) why = "the gripper's position has not been read yet";
    st.gripper_width_m = a.gripper_width_m;
    st.gripper_status = a.gripper_requested > a.gripper_done ? GripperStatus::Moving : a.gripper_status;
    a.ready = why.empty();
    a.ready_reason = why;
    constexpr int kConfirmCycles = 25;  // a program that connected back is streaming within these
    if (a.confirm_pending) {
      if (a.ready || ++a.confirm_cycles >= kConfirmCycles) {
        a.confirm_pending = false;
        a.confirm_cycles = 0;
      }
    }
    a.missed_packages = a.missed_count;
  }
}

core::WriteResult UrCell::unlockProtectiveStop(int index) {
  if (index < 0 || index >= static_cast<int>(arms_.size()))
    return core::WriteResult::fail(core::CommandError::UnknownArm, "no arm with index " + std::to_string(index));
  Arm& a = *arms_[static_cast<std::size_t>(index)];
  const DashboardReply r = a.dashboard.request(DashboardCommand::UnlockProtectiveStop, options_.request_timeout_s);
  if (!r.ok()) return core::WriteResult::fail(core::CommandError::NotReady, "unlock protective stop: " + r.why);
  requestStartup(index);  // the program ended with the stop: send it again
  return {};
}

}  // namespace twinsert::ur
