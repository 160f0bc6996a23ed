// The Bullet digital twin of the dual-arm cell, behind the Cell interface.
//
// Physics model (docs/twin.md has the full story): a double-precision Bullet rigid-body world
// stepped at a fixed rate (1 kHz default). The arms are kinematic bodies driven by a UR-like joint
// servo (they are position controlled and far stiffer than anything they touch); the compliance a
// real grasp has lives in a 6-DoF soft constraint that holds the part in the hand, created when both
// fingers touch the part, at the pose where it actually is. Parts are dynamic compounds of convex
// pieces. The wrist wrench is the sum of constraint and contact impulses on the tool-side bodies
// (gripper and fingers) divided by the step, plus tool gravity and inertia, taken to the FT300 frame
// and passed through the FT300 model.
//
// Ground-truth queries (true part poses, contacts, penetration) are twin-only: controllers see the
// Cell interface alone.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "twinsert/core/cell.hpp"
#include "twinsert/core/cell_interface.hpp"
#include "twinsert/core/part_model.hpp"
#include "twinsert/core/shapes.hpp"
#include "twinsert/twin/ft_sensor_model.hpp"
#include "twinsert/twin/servo_model.hpp"

namespace twinsert::twin {

// Stiffness of the grasp, in the TCP axes at the part's centre of mass: x, y (finger closing axis),
// z (approach) in N/m, then rotations about x, y, z in N·m/rad. Defaults are in the range measured
// for parallel grippers with rubber pads on small parts: stiff across the jaw, softer in shear, and
// softer in rotation about the closing axis (the pads twist; see docs/twin.md).
struct GraspStiffness {
  core::Vector6d k = (core::Vector6d() << 5e4, 2e5, 5e4, 40.0, 30.0, 40.0).finished();
  double damping_ratio = 1.0;  // per axis, relative to the held part's mass or inertia
  double grip_friction = 0.8;  // pad friction: the grasp breaks when a load exceeds friction × grip force
};

// Seeded error injection; all zero means a perfect cell.
struct ErrorInjection {
  double part_position_sigma_m = 0.0;  // planar placement error of parts put on the table
  double part_yaw_sigma_rad = 0.0;
  double grasp_offset_sigma_m = 0.0;      // part shifts in the hand at closure (along TCP x and z)
  double grasp_rotation_sigma_rad = 0.0;  // and turns about the closing axis
  double base_position_sigma_m = 0.0;     // each arm's true base differs from its calibrated pose
  double base_rotation_sigma_rad = 0.0;
  // A given calibration error per arm name, after the sampled one: the true base is
  // T_world_base × sampled × base_error_by_arm[name] (a rigid motion in the base frame, m and rad).
  // An arm name not in the cell throws std::invalid_argument from the TwinCell constructor.
  std::map<std::string, core::Pose> base_error_by_arm;
};

// How mating parts touch (docs/twin.md "Contact models").
enum class ContactModel {
  // A peg and its hole touch as exact solids through their mating features (feature_contact.cpp);
  // every other contact of the two parts goes the compound way. Opt-in: its hole-edge contacts
  // are softer than the reference's (docs/twin.md, limits).
  Features,
  // Every piece of every part is a convex hull in a compound (the reference model, the default).
  Compound,
};

struct TwinConfig {
  ContactModel contact_model = ContactModel::Compound;
  double physics_dt_s = 0.001;      // ≥ 1 kHz; must divide the control period
  double control_period_s = 0.008;  // CB3 125 Hz; 0.002 for e-Series 500 Hz
  int solver_iterations = 50;
  double erp2 = 0.08;
  double linear_slop_m = 1e-5;
  double split_impulse_threshold_m = -1e-4;
  double part_margin_m = 1e-4;  // collision margin of parts and fingers (≤ a fifth of the clearance)
  // Bullet makes contact points for surfaces closer than this and drops a cached point once it is
  // this far off (its default is 2 % of the shape size, tenths of a millimetre here): stale points
  // re-measured along an old normal read as penetration and jam parts in 0.1 mm clearances. 0.02 mm
  // (one margin of a 0.2 mm-clearance part; was 0.1 mm) keeps a peg in its hole from carrying
  // points on every wall stave within 0.1 mm (docs/twin.md). ≤ 0: Bullet's default.
  double contact_breaking_threshold_m = 2e-5;
  double table_friction = 0.5;
  double part_friction = 0.3;
  double finger_friction = 0.8;
  double protective_stop_force_n = 150.0;  // UR default force limit on the true wrist force
  // ... averaged over this window, s (at least one physics step). The controller's force estimate
  // is a filtered quantity; a single 1 ms substep's impulse (a kinematic finger meeting a resting
  // part, which the gripper's force-limited drive cannot produce) is not a sustained contact.
  double protective_stop_window_s = 0.002;
  // The gripper and fingers are kinematic and pass into static bodies (table, torso, fixed parts);
  // the overlap loads the wrist as a contact of this stiffness (pads, fingers and arm in series), so
  // the sensor reads the push and the protective stop trips, while the arm is not pushed back.
  double tool_contact_stiffness_n_per_m = 1e5;
  bool real_time = false;  // pace waitForNextCycle() to the wall clock
  std::uint64_t seed = 1;
  ServoParams servo;
  FtSensorParams ft_sensor;
  GraspStiffness grasp;
  ErrorInjection errors;
};

// A rigid part for the twin: a compound of convex pieces in the part frame and its mass
// properties. mass_kg == 0 makes it a static fixture (a hole block bolted to the table).
struct PartSpec {
  std::string name;
  std::vector<core::CollisionGeometry> geometry;
  double mass_kg = 0.0;
  Eigen::Vector3d com_part = Eigen::Vector3d::Zero();
  Eigen::Matrix3d inertia_com = Eigen::Matrix3d::Zero();  // about the centre of mass, part axes
  double friction = -1.0;                                 // < 0: TwinConfig::part_friction
  double margin_m = -1.0;                                 // collision margin; ≤ 0: TwinConfig::part_margin_m
  // Mating features (pegs and holes, part frame) and, per geometry piece, the features it walls.
  // A part whose features mate with another part's touches it through the feature contact model.
  std::vector<core::PartFeature> features;
  std::vector<std::vector<std::string>> piece_features;  // empty, or one entry per geometry piece
};

struct ContactInfo {
  std::string body_a, body_b;
  Eigen::Vector3d point_on_b_world = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal_on_b_world = Eigen::Vector3d::Zero();  // from B towards A
  double distance_m = 0.0;                                      // negative: penetration
  double normal_force_n = 0.0;
};

class TwinCell final : public core::Cell {
 public:
  TwinCell(const core::CellDescription& cell, const TwinConfig& config = {});
  ~TwinCell() override;
  TwinCell(const TwinCell&) = delete;
  TwinCell& operator=(const TwinCell&) = delete;

  // --- Cell interface
  const std::vector<std::string>& armNames() const override { return arm_names_; }
  double controlPeriod() const override { return config_.control_period_s; }
  core::ArmLimits limits(int arm) const override;
  core::ArmState read(int arm) const override;
  [[nodiscard]] core::WriteResult write(int arm, const core::ArmCommand& command) override;
  void waitForNextCycle() override;
  [[nodiscard]] core::WriteResult unlockProtectiveStop(int arm) override;

  // --- Scenario set-up (twin only)
  // Adds a part at T_world_part; with apply_placement_error the injected table placement error
  // (planar shift and yaw) is applied first. Returns the part's index.
  int addPart(const PartSpec& spec, const core::Pose& T_world_part, bool apply_placement_error = false);
  // Moves an arm to q at rest (no servo motion), e.g. to start a test above a part.
  void resetArm(int arm, const core::Joint6& q);

  // --- Ground truth (twin only)
  double time() const { return time_s_; }
  int partCount() const { return static_cast<int>(parts_.size()); }
  int partIndex(const std::string& name) const;  // -1 if absent
  core::Pose truePartPose(int part) const;
  core::Pose trueBasePose(int arm) const;
  core::Pose trueTcpPose(int arm) const;  // where the TCP physically is (base calibration error included)
  // The physical wrist wrench in the sensor frame, before the FT300 model (averaged over the last
  // control period).
  core::Vector6d trueWristWrench(int arm) const;
  std::optional<int> heldPart(int arm) const;
  // How often the held part slipped in the hand (a load beat the pad friction) since the start.
  long graspSlipEvents(int arm) const;
  std::vector<ContactInfo> contacts() const;
  // Deepest penetration of any contact, now and since the last reset (metres, ≥ 0).
  double currentMaxPenetration() const;
  double maxPenetrationSinceReset() const { return max_penetration_; }
  void resetMaxPenetration() { max_penetration_ = 0.0; }
  // Total normal force of the contacts between two named bodies (either order), N.
  double contactNormalForce(const std::string& body_a, const std::string& body_b) const;
  const core::CellDescription& cellDescription() const { return cell_; }
  const TwinConfig& config() const { return config_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  core::CellDescription cell_;
  TwinConfig config_;
  std::vector<std::string> arm_names_;
  double time_s_ = 0.0;
  double max_penetration_ = 0.0;
  struct PartRecord {
    std::string name;
  };
  std::vector<PartRecord> parts_;
};

}  // namespace twinsert::twin
