// Plane geometry shared by the planner's placements and the twin's feature contact model.
#pragma once

#include <Eigen/Core>
#include <vector>

namespace twinsert::core {

// z of the cross product of two plane vectors (twice the signed area they span).
inline double cross2(const Eigen::Vector2d& a, const Eigen::Vector2d& b) { return a.x() * b.y() - a.y() * b.x(); }

// Convex hull by Andrew's monotone chain: indices into `pts`, counter-clockwise from the leftmost
// (lowest) point, collinear points (turns of at most 1e-18 in the points' units squared) dropped.
// Fewer than 3 points come back as they are, sorted.
std::vector<int> convexHull2d(const std::vector<Eigen::Vector2d>& pts);

}  // namespace twinsert::core
