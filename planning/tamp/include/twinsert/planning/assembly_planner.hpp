// Combined task and motion planning for a two-part assembly with the dual-arm cell: a regrasp
// graph per part searched for the fastest grasp sequence, RRT-connect motions between grasps,
// straight-line approach, lift, place and retreat moves, and backtracking (after the paper by
// Chen et al., FACTS §1).
//
// The job: the mating part (pegs) and the assembly part (holes) rest at stable poses on the table.
// The mating part is carried first, with at least one handover whose two grasps close along
// perpendicular axes (so the two grasps correct pose error in two local axes), to a staging pose
// above its pre-assembly pose; the arm that does not end up holding it then brings the assembly
// part to its goal pose by pick-and-place regrasp only (the other hand is busy). Last, the mating
// arm descends in a straight line to the pre-assembly pose, where compliant insertion takes over.
//
// Regrasp graph (one per part): nodes are (part pose, grasp, arm) with an IK-feasible,
// collision-free configuration, for the part's poses (a) initial, (b) floating handover poses in
// front of the torso, (c) stable placements at sampled table positions and yaws, (d) goal. A table
// grasp is kept only when the approach pose 70 mm back along the hand and the lift pose 70 mm up
// are reachable and free too. Edges: transfer (same grasp and arm, the part moves), transit (the
// part rests on the table, the hand lets go and a hand takes a new grasp), handover (a grasp of
// each arm at one floating pose, checked with both arms in place). Edge costs are execution-time
// estimates (trapezoidal joint moves within the speed and acceleration limits, gripper actions,
// straight-line moves), so the shortest path is the fastest plan. The hand not holding the part
// waits at its home configuration, which makes each edge's motions independent of the path that
// led to it, so validated edges are reused across searches.
//
// Backtracking: the cheapest path is realised edge by edge; a motion that fails (RRT within its
// budget, a straight-line move with an IK branch change or a collision) deletes its edge or node
// and the search runs again. When the graph is exhausted, handover and placement poses are
// resampled (new seed) and the graph rebuilt, until the time budget is spent.
//
// Reorientation (issue 19): one arm alone cannot turn a small block over (no grasp is clear of the
// table in two of its placements), so a block lying on a face whose table grasps all miss the goal
// (an RJ45 jack with its opening up) has no plan. When every ordinary attempt has failed on the
// assembly part, the planner first moves it, both hands free at their start configurations and
// the mating part still on the table: the same regrasp graph, with both arms and handovers, whose
// goal is the part resting in another stable placement (at its own spot in four yaws, or at
// sampled table positions), released, the hand back at its start. Two hands across opposite faces
// of one small block must each hold only its end: the graph takes every grasp clear of the table
// at either end plus variants of them backed off along the approach, and directed handover poses
// ask for pads that do not overlap along the shared approach axis. The placements on another face
// are tried in order of how many of their table-clear grasps reach the goal (none: skipped); after
// each reorientation the whole job is planned again from there, and its steps follow stages
// "assembly: reorient 1", 2, ... Plans that succeed without it are unchanged.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "twinsert/core/cell.hpp"
#include "twinsert/core/part_model.hpp"
#include "twinsert/planning/grasps.hpp"
#include "twinsert/planning/gripper_model.hpp"
#include "twinsert/planning/motion.hpp"
#include "twinsert/planning/placements.hpp"
#include "twinsert/planning/plan.hpp"

namespace twinsert::planning {

struct AssemblyPlannerOptions {
  std::uint64_t seed = 1;
  double time_budget_s =
      20.0;  // whole job: graphs, searches and motions; a plan is never late by more than one motion's budget
  // Mating part: Required fails a job that has no such sequence; Preferred (the default) then plans
  // without it and says so in Plan::warnings (small connectors leave no room for two hands across
  // each other); Off never asks for it.
  enum class Perpendicular { Required, Preferred, Off };
  Perpendicular perpendicular_handover = Perpendicular::Preferred;
  double perpendicular_tolerance_rad = 0.2618;  // 15°: closing axes within this of perpendicular
  bool assembly_part_handover = false;          // the paper: the assembly part uses pick-and-place only
  // Fix the arm that holds the mating part at the goal ("left"/"right"); empty = try both, cheaper first.
  std::string mating_arm;
  int graph_grasps = 40;              // diverse grasps per part taken into the graph (of the analysed set)
  int handover_poses = 8;             // floating part poses per graph build
  int placement_positions = 3;        // table positions (each with a random yaw) per stable placement
  int max_placements = 4;             // most stable placements used
  double approach_distance_m = 0.07;  // pre-grasp 70 mm back along the hand (the authors' value)
  double lift_distance_m = 0.07;      // lift 70 mm up from the table
  double staging_offset_m = 0.05;     // mating part waits this far above its pre-assembly pose
  // The mating hand must clear the assembly part by this much at full insertion: fingers flush
  // with its sides pass an overlap test but catch its edge under the parts' pose error.
  double hand_clearance_m = 0.001;
  double linear_speed_mps = 0.1;  // straight-line moves
  double linear_accel_mps2 = 0.5;
  double velocity_scale = 1.0;      // joint motions, of the URDF limits
  double acceleration_scale = 1.0;  // of ArmJointLimits::max_acceleration
  double max_acceleration = 3.0;    // rad/s² for time parameterization
  double gripper_speed_mps = 0.1;
  double gripper_force_n = 60.0;
  int max_rebuilds = 4;  // graph rebuilds with fresh floating/placement poses per part
  // Joint motions keep 6 mm from everything at their sampled states and certify 3 mm on every
  // configuration (RrtConnectOptions::clearance_m): a path that grazes a part is one servo lag or
  // one settled placement away from a protective stop (issue 19, table seed 7003).
  RrtConnectOptions rrt{.clearance_m = 0.006};
  // Cooperative cancellation (server shutdown): when set and true, the plan stops at its next
  // check (between graph builds, searches and motions, and inside RRT-connect) and fails with
  // "planning cancelled". Not owned; must outlive the call. rrt.cancel is taken from here.
  const std::atomic<bool>* cancel = nullptr;
  // Diagnostics, one line per call (graph sizes per build, the placement chains, the handover pairs
  // that collided when a search found no path); empty: none are made. Called from plan()'s thread.
  std::function<void(std::string_view line)> log;
};

// Throws std::invalid_argument naming the first option out of range.
void checkOptions(const AssemblyPlannerOptions& options);

struct AssemblyPlanRequest {
  core::Pose T_world_mating_initial = core::Pose::Identity();
  core::Pose T_world_assembly_initial = core::Pose::Identity();
  // Where the assembly part is held for insertion; default: defaultAssemblyGoal() for the arm and
  // turn that work.
  std::optional<core::Pose> T_world_assembly_goal;
  // Arm configurations at the start (default: the cell's home configurations).
  std::optional<core::Joint6> q_left_start, q_right_start;
};

struct PlanningStats {
  double total_time_s = 0.0;
  double grasp_analysis_time_s = 0.0;  // grasps (cached on disk) and placements
  double graph_time_s = 0.0;           // node feasibility (IK, collision) and edges
  double search_time_s = 0.0;          // shortest paths
  double motion_time_s = 0.0;          // RRT-connect and straight-line moves
  int searches = 0;
  int rebuilds = 0;
  int motions_planned = 0;
  int edges_deleted = 0;
  int graph_nodes = 0;
  int graph_edges = 0;
};

// Why a job has no plan, for programs (the message is for people).
enum class PlanFailure {
  None,
  Cancelled,        // AssemblyPlannerOptions::cancel was set
  OutOfTime,        // the time budget was spent (more time may find a plan)
  PartOutOfReach,   // no hand takes a part where it lies (no attempt or reorientation can change that)
  GoalOutOfReach,   // no hand holds a part at its goal in any attempt tried first
  NoGraspSequence,  // the graphs had no grasp sequence whose motions all plan
};
// "none", "cancelled", "out_of_time", "part_out_of_reach", "goal_out_of_reach", "no_grasp_sequence".
std::string_view planFailureName(PlanFailure failure);

struct AssemblyPlanResult {
  bool success = false;
  // None on success; else the kind of the first attempt's failure, OutOfTime when the budget ran
  // out, PartOutOfReach whenever a part cannot be taken where it lies.
  PlanFailure failure = PlanFailure::None;
  // Empty on success; else why, naming the part and what is missing: "no IK-feasible collision-free
  // grasp of usb_a_mating at its initial pose (40 grasps tried: 31 unreachable, 9 in collision)".
  std::string failure_reason;
  Plan plan;
  PlanningStats stats;
};

class AssemblyPlanner {
 public:
  // Analyses both parts (grasps through the on-disk cache, stable placements). Throws
  // std::invalid_argument when the cell lacks arms "left" and "right" or a part has no grasps.
  AssemblyPlanner(const core::CellDescription& cell, const core::AssemblyModel& assembly,
                  const GraspCache& cache = GraspCache());
  ~AssemblyPlanner();
  AssemblyPlanner(const AssemblyPlanner&) = delete;
  AssemblyPlanner& operator=(const AssemblyPlanner&) = delete;

  const core::AssemblyModel& assembly() const;
  const std::vector<StablePlacement>& placements(bool mating) const;
  const std::vector<Grasp>& grasps(bool mating) const;

  // The assembly part's default goal: in front of the torso between the hands, the insertion
  // horizontal from the mating arm's side; `turn` quarter turns about the insertion axis (plan()
  // tries 0..3 until one works, unless the request fixes the goal).
  core::Pose defaultAssemblyGoal(const std::string& mating_arm = "right", int turn = 0) const;

  // Plans the whole job. Never throws for an infeasible job (the result says why); throws
  // std::invalid_argument for bad options.
  AssemblyPlanResult plan(const AssemblyPlanRequest& request, const AssemblyPlannerOptions& options = {}) const;

  struct Impl;  // opaque: the analysed parts and the cell, shared read-only by every plan() call

 private:
  std::unique_ptr<Impl> impl_;
};

// Random stable poses of both parts on the table, reachable, apart from each other, seeded.
struct TablePoses {
  core::Pose T_world_mating = core::Pose::Identity();
  core::Pose T_world_assembly = core::Pose::Identity();
  int mating_placement = 0, assembly_placement = 0;  // indices into placements()
};
TablePoses sampleTablePoses(const AssemblyPlanner& planner, const core::CellDescription& cell, std::uint64_t seed);

}  // namespace twinsert::planning
