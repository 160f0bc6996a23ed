#include "twinsert/twin/builtin_parts.hpp"

namespace twinsert::twin {

namespace {

core::CollisionGeometry box(const Eigen::Vector3d& size, const Eigen::Vector3d& centre) {
  core::CollisionGeometry g;
  g.type = core::GeometryType::Box;
  g.box_size = size;
  g.T_link_geometry = core::Pose::Identity();
  g.T_link_geometry.translation() = centre;
  return g;
}

Eigen::Matrix3d boxInertia(const Eigen::Vector3d& s, double m) {
  return Eigen::Vector3d(m / 12.0 * (s.y() * s.y() + s.z() * s.z()), m / 12.0 * (s.x() * s.x() + s.z() * s.z()),
                         m / 12.0 * (s.x() * s.x() + s.y() * s.y()))
      .asDiagonal();
}

}  // namespace

PartSpec makeBoxPart(const std::string& name, const Eigen::Vector3d& size, double mass_kg) {
  PartSpec p;
  p.name = name;
  p.geometry = {box(size, Eigen::Vector3d::Zero())};
  p.mass_kg = mass_kg;
  p.inertia_com = boxInertia(size, mass_kg);
  return p;
}

PartSpec makeSquarePeg(const std::string& name, const SquarePegHole& d) {
  const double a = 0.5 * d.peg_side, t = a - d.peg_chamfer, c = d.peg_chamfer, L = d.peg_length;
  core::CollisionGeometry hull;
  hull.type = core::GeometryType::ConvexHull;
  for (double sx : {-1.0, 1.0})
    for (double sy : {-1.0, 1.0}) {
      hull.hull_points.emplace_back(sx * t, sy * t, 0.0);  // chamfered tip face
      hull.hull_points.emplace_back(sx * a, sy * a, c);
      hull.hull_points.emplace_back(sx * a, sy * a, L);
    }
  PartSpec p;
  p.name = name;
  p.geometry = {hull};
  p.mass_kg = d.peg_mass;
  // The chamfer removes a fraction of a percent of the volume: a full bar is accurate enough.
  p.com_part = Eigen::Vector3d(0.0, 0.0, 0.5 * L);
  p.inertia_com = boxInertia(Eigen::Vector3d(d.peg_side, d.peg_side, L), d.peg_mass);
  return p;
}

PartSpec makeSquareHoleBlock(const std::string& name, const SquarePegHole& d) {
  const double B = d.block_side, h = d.holeSide(), wall = 0.5 * (B - h);
  const double zc = d.floor_thickness + 0.5 * d.hole_depth;
  PartSpec p;
  p.name = name;
  p.geometry = {
      box({B, B, d.floor_thickness}, {0.0, 0.0, 0.5 * d.floor_thickness}),
      // Two full-length walls along x and two short ones between them along y.
      box({B, wall, d.hole_depth}, {0.0, 0.5 * (h + wall), zc}),
      box({B, wall, d.hole_depth}, {0.0, -0.5 * (h + wall), zc}),
      box({wall, h, d.hole_depth}, {0.5 * (h + wall), 0.0, zc}),
      box({wall, h, d.hole_depth}, {-0.5 * (h + wall), 0.0, zc}),
  };
  p.mass_kg = 0.0;
  return p;
}

}  // namespace twinsert::twin
