// Internal to the assembly planner: the cheapest grasp sequence through a regrasp graph.
#pragma once

#include <functional>
#include <set>
#include <utility>
#include <vector>

#include "regrasp_graph.hpp"

namespace twinsert::planning::detail {

struct SearchPath {
  std::vector<int> nodes;  // first: a node at the initial pose; last: a goal node
  bool found = false;
};

struct SearchRules {
  bool need_perpendicular = false;     // the path must hold a handover with perpendicular closing axes
  double perpendicular_min_rad = 0.0;  // closing-axis angle that counts as perpendicular
  int goal_arm_mask = 0;               // bit a: arm a may end the path
};

// Estimated execution time of an edge, s (from = -1: the start).
using EdgeCost = std::function<double(int from, int to, EdgeKind kind)>;
// Whether a handover from node `giver` to node `taker` is collision free (costly: asked only for
// edges that could improve a distance).
using HandoverCheck = std::function<bool(int giver, int taker)>;

// Dijkstra over (node, whether a perpendicular handover has been made), from a virtual start
// linked to every node at the initial pose, to the cheapest goal node an allowed arm holds (with
// the handover when it is needed). Edges in `deleted` ((from, to), from = -1 for the start) are
// skipped; nothing leaves a goal, and no transfer returns to the initial pose. Ties are broken by
// state order, so a graph gives one path.
SearchPath findGraspSequence(const RegraspGraph& G, const std::set<std::pair<int, int>>& deleted,
                             const SearchRules& rules, const EdgeCost& cost, const HandoverCheck& handover_clear);

}  // namespace twinsert::planning::detail
