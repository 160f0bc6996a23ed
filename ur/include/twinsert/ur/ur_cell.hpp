// UrCell: the physical dual-arm UR3 cell as a core::Cell, over the UR protocols (docs/ur.md).
//
// Per arm it holds an RTDE client (state), the reverse-interface listener (servo), a dashboard
// client (start-up, unlock), the Robotiq gripper client and the FT300 stream, and two threads: a
// supervisor that connects, reconnects with back-off and runs start-up and unlock, and a gripper
// worker that runs the URCap's move sequence and polls POS and OBJ. The control thread (the one
// that calls read/write/waitForNextCycle) is the only one that sends servo messages.
//
// Lifecycle of an arm (UrArmPhase):
//   Disconnected --links up--> Connected --startup()--> Starting --program connected--> Ready
//   any phase --socket lost / stale stream--> Disconnected (reconnects with back-off; the program
//                                             is not restarted until startup() is asked again)
//   Ready --protective stop, e-stop, program ended--> Connected (with the reason); after a
//                                             protective stop unlockProtectiveStop() unlocks and
//                                             restarts the program
// Only a Ready arm takes motion or gripper commands; any other write() is NotReady with the
// reason. Nothing is sent to an arm whose state is unknown.
//
// Clock: waitForNextCycle() sends each Ready arm its servo message, then blocks until every
// connected arm's next RTDE package arrives, so the controller's clock is the loop's clock. An
// arm with no package for `stale_periods` periods is NotReady ("RTDE stream stale").
//
// Units: SI; joint vectors in URDF order. T_world_tcp comes from actual_q through the cell's own
// kinematics (as every backend does), not from RTDE's actual_TCP_pose, whose TCP is whatever the
// pendant is set to.
#pragma once

#include <atomic>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "twinsert/core/cell.hpp"
#include "twinsert/core/cell_interface.hpp"
#include "twinsert/ur/ur_config.hpp"

namespace twinsert::ur {

struct UrCellOptions {
  double connect_timeout_s = 2.0;        // per socket connect and per handshake step
  double request_timeout_s = 2.0;        // per dashboard or gripper request
  double startup_step_timeout_s = 15.0;  // power on -> IDLE, brake release -> RUNNING, program connect
  int stale_periods = 3;                 // no RTDE package for this many periods: NotReady
  // The program's watchdog: its read timeout is the larger of this many control periods and
  // read_timeout_min_s (UR_PROTOCOLS fact 3: the robot clamps it to [period, 200 ms]; URCL's
  // default is 20 ms). 4 periods is 32 ms on CB3; on e-Series 4 periods (8 ms) would halt the arm
  // on one late wake-up of a stock kernel, so the 20 ms floor holds there.
  int read_timeout_periods = 4;
  double read_timeout_min_s = 0.02;
  double ft_stale_s = 0.2;       // controller time without an FT300 frame: NotReady
  double reconnect_min_s = 0.2;  // back-off after a failed connect, doubling up to the max
  double reconnect_max_s = 5.0;
  double brake_deceleration_rad_s2 = 10.0;  // MotionCommand::Stop: the PC-side braking ramp
  double gripper_move_timeout_s = 5.0;
  double gripper_poll_s = 0.01;  // POS and OBJ polled this often while idle
};

enum class UrArmPhase { Disconnected, Connected, Starting, Ready };
std::string_view urArmPhaseName(UrArmPhase phase);  // "disconnected", "connected", "starting", "ready"

struct UrArmStatus {
  std::string arm;
  UrArmPhase phase = UrArmPhase::Disconnected;
  std::string reason;  // why the arm is not Ready (empty when Ready)
  bool rtde = false, dashboard = false, gripper = false, ft300 = false, program = false;
  std::string robot_address;
  std::string controller_version;     // "3.15.7.0"
  std::string last_text_message;      // the controller's last RTDE text message
  std::uint64_t missed_packages = 0;  // RTDE sequence gaps seen by the control thread
};

class UrCell final : public core::Cell {
 public:
  // Starts the supervisors, which connect in the background. Throws std::invalid_argument when
  // `config` does not have one entry per arm of `cell`.
  UrCell(const core::CellDescription& cell, const UrCellConfig& config, const UrCellOptions& options = {});
  ~UrCell() override;
  UrCell(const UrCell&) = delete;
  UrCell& operator=(const UrCell&) = delete;

  const std::vector<std::string>& armNames() const override { return names_; }
  double controlPeriod() const override { return period_; }
  core::ArmLimits limits(int arm) const override;
  core::ArmState read(int arm) const override;
  [[nodiscard]] core::WriteResult write(int arm, const core::ArmCommand& command) override;
  void waitForNextCycle() override;
  // Dashboard "unlock protective stop" (refused within 5 s of the stop, with the controller's
  // words), then the program is sent again; the arm is Ready once it has connected back.
  [[nodiscard]] core::WriteResult unlockProtectiveStop(int arm) override;

  // Asks the supervisors to bring arms up: power on, brake release, gripper activation, program.
  // arm -1 means all. Returns at once; the control thread must keep cycling meanwhile.
  void requestStartup(int arm = -1);
  // requestStartup(-1), then cycles until every arm is Ready or timeout_s passes. Returns the
  // reasons of the arms that are not Ready (empty on success). For tests and tools that own the loop.
  std::string startup(double timeout_s);
  UrArmStatus status(int arm) const;
  bool allReady() const;

 private:
  struct Arm;
  Arm& arm(int index);
  const Arm& arm(int index) const;
  void supervise(Arm& a);

  std::vector<std::string> names_;
  std::vector<std::unique_ptr<Arm>> arms_;
  double period_;
  UrCellOptions options_;
};

}  // namespace twinsert::ur
