#include "bullet_shapes.hpp"

#include <LinearMath/btConvexHullComputer.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace twinsert::twin::detail {

namespace {

// Small hulls (hole wall staves, 12-20 points) are faster scanned than climbed.
constexpr int kLinearScanMax = 32;

// A convex hull whose support mapping climbs the hull's vertex graph (steepest ascent) from a
// start looked up in a cube map of directions, instead of scanning every point. On a convex
// polytope a vertex with no better neighbour is the global maximum, so the answer is exact. A round
// peg (32-gon with chamfer, 176 points once shrunk by the margin) made the linear scan of
// btConvexHullShape the bulk of the compound narrow phase. The shape reports
// CUSTOM_CONVEX_SHAPE_TYPE so that Bullet's non-virtual support switch calls the virtual one
// here; the dispatcher still pairs it with the convex-convex (GJK) algorithm.
class ClimbingHullShape final : public btConvexHullShape {
 public:
  ClimbingHullShape(const btAlignedObjectArray<btVector3>& points, std::vector<int> offsets,
                    std::vector<int> neighbours)
      : offsets_(std::move(offsets)), neighbours_(std::move(neighbours)) {
    for (int i = 0; i < points.size(); ++i) addPoint(points[i], false);
    m_shapeType = CUSTOM_CONVEX_SHAPE_TYPE;
    // Climbs start from the support vertex of the nearest cell centre of a cube map of directions,
    // so a climb takes a step or two instead of walking round a ring.
    start_.resize(6 * kCells * kCells);
    for (int face = 0; face < 6; ++face)
      for (int u = 0; u < kCells; ++u)
        for (int v = 0; v < kCells; ++v) {
          btVector3 d;
          const double a = -1.0 + (2.0 * u + 1.0) / kCells, b = -1.0 + (2.0 * v + 1.0) / kCells;
          const int axis = face / 2;
          const double sign = face % 2 == 0 ? 1.0 : -1.0;
          d[axis] = sign;
          d[(axis + 1) % 3] = a;
          d[(axis + 2) % 3] = b;
          int best = 0;
          for (int i = 1; i < points.size(); ++i)
            if (points[i].dot(d) > points[best].dot(d)) best = i;
          start_[static_cast<size_t>((face * kCells + u) * kCells + v)] = best;
        }
  }

  btVector3 localGetSupportingVertexWithoutMargin(const btVector3& dir) const override {
    const btVector3* p = getUnscaledPoints();
    int best = start_[cell(dir)];
    double best_dot = p[best].dot(dir);
    // Steepest ascent over the neighbours until none is better.
    for (int from = -1; from != best;) {
      from = best;
      for (int k = offsets_[static_cast<size_t>(from)]; k < offsets_[static_cast<size_t>(from) + 1]; ++k) {
        const int n = neighbours_[static_cast<size_t>(k)];
        const double d = p[n].dot(dir);
        if (d > best_dot) {
          best = n;
          best_dot = d;
        }
      }
    }
    return p[best];
  }

  void batchedUnitVectorGetSupportingVertexWithoutMargin(const btVector3* dirs, btVector3* out,
                                                         int count) const override {
    for (int i = 0; i < count; ++i) {
      out[i] = localGetSupportingVertexWithoutMargin(dirs[i]);
      out[i][3] = out[i].dot(dirs[i]);
    }
  }

  const char* getName() const override { return "ClimbingHull"; }

 private:
  std::vector<int> offsets_;  // neighbours of vertex i: neighbours_[offsets_[i] .. offsets_[i + 1])
  std::vector<int> neighbours_;
  static constexpr int kCells = 8;  // cube map cells per face side

  // Cube map cell of a direction: the face of its largest component, then the other two divided by it.
  static size_t cell(const btVector3& d) {
    const double ax = std::abs(d.x()), ay = std::abs(d.y()), az = std::abs(d.z());
    const int axis = ax >= ay && ax >= az ? 0 : (ay >= az ? 1 : 2);
    const double m = d[axis];
    if (m == 0.0) return 0;
    const int face = 2 * axis + (m > 0.0 ? 0 : 1);
    const double inv = 1.0 / std::abs(m);
    auto bin = [inv](double c) { return std::clamp(static_cast<int>((c * inv + 1.0) * 0.5 * kCells), 0, kCells - 1); };
    return static_cast<size_t>((face * kCells + bin(d[(axis + 1) % 3])) * kCells + bin(d[(axis + 2) % 3]));
  }

  std::vector<int> start_;  // per cube map cell: where the climb starts
};

std::unique_ptr<btCollisionShape> hullShape(const std::vector<Eigen::Vector3d>& points, double margin) {
  if (points.size() < 4) throw std::invalid_argument("convex hull needs at least 4 points");
  std::vector<double> coords;
  coords.reserve(points.size() * 3);
  for (const auto& p : points) coords.insert(coords.end(), {p.x(), p.y(), p.z()});
  // Bullet inflates a hull by its margin, so shrink the hull by that much along the face normals.
  btConvexHullComputer hull;
  const double shrunk =
      hull.compute(coords.data(), 3 * static_cast<int>(sizeof(double)), static_cast<int>(points.size()), margin, 0.0);
  std::unique_ptr<btConvexHullShape> shape;
  if (shrunk >= 0.0 && hull.vertices.size() >= 4 && hull.vertices.size() <= kLinearScanMax) {
    shape = std::make_unique<btConvexHullShape>();
    for (int i = 0; i < hull.vertices.size(); ++i) shape->addPoint(hull.vertices[i], false);
  } else if (shrunk >= 0.0 && hull.vertices.size() >= 4) {
    // Vertex graph from the hull's directed edges (each edge is stored in both directions).
    const size_t nv = static_cast<size_t>(hull.vertices.size());
    std::vector<std::vector<int>> adjacency(nv);
    for (int e = 0; e < hull.edges.size(); ++e) {
      const btConvexHullComputer::Edge& edge = hull.edges[e];
      adjacency[static_cast<size_t>(edge.getSourceVertex())].push_back(edge.getTargetVertex());
    }
    std::vector<int> offsets{0}, neighbours;
    for (const auto& a : adjacency) {
      neighbours.insert(neighbours.end(), a.begin(), a.end());
      offsets.push_back(static_cast<int>(neighbours.size()));
    }
    shape = std::make_unique<ClimbingHullShape>(hull.vertices, std::move(offsets), std::move(neighbours));
  } else {
    shape = std::make_unique<btConvexHullShape>();
    for (const auto& p : points) shape->addPoint(toBt(p), false);  // too thin to shrink: keep it
  }
  // The margin first: the hull caches its AABB (inflated by the margin) in recalcLocalAabb, and
  // with Bullet's default 4 cm margin every child of a part overlapped every other child's box,
  // so the compound narrow phase ran GJK on all child pairs (16 x 352 for the manifold).
  shape->setMargin(margin);
  shape->recalcLocalAabb();
  return shape;
}

}  // namespace

OwnedCompound buildCompound(const std::vector<core::CollisionGeometry>& geometry, const core::Pose& T_body_owner,
                            double margin) {
  OwnedCompound out;
  // With its dynamic AABB tree a compound pairs with another compound through Bullet's
  // compound-compound algorithm (tree against tree); without one it falls back to each child
  // against the whole other compound.
  out.compound = std::make_unique<btCompoundShape>(true, static_cast<int>(geometry.size()));
  for (const auto& g : geometry) {
    std::unique_ptr<btCollisionShape> child;
    switch (g.type) {
      case core::GeometryType::Box:
        child = std::make_unique<btBoxShape>(toBt(0.5 * g.box_size));
        child->setMargin(margin);
        break;
      case core::GeometryType::Cylinder:
        child = std::make_unique<btCylinderShapeZ>(btVector3(g.radius, g.radius, 0.5 * g.length));
        child->setMargin(margin);
        break;
      case core::GeometryType::Sphere:
        child = std::make_unique<btSphereShape>(g.radius);  // a sphere is all margin
        break;
      case core::GeometryType::ConvexHull:
        child = hullShape(g.hull_points, margin);
        break;
      case core::GeometryType::Mesh: {
        if (!g.mesh) throw std::invalid_argument("mesh geometry '" + g.mesh_path + "' is not loaded");
        std::vector<Eigen::Vector3d> pts(g.mesh->vertices.begin(), g.mesh->vertices.end());
        child = hullShape(pts, margin);
        break;
      }
    }
    out.compound->addChildShape(toBt(T_body_owner * g.T_link_geometry), child.get());
    out.children.push_back(std::move(child));
  }
  return out;
}

}  // namespace twinsert::twin::detail
