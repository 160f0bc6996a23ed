// Internal to the assembly planner: the regrasp graph of one part (after the paper, FACTS §1).
//
// Its nodes are IK-feasible, collision-free grasps of one arm at one part pose: the initial pose,
// floating handover poses, table placements and the goal poses. Its edges are implied by the
// nodes: a transfer (same arm and grasp, another pose), a transit (another grasp at the same table
// pose: let go and take it again) and a handover (the other arm's grasp at the same floating
// pose). RegraspGraphBuilder samples the poses and checks the nodes; the search
// (grasp_sequence_search.hpp) finds the cheapest path; the realizer (edge_realizer.hpp) turns its
// edges into motions.
#pragma once

#include <map>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "job_planner.hpp"

namespace twinsert::planning::detail {

enum class EdgeKind { Start, Transfer, Transit, Handover };

struct RegraspGraph {
  std::vector<PartPose> poses;  // poses[0]: the initial pose
  std::vector<Node> nodes;
  std::vector<std::vector<int>> nodes_at_pose;                     // filled by index()
  std::map<std::pair<int, int>, std::vector<int>> nodes_of_grasp;  // (grasp, arm) -> nodes; filled by index()
  const std::vector<Grasp>* grasps = nullptr;                      // the part's, which Node::grasp indexes

  void index();
  bool isGoal(int pose) const { return poses[static_cast<size_t>(pose)].kind == PoseKind::Goal; }
  const Node& node(int n) const { return nodes[static_cast<size_t>(n)]; }
  const PartPose& poseOf(int n) const { return poses[static_cast<size_t>(node(n).pose)]; }
  const Grasp& grasp(int n) const { return (*grasps)[static_cast<size_t>(node(n).grasp)]; }
  // The configuration a carried part enters and leaves node n in: lifted above a table pose, at
  // the grasp in the air.
  const core::Joint6& entryQ(int n) const { return poseOf(n).onTable() ? node(n).q_lift : node(n).q_grasp; }
  // Angle between the two grasps' closing axes, rad, in [0, π/2].
  double closingAngle(int a, int b) const;
  // The kind of the edge from node `from` (-1: the start) to node `to`.
  EdgeKind edgeKind(int from, int to) const;
};

struct GraphBuild {
  RegraspGraph graph;
  PartFailure failure = PartFailure::None;  // None: the graph has nodes at the initial pose and at a goal
  std::string failure_reason;
};

// Builds one graph of problem P; `build` numbers the rebuilds of one part (each samples fresh
// floating and placement poses from `rng`). Draws from `rng` in a fixed order, so a job seed gives
// one graph.
class RegraspGraphBuilder {
 public:
  RegraspGraphBuilder(JobPlanner& jp, const PartProblem& P, std::mt19937_64& rng, int build);
  GraphBuild build();

 private:
  // Every grasp clear of the table at the initial pose joins the graph's grasps; false when none is
  // new.
  bool addEveryGraspClearAtTheInitialPose();
  void addRandomHandovers();
  void addTablePoses();
  // Stable placement pl with its centre of mass over p on the top at a yaw, 0.5 mm above it.
  core::Pose tablePose(int pl, const Eigen::Vector3d& p, double yaw) const;
  // `positions` table poses of stable placement pl at random positions and yaws, on arm_side's side
  // of the table (-1: the part's only arm, or either), away from the other part on the table.
  int addPlacementPoses(int pl, int positions, int arm_side, PoseKind kind = PoseKind::Placement);
  void addPlacementChains();
  // Up to `directed` handover poses made for a giver-taker grasp pair.
  void addDirectedHandovers(int directed);
  // Checks every arm-grasp pair at poses [first_pose, end_pose) (-1: to the last) into nodes.
  void buildNodes(int first_pose, int end_pose = -1);
  std::optional<Node> tableNode(int pose, int grasp, int arm, bool& reachable);
  std::optional<Node> airNode(int pose, int grasp, int arm, bool& reachable, const std::string* ghost);
  bool matingGoalDescent(Node& n, const Grasp& g, const std::string& ghost);
  bool clearOfTheMatingDescent(const Node& n, const Grasp& g);
  std::string initialFailure() const;
  std::string goalFailure() const;

  JobPlanner& jp_;
  const PartProblem& P_;
  const PartData& D_;
  std::mt19937_64& rng_;
  int build_;
  RegraspGraph G_;
  std::vector<int> graph_grasps_;
  int handover_count_ = 0, placement_count_ = 0, goal_count_ = 0;
  std::array<int, 4> initial_counts_{0, 0, 0, 0};  // tried, unreachable, in collision, blocked by the table
  std::array<int, 4> goal_counts_{0, 0, 0, 0};
  std::uniform_real_distribution<double> uyaw_;
};

}  // namespace twinsert::planning::detail
