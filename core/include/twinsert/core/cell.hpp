// The workcell description: arms (robot URDF, base pose, home), fixed obstacles (torso, ...), the
// table. Loaded from a JSON cell file such as assets/cells/dual_ur3.json; docs/cell_model.md
// describes the format.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "twinsert/core/cell_interface.hpp"
#include "twinsert/core/frames.hpp"
#include "twinsert/core/robot_model.hpp"
#include "twinsert/core/ur_kinematics.hpp"

namespace twinsert::core {

struct ArmDescription {
  std::string name;  // "left" or "right"
  std::string urdf_path;
  std::shared_ptr<const RobotModel> model;
  Pose T_world_base = Pose::Identity();
  Joint6 home_q = Joint6::Zero();
  std::string base_link = "base_link";
  std::string flange_link = "flange";
  std::string sensor_link = "ft300_sensor";   // FT300 measurement frame
  std::string tcp_link = "tcp";               // fingertip centre
  std::string finger_joint = "finger_joint";  // actuated gripper joint: opening of one finger, m
  double jaw_max_width = 0.085;               // m, from the finger joint's upper limit × 2
  std::vector<std::string> arm_joints;        // the six UR joints, base to wrist 3
  UrDhParameters dh = UrDhParameters::ur3();
  Pose T_flange_tcp = Pose::Identity();     // from the URDF
  Pose T_flange_sensor = Pose::Identity();  // from the URDF

  UrKinematics urKinematics() const;
  ArmKinematics kinematics() const;
};

struct BoxFixture {
  std::string name;
  Pose T_world_box = Pose::Identity();  // box centre
  Eigen::Vector3d size = Eigen::Vector3d::Zero();
};

struct TableDescription {
  Pose T_world_top = Pose::Identity();             // centre of the top surface, z up
  Eigen::Vector2d size = Eigen::Vector2d::Zero();  // x, y extents of the top
  double thickness = 0.03;
  double topHeight() const { return T_world_top.translation().z(); }
};

struct CellDescription {
  std::string name;
  std::string source_file;
  std::vector<ArmDescription> arms;
  std::vector<BoxFixture> fixtures;  // torso and other static boxes
  TableDescription table;

  const ArmDescription& arm(const std::string& name) const;  // throws std::out_of_range
  int armIndex(const std::string& name) const;               // -1 if absent
};

// Reads and checks a cell file. Relative paths inside it are relative to the file. Throws
// ModelError naming the file and the element for malformed or inconsistent content: missing
// fields, unknown arm URDF, joints or links the arm needs that the URDF lacks, home outside limits,
// DH parameters that disagree with the URDF, duplicate arm names.
CellDescription loadCell(const std::string& path);

// What every backend of this arm accepts: joint position and speed limits from the URDF's six arm
// joints, the jaw's width from its finger joint, the 2F-85 datasheet's speed and force ranges.
ArmLimits armLimitsOf(const ArmDescription& arm);

// Human-readable summary (arms, bases, TCP at home, table, fixtures) for `make demo`.
std::string describeCell(const CellDescription& cell);

}  // namespace twinsert::core
