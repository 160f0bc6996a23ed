// An assembly plan: a list of typed steps for the two arms, executed one after another (one arm
// moves at a time, so each motion was planned with the other arm standing still, as in the
// paper's planner). Serialises to JSON and back without loss (the trajectories are stored as
// their segments, see JointTrajectory).
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "twinsert/core/frames.hpp"
#include "twinsert/planning/motion.hpp"

namespace twinsert::planning {

enum class StepKind {
  JointMotion,   // collision-free joint trajectory (RRT-connect, simplified, time parameterised)
  LinearMove,    // straight-line TCP move (approach, retreat, lift, place, descend)
  GripperClose,  // close on the part; the executor expects the gripper to stop on it
  GripperOpen,   // open to the given width (releases what the hand holds)
  Insertion,     // compliant insertion of the mating part (linear, spiral, impedance)
};
const char* stepKindName(StepKind kind);
StepKind stepKindFromName(const std::string& name);  // throws std::invalid_argument

// A dense joint path (a straight TCP line solved by IK every few millimetres) with a time for each
// state; positions between states are interpolated linearly in joint space. The times follow one
// trapezoidal speed profile of the TCP along the whole line, so the arm does not stop at every
// state as a rest-to-rest JointTrajectory would.
struct TimedPath {
  std::vector<double> t;  // s, t[0] = 0, strictly increasing
  std::vector<core::Joint6> q;
  bool empty() const { return q.empty(); }
  double duration() const { return t.empty() ? 0.0 : t.back(); }
  core::Joint6 position(double time) const;  // clamps time to [0, duration]
};
// Times a LinearMove path: TCP speed up to max_speed_mps with acceleration max_accel_mps2, slowed
// down as a whole when a joint would exceed its velocity limit. Throws std::invalid_argument for an
// empty path or non-positive limits.
TimedPath timeLinearPath(const std::vector<core::Joint6>& path, const core::ArmKinematics& kinematics,
                         const ArmJointLimits& limits, double max_speed_mps, double max_accel_mps2);

struct PlanStep {
  StepKind kind = StepKind::JointMotion;
  std::string arm;               // "left" / "right"
  std::string part;              // the part the step concerns (held, grasped or released); may be empty
  std::string stage;             // e.g. "mating: pick-up", "mating: handover 1", "assembly: goal"
  std::string label;             // what the step does, for logs and progress events
  JointTrajectory trajectory;    // JointMotion
  TimedPath linear;              // LinearMove
  double gripper_width_m = 0.0;  // GripperClose: expected contact width; GripperOpen: target width
  double gripper_force_n = 0.0;  // GripperClose
  double duration_s = 0.0;       // estimated execution time
  bool moves() const { return kind == StepKind::JointMotion || kind == StepKind::LinearMove; }
  // Joint positions of a motion step at time t from its start; the first and last states.
  core::Joint6 positionAt(double t) const;
  core::Joint6 startQ() const;
  core::Joint6 endQ() const;
};

// Estimated and planning times of one stage, to compare with the paper's robot (FACTS §1).
struct StageSummary {
  std::string name;
  double estimated_time_s = 0.0;
  int steps = 0;
};

// One grasp change of a part on its way (what the regrasp search chose).
struct GraspUse {
  std::string part;
  std::string arm;
  std::string at;  // "initial", "placement 3", "handover 1", "goal"
  core::Pose T_part_tcp = core::Pose::Identity();
  double jaw_width_m = 0.0;
};

struct Plan {
  std::string assembly;
  std::string mating_part, assembly_part;
  std::string mating_arm, assembly_arm;  // the arms that hold each part at the goal
  core::Pose T_world_assembly_goal = core::Pose::Identity();
  core::Pose T_world_mating_preassembly = core::Pose::Identity();
  Eigen::Vector3d insertion_direction_world = -Eigen::Vector3d::UnitZ();
  double approach_distance_m = 0.0;  // pre-assembly pose to the entry surface, along the insertion direction
  double insertion_depth_m = 0.0;
  double depth_tolerance_m = 0.0005;
  std::vector<PlanStep> steps;
  std::vector<StageSummary> stages;
  std::vector<GraspUse> grasps;
  int handovers = 0;
  int placements = 0;
  // Smallest angle between the closing axes of a handover's two grasps (rad; pi/2 when they are
  // perpendicular); negative when the plan has no handover.
  double best_handover_angle_rad = -1.0;
  bool perpendicular_handover = false;  // the mating part's plan has one within the tolerance
  std::vector<std::string> warnings;    // constraints that had to be relaxed, and why
  double estimatedDuration() const;
};

nlohmann::json toJson(const JointTrajectory& trajectory);
JointTrajectory trajectoryFromJson(const nlohmann::json& j);
nlohmann::json toJson(const Plan& plan);
// Throws std::invalid_argument naming the field at fault.
Plan planFromJson(const nlohmann::json& j);

}  // namespace twinsert::planning
