// Internals of UrEmulator, shared by emulator.cpp (the cycle and the controller model),
// sessions.cpp (the socket servers) and control.cpp (the control requests). Not installed.
//
// Locking: Impl::m guards every field below that more than one thread touches (the controller
// state, the connection lists, the stats). Connection has its own mutex for its send queue; the
// order is always Impl::m, then Connection::m_ (a writer never takes Impl::m). The twin is touched
// by the cycle thread only (or by a task it runs); other threads read the snapshot `snap`.
#pragma once

#include <array>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <exception>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "twinsert/core/cell.hpp"
#include "twinsert/core/cell_interface.hpp"
#include "twinsert/server/backend.hpp"
#include "twinsert/ur/control_script.hpp"
#include "twinsert/ur/reverse_interface.hpp"
#include "twinsert/ur/rtde.hpp"
#include "twinsert/ur/tcp.hpp"
#include "twinsert/ursim/emulator.hpp"

namespace twinsert::ursim {

using Clock = std::chrono::steady_clock;

enum class SocketKind { Rtde, Dashboard, Primary, Gripper, Ft300, Reverse, Control };
std::string_view socketKindName(SocketKind kind);
std::optional<SocketKind> socketKindFromName(std::string_view name);

// One TCP connection with its own writer thread: senders queue bytes (optionally not before a
// time, for the RTDE delay fault) and never block on a slow peer. A peer that leaves more than
// `max_queue` writes unsent, or does not take bytes for kWriteTimeoutS, is dropped, as a
// controller drops an RTDE client that stops reading (fact 18).
class Connection {
 public:
  static constexpr double kWriteTimeoutS = 10.0;

  Connection(ur::TcpStream stream, SocketKind kind, int arm, std::uint64_t id, const std::atomic<bool>* split,
             std::size_t max_queue);
  ~Connection();  // closes, joins the writer (the reader is joined by whoever owns the connection)
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  void startWriter();
  // False when closed (the bytes are dropped). Closes the connection when the queue is full.
  bool send(std::string bytes, Clock::time_point not_before = {});
  bool send(const std::vector<std::uint8_t>& bytes, Clock::time_point not_before = {});
  // Waits (at most timeout_s) until everything queued has been written, then closes.
  void flushAndClose(double timeout_s);
  void close();  // shuts the socket down: wakes the reader and the writer; safe from any thread
  bool closed() const { return closed_.load(); }

  ur::TcpStream& stream() { return stream_; }
  SocketKind kind() const { return kind_; }
  int arm() const { return arm_; }
  std::uint64_t id() const { return id_; }

  std::thread reader;                    // runs the session; joined by Impl::reap / stop
  std::atomic<bool> reader_done{false};  // set as the session's last act

 private:
  void writerLoop();
  struct Out {
    std::string bytes;
    Clock::time_point not_before;
  };
  ur::TcpStream stream_;
  SocketKind kind_;
  int arm_;
  std::uint64_t id_;
  const std::atomic<bool>* split_;  // write byte by byte while set (fault); never null
  std::size_t max_queue_;
  std::mutex m_;
  std::condition_variable cv_;
  std::deque<Out> queue_;
  bool writing_ = false;  // the writer holds bytes taken from the queue
  std::atomic<bool> closed_{false};
  std::thread writer_;
};

// An RTDE client's output stream, read by the cycle thread.
struct RtdeOut {
  std::optional<ur::RtdeRecipe> recipe;
  int every_n = 1;  // send on cycles k with k % every_n == 0
  bool started = false;
};

struct ReverseInbox {
  ur::ReverseDecode decode;
  Clock::time_point at;
  std::int64_t state_cycle = -1;  // the newest state sent when it came
};

enum class ProgramState { None, Connecting, Running, Paused };

// The emulated Robotiq 2F-85 registers (facts 22-24).
struct GripperEmu {
  int act = 0, gto = 0, atr = 0, ard = 0, force = 0, speed = 0, pre = 0, sta = 0;
  double activation_done_at = -1.0;  // controller time when STA becomes 3 (while STA is 1)
  bool move_pending = false;         // a move for the cycle thread to apply
  core::GripperCommand command;
  std::uint64_t requested = 0, applied = 0;  // move sequence numbers
  int steps_since_apply = 0;                 // twin steps since the last move was applied
};

struct ArmCtl {
  ur::UrArmConfig cfg;  // ports as bound
  int secondary_port = -1;
  core::ArmLimits limits;
  core::UrKinematics ur_kin{core::UrDhParameters::ur3()};
  core::Pose T_flange_tcp = core::Pose::Identity();

  // Controller state.
  core::RobotMode robot_mode = core::RobotMode::PowerOff;
  std::optional<core::RobotMode> mode_after;  // the mode a start-up step reaches at mode_at
  double mode_at = 0.0;
  bool release_after_power_on = false;  // "brake release" sent while powering on
  core::SafetyMode safety = core::SafetyMode::Normal;
  double stop_time = 0.0;  // controller time of the last protective stop
  ProgramState program = ProgramState::None;
  std::string program_name;  // the running program's def name
  std::string loaded_program;
  std::optional<ur::ControlScriptParameters> last_script;  // for dashboard "play"
  std::optional<ur::ControlScriptParameters> connect_params;
  std::uint64_t program_gen = 0;  // changes with every start and stop of a program
  bool brake_pending = false;     // the cycle thread sends the twin a Stop

  // External Control loop (facts 2-5).
  Connection* reverse = nullptr;
  std::deque<ReverseInbox> inbox;
  bool got_first = false;
  std::int64_t last_msg_cycle = 0;
  std::int32_t read_timeout_ms = 0;  // for the next read (0: blocks)
  ur::ControlMode mode = ur::ControlMode::Uninitialized;
  core::Joint6 cmd_q = core::Joint6::Zero(), prev_cmd_q = core::Joint6::Zero();
  bool jump_warned = false;
  std::set<int> unsupported_warned;

  core::ArmState snap;  // the twin's state after the last step
  GripperEmu gripper;

  // FT300 stream.
  double ft_next = 0.0;
  bool ft_stalled = false;
  double ft_stall_until = -1.0;

  // RTDE.
  std::map<Connection*, RtdeOut> rtde_out;
  std::map<std::string, Connection*> input_owner;
  std::map<std::string, ur::RtdeValue> inputs;  // last values written by clients
  double rtde_delay_s = 0.0, rtde_jitter_s = 0.0;
  std::mt19937_64 rng;

  std::atomic<bool> split{false};

  // Stats (wall time).
  std::vector<double> intervals, latencies;
  long messages = 0, waited_cycles = 0, missed_cycles = 0;
  std::optional<Clock::time_point> last_msg_at;
};

struct UrEmulator::Impl {
  Impl(const core::CellDescription& cell, EmulatorOptions options);

  // --- configuration (fixed after construction)
  core::CellDescription cell;
  EmulatorOptions opt;
  ur::ControllerGeneration generation = ur::ControllerGeneration::Cb3;
  double period = 0.008;
  std::int32_t step_ms = 8;
  double max_rtde_hz = 125.0;
  ur::RtdeUrControlVersion urcontrol_version;
  std::unique_ptr<server::Backend> backend;  // cycle thread only once started

  // --- shared state, under m
  mutable std::mutex m;
  std::condition_variable cv;                // inbox, stop, tasks
  mutable std::condition_variable cycle_cv;  // cycle count
  std::vector<std::unique_ptr<ArmCtl>> arms;
  std::int64_t cycle = 0;
  bool stopping = false;
  bool running = false;  // cycle thread alive
  std::array<Clock::time_point, 256> state_sent_at{};
  std::int64_t last_state_cycle = -1;
  long overruns = 0;
  std::uint64_t next_conn_id = 1;
  std::vector<std::unique_ptr<Connection>> connections;
  std::atomic<bool> never_split{false};  // the control socket's split flag
  struct Task {
    std::function<protocol::Json()> run;
    std::optional<protocol::Json> result;
    std::exception_ptr error;
    bool done = false;
  };
  std::deque<std::shared_ptr<Task>> tasks;
  std::condition_variable task_cv;

  // --- threads and listeners
  std::thread cycle_thread;
  std::vector<std::thread> acceptors;
  std::vector<std::thread> connectors;  // one per arm: the reverse-interface connect-back
  std::vector<std::unique_ptr<ur::TcpListener>> listeners;
  ur::TcpEndpoint control_at;

  // --- emulator.cpp
  double now() const { return opt.start_time_s + static_cast<double>(cycle) * period; }  // under m
  void log(const std::string& line) const;
  void start();
  void stop();
  void cycleLoop();
  void runTasks();
  protocol::Json runOnCycle(std::function<protocol::Json()> fn);
  void beginCycle(ArmCtl& a, int index, Clock::time_point sent_at);
  void sendState(ArmCtl& a, const ur::RtdeState& s, Clock::time_point sent_at);
  ur::RtdeState rtdeState(const ArmCtl& a) const;
  ur::RtdeValue rtdeValue(const ArmCtl& a, const ur::RtdeState& s, const std::string& name, ur::RtdeType type) const;
  void processArm(ArmCtl& a, int index, bool waited);
  void applyServo(ArmCtl& a, int index, const core::Joint6& q);
  void refreshSnapshots();
  void connectorLoop(int arm);
  // Controller actions (under m).
  void text(ArmCtl& a, const std::string& message, std::uint8_t level = 3);
  void startProgram(ArmCtl& a, const ur::ControlScriptParameters& params, const std::string& name);
  void stopProgram(ArmCtl& a, const std::string& why, bool brake);
  void protectiveStop(ArmCtl& a, const std::string& why);
  void emergencyStop(ArmCtl& a);
  void releaseEmergencyStop(ArmCtl& a);
  void handleProgram(ArmCtl& a, const std::string& program);
  std::string dashboardReply(int arm, const std::string& line);  // takes m itself
  std::string gripperReply(ArmCtl& a, const std::string& line);
  int objRegister(const ArmCtl& a) const;
  ServoTimingStats stats(const ArmCtl& a) const;
  void resetStats(ArmCtl& a);

  // --- sessions.cpp
  void openListeners();
  void acceptLoop(ur::TcpListener* listener, SocketKind kind, int arm);
  Connection* adopt(ur::TcpStream stream, SocketKind kind, int arm);  // under m; starts the session
  void runSession(Connection& c);
  void rtdeSession(Connection& c);
  void dashboardSession(Connection& c);
  void primarySession(Connection& c);
  void gripperSession(Connection& c);
  void drainSession(Connection& c);  // FT300: reads and discards
  void reverseSession(Connection& c);
  void controlSession(Connection& c);
  void reap();  // joins finished sessions; not under m

  // --- control.cpp
  protocol::Json control(const protocol::Json& request);
  protocol::Json stateJson();
  protocol::Json partPoses() const;  // cycle thread
};

}  // namespace twinsert::ursim
