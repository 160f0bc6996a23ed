// Internal to the assembly planner. The analysed parts (AssemblyPlanner::Impl), one part's search
// problem (PartProblem) and its outcome, and JobPlanner: one plan's working state (its collision
// world, joint limits, clock and statistics) with the IK, motion and step builders that the
// regrasp graph (regrasp_graph.hpp), the graph search (grasp_sequence_search.hpp) and the edge
// realizer (edge_realizer.hpp) share. JobPlanner::solvePart runs the three for one part.
#pragma once

#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "twinsert/planning/assembly_planner.hpp"
#include "twinsert/planning/collision_world.hpp"

namespace twinsert::planning {

namespace detail {

using Clock = std::chrono::steady_clock;
inline constexpr double kPi = std::numbers::pi;
inline constexpr int kArmCount = 2;
inline constexpr const char* kArmNames[kArmCount] = {"left", "right"};
// The links that touch a held part: the palm and the fingers (the collision world allows them
// with a part attached to their own arm; handovers need the other hand's too).
inline constexpr const char* kGripperLinks[] = {"gripper_base_link", "left_finger_link", "right_finger_link"};
// Estimated times of gripper actions, s (2F-85 at 0.1 m/s over the approach clearance, plus settling).
inline constexpr double kCloseTime = 0.5;
inline constexpr double kOpenTime = 0.4;

inline double secondsSince(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// Rest-to-rest time of one joint over |d| with speed v and acceleration a (trapezoid or triangle).
inline double trapezoidTime(double d, double v, double a) {
  d = std::abs(d);
  if (d <= 0.0) return 0.0;
  if (d <= v * v / a) return 2.0 * std::sqrt(d / a);
  return d / v + v / a;
}

// SplitMix64's finaliser: seeds derived from a job seed and an identity.
inline std::uint64_t mix(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

inline std::uint64_t pairKey(int a, int b) {
  return (static_cast<std::uint64_t>(a) << 32) | static_cast<std::uint32_t>(b);
}

inline core::Pose translated(const core::Pose& T, const Eigen::Vector3d& d_world) {
  core::Pose out = T;
  out.translation() += d_world;
  return out;
}

// TCP backed off along its own approach axis (z) by d, m.
inline core::Pose backedOff(const core::Pose& T_world_tcp, double d) {
  return translated(T_world_tcp, -d * T_world_tcp.linear().col(2));
}

struct PartData {
  const core::PartModel* model = nullptr;
  std::vector<Grasp> grasps;      // the analysed set, best first
  std::vector<int> graph_grasps;  // indices into grasps: a diverse subset
  std::vector<StablePlacement> placements;
  double radius = 0.0;            // bounding radius about the part origin, m
  std::vector<int> axial_grasps;  // mating part: the insertion grasps, always in the graph
};

enum class PoseKind { Initial, Handover, Placement, Goal };

struct PartPose {
  PoseKind kind = PoseKind::Initial;
  core::Pose T_world_part = core::Pose::Identity();
  std::string name;    // "initial", "handover 2", "placement 5", "goal"
  int placement = -1;  // stable placement of a table pose (a goal with one rests on the table)
  bool onTable() const {
    return kind == PoseKind::Initial || kind == PoseKind::Placement || (kind == PoseKind::Goal && placement >= 0);
  }
};

// A grasp of one arm at one part pose, with its configurations.
struct Node {
  int pose = 0, grasp = 0, arm = 0;             // grasp: index into PartData::grasps
  core::Joint6 q_grasp = core::Joint6::Zero();  // TCP at the grasp
  core::Joint6 q_pre = core::Joint6::Zero();    // approach/retreat pose 70 mm back along the hand
  core::Joint6 q_lift = core::Joint6::Zero();   // table poses: lifted 70 mm up
  bool valid = true;
  // Mating goal: straight descent from the staging pose to pre-assembly, and the configuration at
  // full insertion (the compliant phase ends there).
  std::vector<core::Joint6> descent;
  core::Joint6 q_inserted = core::Joint6::Zero();
};

// Everything one part's search needs: its poses, the arms that may move it, who waits where.
struct PartProblem {
  bool mating = true;
  std::string part_name;
  const PartData* data = nullptr;
  std::vector<int> arms;  // arms allowed to hold the part
  std::vector<int> goal_arms;
  bool handover = true;
  bool require_perpendicular = false;
  std::array<core::Joint6, kArmCount> rest{};  // where an arm not holding the part waits
  core::Pose T_world_initial = core::Pose::Identity();
  core::Pose T_world_goal = core::Pose::Identity();  // mating: the staging pose
  // Mating only: the pre-assembly and assembled poses below the staging pose.
  core::Pose T_world_preassembly = core::Pose::Identity();
  core::Pose T_world_assembled = core::Pose::Identity();
  // Assembly only: the mating arm holding its part at the staging pose, and its descent; -1: the
  // other part rests on the table at T_world_other_part.
  int other_arm = -1;
  int other_grasp = -1;
  const Node* other_goal = nullptr;
  // Other part resting on the table at this pose (an obstacle to avoid with placements).
  core::Pose T_world_other_part = core::Pose::Identity();
  double other_radius = 0.0;
  std::uint64_t salt = 0;  // varies the sampled poses between the attempts of one job
  // Reorientation: the goal is the part resting in this stable placement (at its initial spot or
  // at sampled table positions), released, the hand back at rest; -1: held at T_world_goal.
  int goal_placement = -1;
};

// Why one part's search failed. The job's control flow branches on this, never on the message.
enum class PartFailure {
  None,
  InitialPoseUnreachable,  // no arm of the problem takes the part at its initial pose (resampling cannot help)
  GoalUnreachable,         // no arm-grasp pair at any goal pose
  NoGraspSequence,         // the graph has no path whose motions all plan
  OutOfTime,               // the time budget was spent (or the plan was cancelled)
};

struct PartPlanOutcome {
  bool success = false;
  PartFailure failure = PartFailure::None;
  std::string failure_reason;
  std::vector<PlanStep> steps;
  std::vector<GraspUse> grasps;
  Node goal;                                                 // the goal node reached
  core::Pose T_world_goal_reached = core::Pose::Identity();  // where the part is at that node
  int handovers = 0, placements = 0;
  double best_handover_angle = -1.0;
};

}  // namespace detail

struct AssemblyPlanner::Impl {
  core::CellDescription cell;
  core::AssemblyModel assembly;
  GripperModel gripper;
  detail::PartData mating, assembly_part;
  std::array<core::ArmKinematics, detail::kArmCount> kinematics;
  std::array<core::Joint6, detail::kArmCount> home{};
  CollisionWorld base_world;
  double grasp_analysis_s = 0.0;

  Impl(const core::CellDescription& c, const core::AssemblyModel& a, const GraspCache& cache);
  static core::ArmKinematics kin(const core::CellDescription& c, const char* arm) {
    if (c.armIndex(arm) < 0)
      throw std::invalid_argument(std::string("assembly planner: the cell has no arm \"") + arm + "\"");
    return c.arm(arm).kinematics();
  }
};

namespace detail {

class RegraspGraph;

// One plan's working state: the collision world, limits, timing, and the search of one part.
class JobPlanner {
 public:
  JobPlanner(const AssemblyPlanner::Impl& impl, const AssemblyPlannerOptions& options, Clock::time_point deadline,
             PlanningStats& stats);

  const AssemblyPlanner::Impl& impl() const { return impl_; }
  const AssemblyPlannerOptions& options() const { return opt_; }
  PlanningStats& stats() { return stats_; }
  CollisionWorld& world() { return world_; }
  bool cancelled() const { return opt_.cancel != nullptr && opt_.cancel->load(); }
  bool timeLeft() const { return Clock::now() < deadline_ && !cancelled(); }
  double remaining() const { return std::chrono::duration<double>(deadline_ - Clock::now()).count(); }
  // AssemblyPlannerOptions::log, when set.
  bool logging() const { return static_cast<bool>(opt_.log); }
  void log(std::string_view line) const {
    if (opt_.log) opt_.log(line);
  }

  // ---- The world as a part's search sets it.
  void setJaw(int arm, double pad_width);
  void setArm(int arm, const core::Joint6& q) { world_.setArmJoints(kArmNames[arm], q); }
  // Allows (or resets) contact between `part` and the gripper links of `arm`.
  void allowHand(const std::string& part, int arm, bool allow);
  // The other part where the problem has it: on the table, or held at staging by the other arm.
  void placeOtherPart(const PartProblem& P);
  // Every arm not holding the other part at its rest configuration, jaw open.
  void restArms(const PartProblem& P);
  void setPartFree(const std::string& part, const core::Pose& T_world_part);
  void setPartHeld(const std::string& part, int arm, const Grasp& g);
  // `arm` at q, its jaw closed to the grasp's width, holding `part` with grasp g.
  void holdPart(const std::string& part, int arm, const core::Joint6& q, const Grasp& g);

  // ---- IK in the world as set.
  // The IK solution for T nearest seed that is free (the arm left at the last candidate tried);
  // nothing if none. `reachable`: whether any IK solution exists.
  std::optional<core::Joint6> freeIk(int arm, const core::Pose& T_world_tcp, const core::Joint6& seed, bool* reachable);
  // The IK solution nearest seed, collision free, and within 1 rad of seed on every joint (a
  // straight move between them stays on one IK branch).
  std::optional<core::Joint6> nearIk(int arm, const core::Pose& T_world_tcp, const core::Joint6& seed);
  // Grasps (best first) with which `arm` reaches the part at T_world_part at all (IK only).
  std::vector<int> reachingGrasps(const PartData& D, const core::Pose& T_world_part, int arm) const;

  // ---- Time estimates, s.
  double moveTime(int arm, const core::Joint6& a, const core::Joint6& b) const;
  double linearTime(double d) const;

  // ---- Motions in the world as set. False with `why` naming the arm when none is found.
  // RRT-connect with a seed that depends on the job seed and the motion's identity `key` only (not
  // on the search history).
  bool motion(int arm, const core::Joint6& a, const core::Joint6& b, std::uint64_t key, std::vector<core::Joint6>& path,
              std::string& why);
  bool linear(int arm, const core::Joint6& q0, const core::Pose& T_goal, std::vector<core::Joint6>& path,
              std::string& why);

  // ---- Plan steps.
  PlanStep jointStep(int arm, const std::vector<core::Joint6>& path, const std::string& part, const std::string& stage,
                     const std::string& label) const;
  PlanStep linearStep(int arm, const std::vector<core::Joint6>& path, const std::string& part, const std::string& stage,
                      const std::string& label) const;
  PlanStep gripperStep(int arm, bool close, double width, const std::string& part, const std::string& stage,
                       const std::string& label) const;

  // One part: graph builds (max_rebuilds + 1 at most), each searched, realised and backtracked
  // until a path's motions all plan.
  PartPlanOutcome solvePart(const PartProblem& problem);

 private:
  const AssemblyPlanner::Impl& impl_;
  const AssemblyPlannerOptions& opt_;
  Clock::time_point deadline_;
  PlanningStats& stats_;
  CollisionWorld world_;
  std::array<ArmJointLimits, kArmCount> limits_{};
};

}  // namespace detail
}  // namespace twinsert::planning
