// The UR section of a cell file: per arm, where its controller is and how the PC is reached back.
// Both the backend (UrCell) and the emulator (twinsert-ursim) read it, so that one file describes
// a cell for both. Format (docs/ur.md):
//
//   "arms": [{ "name": "left", ...,
//     "ur": { "robot_address": "192.168.1.11",     dotted IPv4 of the controller
//             "generation": "cb3",                 "cb3" (125 Hz) or "e-series" (500 Hz)
//             "pc_address": "192.168.1.2",         the PC's address on the robot's network
//             "reverse_port": 50001,               PC-side listener the program connects to (0: any free)
//             "ports": { "dashboard": 29999, "primary": 30001, "rtde": 30004,
//                        "gripper": 63352, "ft300": 63351 },   optional; these are the defaults
//             "gripper_calibration": { "open_count": 13, "open_width_m": 0.085,
//                                      "closed_count": 255, "closed_width_m": 0.0 },  optional
//             "stale_timeout_s": 0.024 } } ]   optional: wall time without an RTDE package before
//                                  the arm is NotReady; default 3 control periods. Only an emulator
//                                  in lock-step, whose controller clock is not wall time, needs more.
//
// Two arms need two PC-side reverse ports (or two PC addresses).
#pragma once

#include <string>
#include <vector>

#include "twinsert/core/cell.hpp"
#include "twinsert/ur/robotiq.hpp"

namespace twinsert::ur {

enum class ControllerGeneration { Cb3, ESeries };
double controlPeriodOf(ControllerGeneration g);           // 0.008 s (CB3) or 0.002 s (e-Series)
std::string_view generationName(ControllerGeneration g);  // "cb3", "e-series"

struct RobotPorts {
  int dashboard = 29999;
  int primary = 30001;
  int rtde = 30004;
  int gripper = 63352;
  int ft300 = 63351;
  friend bool operator==(const RobotPorts&, const RobotPorts&) = default;
};

struct UrArmConfig {
  std::string arm;  // the arm's name in the cell
  std::string robot_address;
  ControllerGeneration generation = ControllerGeneration::Cb3;
  std::string pc_address = "127.0.0.1";
  int reverse_port = 50001;
  RobotPorts ports;
  GripperCalibration gripper_calibration;
  double stale_timeout_s = 0.0;  // 0: 3 control periods
};

struct UrCellConfig {
  std::vector<UrArmConfig> arms;  // in the cell's arm order
  // The one generation of all arms (the loop runs at one period).
  ControllerGeneration generation() const;
  double controlPeriod() const { return controlPeriodOf(generation()); }
};

// Reads the "ur" section of every arm of `cell` from the cell file `path`. Throws core::ModelError
// naming the file and the field (arms[1].ur.reverse_port, ...) for a missing section or field, a
// value that is not dotted IPv4, a port outside 0-65535 (0 only for reverse_port), two arms with
// the same PC address and reverse port, or arms of different generations.
UrCellConfig loadUrCellConfig(const std::string& path, const core::CellDescription& cell);

}  // namespace twinsert::ur
