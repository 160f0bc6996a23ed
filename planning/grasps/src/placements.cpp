#include "twinsert/planning/placements.hpp"

#include <LinearMath/btConvexHullComputer.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <string>

#include "twinsert/core/polygon2d.hpp"

namespace twinsert::planning {

namespace {

using core::convexHull2d;
using core::cross2;

struct Face {
  Eigen::Vector3d normal;
  double offset;
  double area;
  std::vector<int> vertices;  // hull vertex indices; for a merged group, those of all its faces
};

double segmentDistance(const Eigen::Vector2d& p, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  const Eigen::Vector2d ab = b - a;
  const double t = std::clamp((p - a).dot(ab) / std::max(ab.squaredNorm(), 1e-300), 0.0, 1.0);
  return (a + t * ab - p).norm();
}

}  // namespace

void checkParams(const PlacementParams& p) {
  const auto fail = [](const std::string& m) { throw std::invalid_argument("placement parameter " + m); };
  if (!std::isfinite(p.min_stability) || p.min_stability < 0.0) fail("min_stability must be finite and >= 0");
  if (!std::isfinite(p.coplanar_angle) || p.coplanar_angle < 0.0 || p.coplanar_angle > 0.5)
    fail("coplanar_angle must lie in [0, 0.5] rad");
  if (!std::isfinite(p.coplanar_distance) || p.coplanar_distance < 0.0)
    fail("coplanar_distance must be finite and >= 0");
  if (!std::isfinite(p.table_clearance) || p.table_clearance < 0.0) fail("table_clearance must be finite and >= 0");
  if (p.center_of_mass && !p.center_of_mass->allFinite()) fail("center_of_mass is not finite");
}

std::vector<HullFacet> hullFacets(const core::TriangleMesh& mesh, const PlacementParams& params) {
  checkParams(params);
  checkPartMesh(mesh);
  const Eigen::Vector3d com = params.center_of_mass.value_or(solidCentroid(mesh));

  std::vector<double> coords;
  coords.reserve(3 * mesh.vertices.size());
  for (const auto& v : mesh.vertices) coords.insert(coords.end(), {v.x(), v.y(), v.z()});
  btConvexHullComputer hc;
  hc.compute(coords.data(), static_cast<int>(3 * sizeof(double)), static_cast<int>(mesh.vertices.size()), 0.0, 0.0);
  // The hull computer works on a rounded integer grid; take the exact input points back.
  std::vector<Eigen::Vector3d> hv(hc.vertices.size());
  for (int i = 0; i < hc.vertices.size(); ++i) hv[i] = mesh.vertices[hc.original_vertex_index[i]];
  if (hv.size() < 4 || hc.faces.size() < 4)
    throw std::invalid_argument("part mesh has a flat convex hull; it cannot rest on a table");

  std::vector<Face> faces;
  for (int f = 0; f < hc.faces.size(); ++f) {
    // Newell's method: the normal and area of a planar polygon, robust to collinear vertices.
    const btConvexHullComputer::Edge* start = &hc.edges[hc.faces[f]];
    const btConvexHullComputer::Edge* e = start;
    std::vector<int> poly;
    do {
      poly.push_back(e->getTargetVertex());
      e = e->getNextEdgeOfFace();
    } while (e != start);
    Eigen::Vector3d nsum = Eigen::Vector3d::Zero();
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    for (size_t i = 0; i < poly.size(); ++i) {
      nsum += hv[poly[i]].cross(hv[poly[(i + 1) % poly.size()]]);
      centre += hv[poly[i]];
    }
    const double twice_area = nsum.norm();
    if (twice_area < 1e-18) continue;
    const Eigen::Vector3d n = nsum / twice_area;
    faces.push_back({n, n.dot(centre / static_cast<double>(poly.size())), 0.5 * twice_area, poly});
  }

  // Merge nearly coplanar faces, largest first so each group's plane is set by its main face.
  std::vector<size_t> order(faces.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return faces[a].area > faces[b].area; });
  std::vector<Face> groups;
  const double cos_merge = std::cos(params.coplanar_angle);
  for (size_t i : order) {
    const Face& f = faces[i];
    bool merged = false;
    for (Face& g : groups) {
      if (g.normal.dot(f.normal) >= cos_merge && std::abs(g.offset - f.offset) <= params.coplanar_distance) {
        g.vertices.insert(g.vertices.end(), f.vertices.begin(), f.vertices.end());
        merged = true;
        break;
      }
    }
    if (!merged) groups.push_back(f);
  }

  std::vector<HullFacet> facets;
  for (const Face& g : groups) {
    HullFacet facet;
    facet.normal_part = g.normal;
    // The supporting plane: no hull vertex lies beyond it. The polygon takes only the vertices of
    // the merged faces: on a finely divided curved hull, neighbouring faces' vertices lie within any
    // distance tolerance of the plane and would widen the facet.
    double offset = -std::numeric_limits<double>::infinity();
    for (const auto& v : hv) offset = std::max(offset, g.normal.dot(v));
    facet.offset = offset;
    const Eigen::Vector3d e = std::abs(g.normal.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
    const Eigen::Vector3d u = (e - e.dot(g.normal) * g.normal).normalized();
    const Eigen::Vector3d w = g.normal.cross(u);  // u × w = normal: counter-clockwise seen from outside
    std::vector<Eigen::Vector2d> pts;
    for (int i : g.vertices) pts.emplace_back(hv[i].dot(u), hv[i].dot(w));
    const std::vector<int> ring = convexHull2d(pts);
    if (ring.size() < 3) continue;  // an edge or vertex of the hull, not a facet
    std::vector<Eigen::Vector2d> poly2;
    for (int i : ring) {
      poly2.push_back(pts[i]);
      facet.polygon_part.push_back(pts[i].x() * u + pts[i].y() * w + offset * g.normal);
    }
    double twice = 0.0;
    for (size_t i = 0; i < poly2.size(); ++i) twice += cross2(poly2[i], poly2[(i + 1) % poly2.size()]);
    facet.area = 0.5 * twice;

    facet.com_height = offset - g.normal.dot(com);
    const Eigen::Vector2d c(com.dot(u), com.dot(w));
    bool inside = true;
    double dist = std::numeric_limits<double>::infinity();
    for (size_t i = 0; i < poly2.size(); ++i) {
      const Eigen::Vector2d& a = poly2[i];
      const Eigen::Vector2d& b = poly2[(i + 1) % poly2.size()];
      if (cross2(b - a, c - a) < 0.0) inside = false;
      dist = std::min(dist, segmentDistance(c, a, b));
    }
    facet.boundary_distance = inside ? dist : -dist;
    // A centre of mass on or above the plane (only possible with a user-given one) never rests.
    facet.stability =
        facet.com_height > 0.0 ? facet.boundary_distance / facet.com_height : -std::numeric_limits<double>::infinity();
    facets.push_back(std::move(facet));
  }
  std::stable_sort(facets.begin(), facets.end(),
                   [](const HullFacet& a, const HullFacet& b) { return a.stability > b.stability; });
  return facets;
}

double lowestHandPoint(const GripperModel& gripper, const core::Pose& T_table_tcp,
                       const std::vector<double>& jaw_widths) {
  double lowest = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < gripper.shapes().size(); ++i) {
    const core::CollisionGeometry& g = gripper.shapes()[i].geometry;
    for (double w : jaw_widths) {
      const core::Pose T = T_table_tcp * gripper.T_tcp_geometry(i, w);
      const Eigen::Matrix3d& R = T.linear();
      const double zc = T.translation().z();
      double z = zc;
      switch (g.type) {
        case core::GeometryType::Box:
          z = zc - 0.5 * (std::abs(R(2, 0)) * g.box_size.x() + std::abs(R(2, 1)) * g.box_size.y() +
                          std::abs(R(2, 2)) * g.box_size.z());
          break;
        case core::GeometryType::Cylinder: {
          const double az = std::abs(R(2, 2));
          z = zc - 0.5 * g.length * az - g.radius * std::sqrt(std::max(0.0, 1.0 - az * az));
          break;
        }
        case core::GeometryType::Sphere:
          z = zc - g.radius;
          break;
        case core::GeometryType::Mesh:
        case core::GeometryType::ConvexHull: {
          const std::vector<Eigen::Vector3d>* pts = &g.hull_points;
          if (g.type == core::GeometryType::Mesh && g.mesh) pts = &g.mesh->vertices;
          for (const auto& p : *pts) z = std::min(z, (T * p).z());
          break;
        }
      }
      lowest = std::min(lowest, z);
    }
  }
  return lowest;
}

std::vector<int> graspsClearOfTable(const core::Pose& T_table_part, const std::vector<Grasp>& grasps,
                                    const GripperModel& gripper, double clearance) {
  if (!std::isfinite(clearance) || clearance < 0.0)
    throw std::invalid_argument("table clearance must be finite and >= 0, got " + std::to_string(clearance));
  std::vector<int> usable;
  for (size_t i = 0; i < grasps.size(); ++i) {
    const Grasp& g = grasps[i];
    // The fingers slide linearly, so their lowest point over the closing travel is at one end.
    if (lowestHandPoint(gripper, T_table_part * g.T_part_tcp, {g.approach_width, g.jaw_width}) >= clearance)
      usable.push_back(static_cast<int>(i));
  }
  return usable;
}

std::vector<StablePlacement> stablePlacements(const core::TriangleMesh& mesh, const std::vector<Grasp>& grasps,
                                              const GripperModel& gripper, const PlacementParams& params) {
  const std::vector<HullFacet> facets = hullFacets(mesh, params);
  const Eigen::Vector3d com = params.center_of_mass.value_or(solidCentroid(mesh));
  std::vector<StablePlacement> placements;
  for (const HullFacet& f : facets) {
    if (f.stability < params.min_stability) continue;
    StablePlacement p;
    p.facet = f;
    p.T_table_part.linear() =
        Eigen::Quaterniond::FromTwoVectors(f.normal_part, -Eigen::Vector3d::UnitZ()).toRotationMatrix();
    const Eigen::Vector3d rc = p.T_table_part.linear() * com;
    p.T_table_part.translation() = Eigen::Vector3d(-rc.x(), -rc.y(), f.offset);
    p.usable_grasps = graspsClearOfTable(p.T_table_part, grasps, gripper, params.table_clearance);
    placements.push_back(std::move(p));
  }
  return placements;
}

}  // namespace twinsert::planning
