#include "twinsert/core/polygon2d.hpp"

#include <algorithm>
#include <cstddef>
#include <numeric>

namespace twinsert::core {

std::vector<int> convexHull2d(const std::vector<Eigen::Vector2d>& pts) {
  std::vector<int> order(pts.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(),
            [&](int a, int b) { return pts[a].x() != pts[b].x() ? pts[a].x() < pts[b].x() : pts[a].y() < pts[b].y(); });
  if (order.size() < 3) return order;
  std::vector<int> hull(2 * order.size());
  size_t k = 0;
  for (size_t pass = 0; pass < 2; ++pass) {
    const size_t start = k;
    for (size_t j = 0; j < order.size(); ++j) {
      const int i = pass == 0 ? order[j] : order[order.size() - 1 - j];
      while (k >= start + 2 && cross2(pts[hull[k - 1]] - pts[hull[k - 2]], pts[i] - pts[hull[k - 2]]) <= 1e-18) --k;
      hull[k++] = i;
    }
    --k;  // the last point of each chain starts the other
  }
  hull.resize(k);
  return hull;
}

}  // namespace twinsert::core
