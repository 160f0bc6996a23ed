#include "grasp_sequence_search.hpp"

#include <algorithm>
#include <limits>
#include <queue>

namespace twinsert::planning::detail {

SearchPath findGraspSequence(const RegraspGraph& G, const std::set<std::pair<int, int>>& deleted,
                             const SearchRules& rules, const EdgeCost& cost, const HandoverCheck& handover_clear) {
  // State s = node * 2 + flag, flag 1 once a perpendicular handover is in the path.
  const int N = static_cast<int>(G.nodes.size());
  std::vector<double> dist(static_cast<size_t>(2 * N), std::numeric_limits<double>::infinity());
  std::vector<int> prev(static_cast<size_t>(2 * N), -2);
  using Item = std::pair<double, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<>> pq;
  auto relax = [&](int from_state, int to_node, int flag, double c) {
    const int s = to_node * 2 + flag;
    const double d = (from_state < 0 ? 0.0 : dist[static_cast<size_t>(from_state)]) + c;
    if (d < dist[static_cast<size_t>(s)]) {
      dist[static_cast<size_t>(s)] = d;
      prev[static_cast<size_t>(s)] = from_state;
      pq.push({d, s});
    }
  };
  auto usable = [&](int from, int to) { return G.node(to).valid && !deleted.count({from, to}); };
  for (int n : G.nodes_at_pose[0])
    if (usable(-1, n)) relax(-1, n, 0, cost(-1, n, EdgeKind::Start));
  static const std::vector<int> kNone;
  int found = -1;
  while (!pq.empty()) {
    const auto [d, s] = pq.top();
    pq.pop();
    if (d > dist[static_cast<size_t>(s)]) continue;
    const int u = s / 2, flag = s % 2;
    const Node& nu = G.node(u);
    if (G.isGoal(nu.pose)) {
      if ((!rules.need_perpendicular || flag) && (rules.goal_arm_mask & (1 << nu.arm))) {
        found = s;
        break;
      }
      continue;  // nothing leaves the goal
    }
    // Transfer: same grasp and arm to any other pose (not back to the initial one).
    const auto same = G.nodes_of_grasp.find({nu.grasp, nu.arm});
    for (int v : same == G.nodes_of_grasp.end() ? kNone : same->second) {
      const Node& nv = G.node(v);
      if (v == u || nv.pose == 0 || nv.pose == nu.pose || !usable(u, v)) continue;
      relax(s, v, flag, cost(u, v, EdgeKind::Transfer));
    }
    const PartPose& pu = G.poses[static_cast<size_t>(nu.pose)];
    if (pu.onTable()) {
      for (int v : G.nodes_at_pose[static_cast<size_t>(nu.pose)]) {
        if (v == u || !usable(u, v)) continue;
        relax(s, v, flag, cost(u, v, EdgeKind::Transit));
      }
    } else if (pu.kind == PoseKind::Handover) {
      for (int v : G.nodes_at_pose[static_cast<size_t>(nu.pose)]) {
        if (G.node(v).arm == nu.arm || !usable(u, v)) continue;
        const int f = flag | (G.closingAngle(u, v) >= rules.perpendicular_min_rad ? 1 : 0);
        // The pair check is the costly part: only for edges that could improve a distance.
        const double c = cost(u, v, EdgeKind::Handover);
        if (dist[static_cast<size_t>(s)] + c >= dist[static_cast<size_t>(v) * 2 + static_cast<size_t>(f)]) continue;
        if (!handover_clear(u, v)) continue;
        relax(s, v, f, c);
      }
    }
  }
  SearchPath path;
  if (found >= 0) {
    path.found = true;
    for (int s = found; s >= 0; s = prev[static_cast<size_t>(s)]) path.nodes.push_back(s / 2);
    std::reverse(path.nodes.begin(), path.nodes.end());
  }
  return path;
}

}  // namespace twinsert::planning::detail
