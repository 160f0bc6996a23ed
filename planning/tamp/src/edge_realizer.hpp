// Internal to the assembly planner: turns the edges of a regrasp graph into plan steps (motions,
// straight moves, gripper actions), and estimates their time for the search.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <unordered_map>
#include <vector>

#include "regrasp_graph.hpp"

namespace twinsert::planning::detail {

class EdgeRealizer {
 public:
  // `build` numbers the graph among the part's rebuilds: it keys the motions' seeds.
  EdgeRealizer(JobPlanner& jp, const PartProblem& P, const RegraspGraph& G, int build);

  // Estimated execution time of the edge, s, from the nodes' configurations (trapezoidal joint
  // moves and straight moves, fixed gripper times); what realize() plans takes about as long.
  double estimatedTime(int from, int to, EdgeKind kind) const;

  // Appends the steps of the edge from→to (from = -1: from rest to the first grasp) to `steps`,
  // each in `stage`. False with `why` when a motion or straight move does not plan.
  bool realize(int from, int to, EdgeKind kind, const std::string& stage, std::vector<PlanStep>& steps,
               std::string& why);

  // Whether the handover from node `giver` to node `taker` is collision free: both hands on the
  // part, the taker approaching, the giver retreating (memoised per pair). When `failing_pairs`
  // is given, a failed check counts the first colliding object pair there.
  bool handoverClear(int giver, int taker, std::map<std::string, int>* failing_pairs);

 private:
  struct Edge {
    const Node& b;
    const Grasp& gb;
    const PartPose& pb;
    std::uint64_t key;  // motion seeds
    const std::string& stage;
    std::vector<PlanStep>& steps;
    std::string& why;
  };
  // Approach the part standing still (on the table, or held by the other hand) and close on it.
  bool pickUp(Edge& e, int arm, const core::Joint6& q_from, const std::string& label);
  // Let go of the part resting at pp, back off along the hand, and (to_rest) return to rest;
  // where the arm ends.
  std::optional<core::Joint6> letGo(Edge& e, int arm, const core::Joint6& q_at, const Grasp& g, const PartPose& pp,
                                    bool to_rest, std::uint64_t motion_key);
  bool transfer(Edge& e, int from, int to);
  bool transit(Edge& e, int from);
  bool handover(Edge& e, int from);

  JobPlanner& jp_;
  const PartProblem& P_;
  const RegraspGraph& G_;
  int build_;
  std::unordered_map<std::uint64_t, bool> handover_clear_;
  std::vector<core::Joint6> path_;  // scratch
};

}  // namespace twinsert::planning::detail
