// The physical backend against its emulator, in one test process over real loopback sockets:
// a twinsert-ursim UrEmulator on free ports, and a ur::UrCell configured to reach it. Used by the
// conformance suite, the fault tests and the server's end-to-end tests.
#pragma once

#include <memory>
#include <stdexcept>
#include <string>

#include "twinsert/core/cell.hpp"
#include "twinsert/ur/ur_cell.hpp"
#include "twinsert/ursim/emulator.hpp"

namespace twinsert::testing {

inline const std::string& cellFile() {
  static const std::string path = std::string(TWINSERT_ASSETS_DIR) + "/cells/dual_ur3.json";
  return path;
}

inline ursim::EmulatorOptions emulatorOptions(ur::ControllerGeneration generation,
                                              ursim::InitialRobotState initial = ursim::InitialRobotState::Running) {
  ursim::EmulatorOptions o;
  o.generation = generation;
  o.pacing = ursim::Pacing::Lockstep;  // the controller's clock runs as fast as the PC answers
  o.initial_state = initial;
  o.free_ports = true;
  o.log = [](std::string_view) {};
  return o;
}

// The UR sections that reach `emulator`: its bound robot ports, and a free PC-side reverse port.
inline ur::UrCellConfig configFor(const ursim::UrEmulator& emulator) {
  ur::UrCellConfig c;
  for (int i = 0; i < emulator.armCount(); ++i) {
    ur::UrArmConfig a = emulator.armConfig(i);
    a.reverse_port = 0;
    a.pc_address = "127.0.0.1";
    a.generation = emulator.generation();
    a.stale_timeout_s = 2.0;  // lock-step: the controller clock waits for us, wall time says nothing
    c.arms.push_back(a);
  }
  return c;
}

// UrCell's options against a lock-step emulator. Its controller clock runs as fast as the PC
// answers, so the FT300 client's reader thread, which a loaded machine can keep off the CPU for tens
// of milliseconds, may fall 0.2 s of controller time (25 CB3 cycles) behind the frames the emulator
// sent: allow 1 s (the stall test still sees a stalled stream within 125 cycles).
inline ur::UrCellOptions lockstepCellOptions() {
  ur::UrCellOptions o;
  o.ft_stale_s = 1.0;
  return o;
}

// Owns an emulator and a UrCell on it; is a core::Cell itself, so suites written for core::Cell
// run on it unchanged.
class EmulatedUrCell final : public core::Cell {
 public:
  explicit EmulatedUrCell(ursim::EmulatorOptions options, ur::UrCellOptions cell_options = lockstepCellOptions())
      : description_(core::loadCell(cellFile())),
        emulator_(std::make_unique<ursim::UrEmulator>(description_, std::move(options))) {
    emulator_->start();
    cell_ = std::make_unique<ur::UrCell>(description_, configFor(*emulator_), cell_options);
  }
  ~EmulatedUrCell() override {
    cell_.reset();  // the backend first: it tells the programs to stop
    emulator_->stop();
  }
  // Runs the start-up; throws std::runtime_error with the arms' reasons when it does not finish.
  void startup(double timeout_s = 30.0) {
    const std::string why = cell_->startup(timeout_s);
    if (!why.empty()) throw std::runtime_error("UrCell start-up: " + why);
  }

  ur::UrCell& ur() { return *cell_; }
  ursim::UrEmulator& emulator() { return *emulator_; }
  const core::CellDescription& description() const { return description_; }

  const std::vector<std::string>& armNames() const override { return cell_->armNames(); }
  double controlPeriod() const override { return cell_->controlPeriod(); }
  core::ArmLimits limits(int arm) const override { return cell_->limits(arm); }
  core::ArmState read(int arm) const override { return cell_->read(arm); }
  [[nodiscard]] core::WriteResult write(int arm, const core::ArmCommand& command) override {
    return cell_->write(arm, command);
  }
  void waitForNextCycle() override { cell_->waitForNextCycle(); }
  [[nodiscard]] core::WriteResult unlockProtectiveStop(int arm) override { return cell_->unlockProtectiveStop(arm); }

 private:
  core::CellDescription description_;
  std::unique_ptr<ursim::UrEmulator> emulator_;
  std::unique_ptr<ur::UrCell> cell_;
};

}  // namespace twinsert::testing
