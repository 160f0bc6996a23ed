// Insertion scenes on the twin: an assembly part bolted to the table and its mating part held by
// an arm at the pre-assembly pose, with the hole's true pose and the grasp carrying given errors.
// Shared by the insertion trials (tools/trials) and the server's scene.reset, so both start an
// insertion from the same physical situation.
#pragma once

#include <string>
#include <vector>

#include "twinsert/core/cell.hpp"
#include "twinsert/core/part_model.hpp"
#include "twinsert/twin/twin_cell.hpp"

namespace twinsert::twin {

// One fit of the assembly for the ground truth: a peg's wall (on either part) inside its hole's
// wall. Both feature frames share the insertion axis as z and coincide when assembled.
struct FitCheck {
  std::string name;                                 // "peg/hole"
  bool peg_on_mating = true;                        // which part carries the peg
  core::Pose T_part_peg = core::Pose::Identity();   // peg feature frame in its part
  core::Pose T_part_hole = core::Pose::Identity();  // hole feature frame in its part
  std::vector<Eigen::Vector2d> peg_profile;         // peg wall polygon in its frame's xy
  std::vector<Eigen::Vector2d> hole_profile;        // hole wall polygon in its frame's xy
  double z_min = 0.0, z_max = 0.0;                  // engaged axial range, chamfers excluded
  double radial_clearance_m = 0.0;                  // half the diametral clearance (reported)
};

// The fits of an assembly's feature pairs (pairs whose engaged length is empty are left out).
std::vector<FitCheck> fitChecksFromAssembly(const core::AssemblyModel& assembly);

// One peg-in-hole task: what the plan believes (nominal poses) plus the bodies the twin simulates.
struct InsertionTask {
  std::string name;
  PartSpec mating;                                       // dynamic, held by the gripper
  PartSpec assembly;                                     // static (mass 0): bolted in a fixture on the table
  core::Pose T_world_assembly = core::Pose::Identity();  // nominal pose of the assembly part
  core::Pose T_assembly_mating_assembled = core::Pose::Identity();
  Eigen::Vector3d insertion_direction_assembly = -Eigen::Vector3d::UnitZ();  // unit, assembly frame
  double insertion_depth_m = 0.0;                                            // from the entry surface to fully inserted
  double pre_assembly_offset_m = 0.0;                                        // back-off from assembled at the start
  double depth_tolerance_m = 0.0005;
  // The strict figure kept beside the fit check: lateral error of the mating part's origin (the
  // part file's success_tolerance.lateral).
  double lateral_tolerance_m = 0.0005;
  // Ground truth "inserted": at full depth within depth_tolerance_m + fit_allowance_m, and every
  // fit's peg wall inside its hole wall (at both ends of the engaged length) within
  // fit_allowance_m: what the clearances allow geometrically, whatever the direction (a corner of
  // a rectangular fit allows the diagonal), tilt included. Empty fits: lateral_tolerance_m decides.
  std::vector<FitCheck> fits;
  double fit_allowance_m = 5e-5;
  core::Pose T_mating_tcp = core::Pose::Identity();  // the grasp: TCP in the mating part's frame
  double grasp_width_m = 0.0;                        // jaw width across the part at the grasp
  std::string arm = "right";

  Eigen::Vector3d insertionDirectionWorld() const;
  // Distance from the pre-assembly pose to the entry surface along the insertion direction.
  double approachDistance() const { return pre_assembly_offset_m - insertion_depth_m; }
  // The TCP pose the plan believes puts the mating part at pre-assembly.
  core::Pose preAssemblyTcpPose() const;
};

// The twin's square peg (10 mm, 0.5 mm radial clearance, 1 mm chamfer) in a 15 mm blind hole in
// front of the right arm: a task that needs no part library.
InsertionTask squarePegTask(const core::CellDescription& cell);

// The hand's reach along its approach axis, from the arm model: the pads span the TCP ±
// finger_tip_m (the finger links sit at the TCP) and the palm (the gripper base's collision
// boxes) begins palm_gap_m behind the TCP.
struct HandReach {
  double finger_tip_m = 0.025;
  double palm_gap_m = 0.0;
};
HandReach handReach(const core::ArmDescription& arm);

// A task for one assembly of the part library: the assembly part bolted to the table in front of
// the arm, the mating part held for insertion. The grasp approaches along the insertion axis with
// the fingers closing across the narrower side of the mating part's body (the part behind its
// mating face), the fingertips as far forward as 1 mm behind the mating face and 1.5 mm clear of
// the counterpart at full depth allow, the palm clear of the part's back. Throws
// std::invalid_argument when the body is wider than the jaw or no such grasp exists.
InsertionTask taskFromAssembly(const core::CellDescription& cell, const core::AssemblyModel& assembly,
                               const std::string& arm = "right");

// Errors of one scene (the trial benchmark samples them).
struct SceneErrors {
  Eigen::Vector2d hole_offset_m = Eigen::Vector2d::Zero();   // in the plane normal to the insertion axis
  double hole_yaw_rad = 0.0;                                 // about the insertion axis
  Eigen::Vector2d hole_tilt_rad = Eigen::Vector2d::Zero();   // about the two in-plane axes
  Eigen::Vector2d grasp_offset_m = Eigen::Vector2d::Zero();  // part in the hand: along TCP x and TCP z
  // The part turned in the open hand before it closes, about the TCP's approach axis (z) and then
  // its closing axis (y), rad. The closing fingers square flat faces to the pads again where they
  // can; what stays is the grasp the insertion gets.
  double grasp_turn_approach_rad = 0.0;
  double grasp_turn_closing_rad = 0.0;
};

struct InsertionScene {
  int assembly_body = -1;
  int mating_body = -1;
  int arm = -1;
  core::Pose T_world_assembly_true = core::Pose::Identity();
  bool grasped = false;  // the gripper closed on the mating part
};

// Builds the scene in `cell` (which should be fresh): adds the assembly part at its true pose,
// moves the arm to the believed pre-assembly pose, puts the mating part between the open fingers
// with the grasp offset, closes the gripper, lets it settle and zeroes the wrist sensor (as on the
// real cell, with the part held and before contact). Throws std::runtime_error when the
// pre-assembly pose is unreachable.
InsertionScene setUpInsertionScene(TwinCell& cell, const InsertionTask& task, const SceneErrors& errors);

// Ground truth after an insertion: how far the mating part is from fully assembled.
struct InsertionTruth {
  double depth_short_m = 0.0;    // along the insertion axis; 0 when fully in
  double lateral_error_m = 0.0;  // of the mating part's origin, off the insertion axis
  // Deepest point of any peg wall outside its hole wall (m; negative: the smallest margin left
  // inside), and the fit it belongs to.
  double fit_excess_m = 0.0;
  std::string worst_fit;
  double contact_penetration_m = 0.0;  // deepest mating/assembly contact penetration now (twin)
  bool depth_ok = false;               // depth_short_m ≤ depth_tolerance_m + fit_allowance_m
  bool fit_ok = false;                 // fit_excess_m ≤ fit_allowance_m (or the strict check without fits)
  bool inserted = false;               // depth_ok && fit_ok
  bool inserted_strict = false;        // depth_ok && lateral_error_m ≤ lateral_tolerance_m (the old figure)
  // depth_ok and beyond the fit by no more than fit_allowance_m + contact_penetration_m: inside
  // the fit but for the twin's own wall penetration — ambiguous, not counted as inserted.
  bool inside_but_for_penetration = false;
};
// The truth for a given true pose of the mating part in the assembly part's frame.
InsertionTruth evaluateInsertion(const InsertionTask& task, const core::Pose& T_assembly_mating_true);
InsertionTruth insertionTruth(const TwinCell& cell, const InsertionTask& task, const InsertionScene& scene);

}  // namespace twinsert::twin
