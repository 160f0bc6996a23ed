// twinsert-ursim: the cell's two UR3 controllers (with their Robotiq 2F-85 and FT300 sockets)
// emulated over the real protocols, backed by ONE Bullet twin (docs/ursim.md). The wire behaviour
// is the contract the physical backend (ur/, UrCell) is tested against: the bytes are the shared
// codecs' (ur/include/twinsert/ur/*.hpp), the behaviour follows shared/UR_PROTOCOLS.md.
//
// Per arm, on that arm's robot address: dashboard (29999), primary (30001) and secondary (30002,
// the same program receiver), RTDE (30004), Robotiq gripper (63352), FT300 (63351). The emulator is
// the client of the PC's reverse port, as a robot is. A control socket (JSON lines, 127.0.0.1)
// injects faults and resets scenes; control() is the same in process.
//
// Threads: one cycle thread owns the twin (only it calls core::Cell); one acceptor per listening
// socket, one reader and one writer per connection. Everything shared is under one mutex.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "twinsert/core/cell.hpp"
#include "twinsert/protocol/jsonrpc.hpp"
#include "twinsert/ur/tcp.hpp"
#include "twinsert/ur/ur_config.hpp"

namespace twinsert::ursim {

enum class Pacing {
  // Cycles start at fixed steady_clock deadlines t_start + k·P; a servo message that has not come
  // by the end of its cycle is a missed cycle.
  Realtime,
  // Each cycle waits for one reverse message from every arm whose program has sent its first one,
  // up to lockstep_grace_s of wall time (then the cycle is missed), and starts the next cycle at
  // once: controller time runs as fast as the PC answers. With no such arm it paces at real time.
  Lockstep,
};

enum class InitialRobotState {
  PowerOff,  // robot_mode POWER_OFF, gripper not activated: the PC runs the whole start-up
  Running,   // powered, brakes released (RUNNING), gripper activated (STA 3): no start-up
};

struct EmulatorOptions {
  // Per arm, in the cell's arm order. Empty: defaultArmConfigs(cell).
  std::vector<ur::UrArmConfig> arms;
  // Overrides the arms' generation: CB3 runs at 0.008 s (125 Hz), e-Series at 0.002 s (500 Hz).
  std::optional<ur::ControllerGeneration> generation;
  Pacing pacing = Pacing::Realtime;
  InitialRobotState initial_state = InitialRobotState::PowerOff;
  double ft_rate_hz = 100.0;      // FT300 frames per second of controller time, (0, 1/period]
  double lockstep_grace_s = 0.5;  // wall seconds a lockstep cycle waits for a servo message
  // Lockstep only, for tests: with no program served, cycles run this many times faster than real
  // time (10: the 5 s unlock delay passes in 0.5 s). 1 is real time, as the contract says.
  double idle_time_scale = 1.0;
  bool free_ports = false;     // bind port 0 everywhere (CI); ports() reports what was bound
  bool secondary_port = true;  // also accept programs on 30002 (port 0 under free_ports)
  bool control_socket = true;  // open the JSON-lines control socket on 127.0.0.1
  int control_port = 0;        // 0: any free port (controlEndpoint() reports it)
  // Scene at start, the params of the server's scene.reset (scenario, seed, assembly, arm,
  // errors, scene_errors); empty object: the empty scene.
  protocol::Json scene = protocol::Json::object();
  double start_time_s = 42.0;  // controller timestamp of cycle 0, s (URCL's boot check wants > 40)
  // Controller-time delays of the start-up (a real controller takes seconds; these keep tests short).
  double power_on_delay_s = 0.3;            // "power on": POWER_ON, then IDLE after this
  double brake_release_delay_s = 0.3;       // "brake release": stays IDLE, then RUNNING after this
  double gripper_activation_s = 0.7;        // SET ACT 1: STA 1, then STA 3 after this
  double reverse_connect_interval_s = 0.2;  // fact 1: 5 tries this far apart
  std::uint64_t fault_seed = 1;             // RTDE jitter and garbage bytes
  // Log lines (no newline). Empty: written to stderr as "twinsert-ursim: ...".
  std::function<void(std::string_view)> log;
  // SCHED_FIFO priority (1-99) of the threads on the servo path: the cycle thread and the reverse
  // readers; 0 leaves them normal. Refusal (no privilege) is logged, not fatal.
  int realtime_priority = 0;
};

// The default UR section of each arm when the cell file has none: arm i on 127.0.0.(2+i) with the
// default ports, PC at 127.0.0.1 with reverse port 50001 + 10·i, CB3, nominal gripper calibration.
std::vector<ur::UrArmConfig> defaultArmConfigs(const core::CellDescription& cell);
// The arms' UR sections from the cell file: ur::loadUrCellConfig when any arm has a "ur" section,
// defaultArmConfigs otherwise. Throws core::ModelError as loadUrCellConfig does.
std::vector<ur::UrArmConfig> loadEmulatorArms(const std::string& cell_path, const core::CellDescription& cell);

// Servo timing of one arm since the last stats reset, in wall seconds.
struct ServoTimingStats {
  long messages = 0;       // reverse messages received
  long cycles = 0;         // cycles in which this arm's program was waited on
  long missed_cycles = 0;  // of those, cycles without a message
  double interval_p50_s = 0, interval_p99_s = 0, interval_max_s = 0;  // between received messages
  double latency_p50_s = 0, latency_p99_s = 0, latency_max_s = 0;     // state k sent -> message received
};

class UrEmulator {
 public:
  // Builds the twin (server::makeTwinBackend at the generation's period) and its scene. Throws
  // std::invalid_argument for options out of range or an arm count that differs from the cell's,
  // protocol::ProtocolError for bad scene params.
  UrEmulator(const core::CellDescription& cell, EmulatorOptions options);
  ~UrEmulator();  // stops
  UrEmulator(const UrEmulator&) = delete;
  UrEmulator& operator=(const UrEmulator&) = delete;

  // Binds every socket and starts the cycle thread. Throws std::runtime_error naming the address
  // and port that could not be bound.
  void start();
  // Closes every socket and joins every thread, within about a second. Idempotent.
  void stop();

  int armCount() const;
  ur::RobotPorts ports(int arm) const;  // as bound (after start()); throws std::out_of_range
  int secondaryPort(int arm) const;     // -1 when not opened
  std::string address(int arm) const;
  const ur::UrArmConfig& armConfig(int arm) const;  // with the bound ports
  ur::TcpEndpoint controlEndpoint() const;          // port 0 when there is no control socket
  double controlPeriod() const;                     // s
  ur::ControllerGeneration generation() const;

  // One control request, the same as a line on the control socket: {"method": ..., "params": {...}}
  // (an "id" is echoed). Answers {"ok":true,...} or {"error":"..."}; never throws.
  protocol::Json control(const protocol::Json& request);

  // The ready line's object: {"ready":true,"control":"127.0.0.1:P","arms":[{"name","address","ports"}]}.
  protocol::Json readyInfo() const;
  // A copy of the cell file `cell_path` with every arm's "ur" section set to where this emulator
  // listens (pc_address and reverse_port as configured) and relative URDF paths made absolute, so
  // that the copy loads from any folder. Throws std::runtime_error when a file cannot be read or
  // written.
  void writeCellFile(const std::string& cell_path, const std::string& out_path) const;

  // Test hooks. Controller cycles run so far, and a wait for the count to reach `cycle` (false on
  // timeout or stop): tests synchronise on the controller's clock, never by sleeping.
  std::int64_t cycleCount() const;
  bool waitForCycle(std::int64_t cycle, double timeout_s) const;
  double controllerTime() const;  // start_time_s + cycles·P
  ServoTimingStats servoStats(int arm) const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace twinsert::ursim
