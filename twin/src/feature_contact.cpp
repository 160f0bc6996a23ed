#include "feature_contact.hpp"

#include <BulletCollision/CollisionDispatch/btActivatingCollisionAlgorithm.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <new>
#include <stdexcept>
#include <utility>

#include "twinsert/core/polygon2d.hpp"

namespace twinsert::twin::detail {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kPi = 3.14159265358979323846;
// A feature's box is padded by this much (m), beyond any contact breaking threshold in use.
constexpr double kBoxPad = 2e-4;
// Points between samples of a ring, m. A round peg pressed on a wall of 0.1 mm clearance reads
// its depth at most e (1 - cos(pi spacing / 2 pi r)) short: under 1 µm for these sizes.
constexpr double kSampleSpacing = 6e-4;

using core::cross2;

// Closest point of segment ab to p.
Eigen::Vector2d closestOnSegment(const Eigen::Vector2d& p, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  const Eigen::Vector2d ab = b - a;
  const double t = std::clamp((p - a).dot(ab) / std::max(ab.squaredNorm(), 1e-30), 0.0, 1.0);
  return a + t * ab;
}

bool tagged(const std::vector<std::string>& tags, const std::string& name) {
  return std::find(tags.begin(), tags.end(), name) != tags.end();
}

bool insideConvex(const std::vector<Eigen::Vector2d>& poly, const Eigen::Vector2d& p, double tolerance) {
  for (size_t i = 0; i < poly.size(); ++i) {
    const Eigen::Vector2d& a = poly[i];
    const Eigen::Vector2d& b = poly[(i + 1) % poly.size()];
    const Eigen::Vector2d e = b - a;
    if (cross2(e, p - a) < -tolerance * e.norm()) return false;
  }
  return true;
}

double polygonArea(const std::vector<Eigen::Vector2d>& poly) {
  double a = 0.0;
  for (size_t i = 0; i < poly.size(); ++i) a += cross2(poly[i], poly[(i + 1) % poly.size()]);
  return 0.5 * a;
}

}  // namespace

std::vector<Eigen::Vector3d> pieceHullPoints(const core::CollisionGeometry& g) {
  std::vector<Eigen::Vector3d> local;
  switch (g.type) {
    case core::GeometryType::ConvexHull:
      local = g.hull_points;
      break;
    case core::GeometryType::Mesh:
      if (g.mesh) local.assign(g.mesh->vertices.begin(), g.mesh->vertices.end());
      break;
    case core::GeometryType::Box:
    case core::GeometryType::Cylinder:
    case core::GeometryType::Sphere: {
      const Eigen::Vector3d half =
          g.type == core::GeometryType::Box
              ? Eigen::Vector3d(0.5 * g.box_size)
              : Eigen::Vector3d(g.radius, g.radius, g.type == core::GeometryType::Sphere ? g.radius : 0.5 * g.length);
      for (int i = 0; i < 8; ++i)
        local.emplace_back((i & 1 ? 1 : -1) * half.x(), (i & 2 ? 1 : -1) * half.y(), (i & 4 ? 1 : -1) * half.z());
      break;
    }
  }
  for (auto& p : local) p = g.T_link_geometry * p;
  return local;
}

double chamferedCornerDistance(double x, double y, double c, double& gx, double& gy) {
  if (x >= 0.0 && y >= 0.0 && x + y >= c) {
    // Inside a convex region the distance to the boundary is the least distance to an edge line.
    double depth = x;
    gx = -1.0;
    gy = 0.0;
    if (y < depth) {
      depth = y;
      gx = 0.0;
      gy = -1.0;
    }
    if (c > 0.0) {
      const double ch = (x + y - c) * M_SQRT1_2;
      if (ch < depth) {
        depth = ch;
        gx = gy = -M_SQRT1_2;
      }
    }
    return -depth;
  }
  // Outside: the nearest of the wall ray (0, y >= c), the face ray (x >= c, 0) and the chamfer.
  std::array<Eigen::Vector2d, 3> q = {Eigen::Vector2d(0.0, std::max(y, c)), Eigen::Vector2d(std::max(x, c), 0.0),
                                      closestOnSegment({x, y}, {c, 0.0}, {0.0, c})};
  const Eigen::Vector2d p(x, y);
  size_t best = 0;
  for (size_t i = 1; i < q.size(); ++i)
    if ((p - q[i]).squaredNorm() < (p - q[best]).squaredNorm()) best = i;
  const Eigen::Vector2d d = p - q[best];
  const double dist = d.norm();
  if (dist > 0.0) {
    gx = d.x() / dist;
    gy = d.y() / dist;
  } else {
    gx = gy = -M_SQRT1_2;
  }
  return dist;
}

Profile Profile::circle(double radius) {
  if (!(radius > 0.0)) throw std::invalid_argument("circle profile needs a positive radius");
  Profile p;
  p.radius_ = radius;
  return p;
}

Profile Profile::polygon(const std::vector<Eigen::Vector2d>& ccw) {
  if (ccw.size() < 3) throw std::invalid_argument("polygon profile needs at least 3 points");
  Profile p;
  p.vertices_ = ccw;
  if (polygonArea(p.vertices_) < 0.0) std::reverse(p.vertices_.begin(), p.vertices_.end());
  const size_t n = p.vertices_.size();
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d e = p.vertices_[(i + 1) % n] - p.vertices_[i];
    if (e.norm() <= 1e-12) throw std::invalid_argument("polygon profile has a repeated point");
    const Eigen::Vector2d f = p.vertices_[(i + 2) % n] - p.vertices_[(i + 1) % n];
    if (cross2(e, f) < -1e-15) throw std::invalid_argument("polygon profile is not convex");
    p.normals_.emplace_back(e.y() / e.norm(), -e.x() / e.norm());
  }
  return p;
}

double Profile::distance(const Eigen::Vector2d& p, Eigen::Vector2d& grad) const {
  if (radius_ > 0.0) {
    const double r = p.norm();
    grad = r > 1e-15 ? Eigen::Vector2d(p / r) : Eigen::Vector2d(1.0, 0.0);
    return r - radius_;
  }
  const size_t n = vertices_.size();
  double worst = -kInf;
  size_t worst_edge = 0;
  for (size_t i = 0; i < n; ++i) {
    const double s = normals_[i].dot(p - vertices_[i]);
    if (s > worst) {
      worst = s;
      worst_edge = i;
    }
  }
  if (worst <= 0.0) {  // inside: the nearest edge line
    grad = normals_[worst_edge];
    return worst;
  }
  double best = kInf;
  for (size_t i = 0; i < n; ++i) {
    if (normals_[i].dot(p - vertices_[i]) <= 0.0) continue;  // only edges that face p can be nearest
    const Eigen::Vector2d q = closestOnSegment(p, vertices_[i], vertices_[(i + 1) % n]);
    const double d = (p - q).norm();
    if (d < best) {
      best = d;
      grad = best > 0.0 ? Eigen::Vector2d((p - q) / best) : normals_[i];
    }
  }
  return best;
}

std::vector<Eigen::Vector2d> Profile::sample(double offset, double spacing, std::vector<size_t>* corners) const {
  std::vector<Eigen::Vector2d> out;
  if (corners) corners->clear();
  if (radius_ > 0.0) {
    const double r = radius_ + offset;
    const int count = std::clamp(static_cast<int>(std::ceil(2.0 * kPi * r / spacing)), 12, 128);
    for (int i = 0; i < count; ++i) {
      const double a = 2.0 * kPi * i / count;
      out.emplace_back(r * std::cos(a), r * std::sin(a));
    }
    return out;
  }
  // Each vertex moves so that every edge line moves by `offset` along its normal (a miter).
  const size_t n = vertices_.size();
  std::vector<Eigen::Vector2d> moved(n);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d& n0 = normals_[(i + n - 1) % n];
    const Eigen::Vector2d& n1 = normals_[i];
    moved[i] = vertices_[i] + offset * (n0 + n1) / (1.0 + n0.dot(n1));
  }
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d& a = moved[i];
    const Eigen::Vector2d& b = moved[(i + 1) % n];
    const int pieces = std::max(1, static_cast<int>(std::ceil((b - a).norm() / spacing)));
    if (corners) corners->push_back(out.size());
    for (int k = 0; k < pieces; ++k) out.push_back(a + (b - a) * (static_cast<double>(k) / pieces));
  }
  return out;
}

FeatureSolid::FeatureSolid(const core::PartFeature& f, const core::Pose& T_body_part, std::vector<Eigen::Vector2d> tile,
                           double sample_spacing_m)
    : name_(f.name), peg_(f.role == "peg"), tile_(std::move(tile)) {
  if (f.role != "peg" && f.role != "hole")
    throw std::invalid_argument("feature '" + f.name + "': role must be peg or hole, not '" + f.role + "'");
  if (f.kind == "circle") {
    const auto it = f.dimensions.find("diameter");
    if (it == f.dimensions.end()) throw std::invalid_argument("feature '" + f.name + "': circle without a diameter");
    profile_ = Profile::circle(0.5 * it->second);
  } else {
    try {
      profile_ = Profile::polygon(f.profile);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument("feature '" + f.name + "': " + e.what());
    }
  }
  length_ = f.axial_max - f.axial_min;
  if (!(length_ > 0.0)) throw std::invalid_argument("feature '" + f.name + "': empty axial range");
  entry_ = f.entry;
  sigma_ = std::abs(f.entry - f.axial_min) <= std::abs(f.entry - f.axial_max) ? 1.0 : -1.0;
  chamfer_ = std::clamp(f.chamfer, 0.0, 0.5 * length_);
  T_body_feature_ = T_body_part * f.T_part_feature;
  T_feature_body_ = T_body_feature_.inverse();
  for (const auto& v : tile_) tile_box_.extend(v);

  // Convex edges: where the chamfer meets the entry end (x = c, y = 0) and where it meets the
  // side wall (x = 0, y = c); one edge without a chamfer. x is depth into the material: inside the
  // profile for a peg, outside it for a hole.
  const double inward = peg_ ? -1.0 : 1.0;
  std::vector<std::pair<double, double>> edges = {{chamfer_, 0.0}};
  if (chamfer_ > 0.0) edges.emplace_back(0.0, chamfer_);
  for (const auto& [x, y] : edges) {
    Ring ring;
    const double z = entry_ + sigma_ * y;
    for (const auto& q : profile_.sample(inward * x, sample_spacing_m, &ring.corners))
      ring.points.push_back(T_body_feature_ * Eigen::Vector3d(q.x(), q.y(), z));
    ring.live.assign(ring.points.size(), 1);
    if (profile_.isCircle()) ring.circle_radius = profile_.radius() + inward * x;
    for (const auto& p : ring.points) ring.centre += p;
    ring.centre /= static_cast<double>(ring.points.size());
    for (const auto& p : ring.points) ring.radius = std::max(ring.radius, (p - ring.centre).norm());
    rings_.push_back(std::move(ring));
  }

  // The box of the material: the tile (hole) or the profile (peg) over the axial range.
  Eigen::AlignedBox2d lateral;
  if (peg_) {
    for (const auto& q : profile_.sample(0.0, sample_spacing_m)) lateral.extend(q);
  } else {
    lateral = tile_box_;
  }
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector2d corner = lateral.corner(static_cast<Eigen::AlignedBox2d::CornerType>(i & 3));
    const double z = entry_ + sigma_ * (i & 4 ? length_ + kBoxPad : -kBoxPad);
    box_.extend(T_body_feature_ * Eigen::Vector3d(corner.x(), corner.y(), z));
  }
  box_.min().array() -= kBoxPad;
  box_.max().array() += kBoxPad;
}

double FeatureSolid::cornerCoordinates(const Eigen::Vector3d& p, double& x, double& y, Eigen::Vector2d& grad_d) const {
  const double d = profile_.distance(p.head<2>(), grad_d);
  x = peg_ ? -d : d;
  y = sigma_ * (p.z() - entry_);
  return d;
}

bool FeatureSolid::insideTile(const Eigen::Vector2d& p) const {
  if (peg_) return true;
  if (!tile_box_.contains(p)) return false;
  return insideConvex(tile_, p, 0.0);
}

double FeatureSolid::signedDistance(const Eigen::Vector3d& p, Eigen::Vector3d& normal, double cutoff) const {
  double x = 0.0, y = 0.0;
  Eigen::Vector2d grad_d;
  cornerCoordinates(p, x, y, grad_d);
  if (y > length_) return kInf;
  // Outside a convex region the distance is at least that to each boundary line it lies beyond.
  const double beyond = std::max({-x, -y, (chamfer_ - x - y) * M_SQRT1_2});
  if (beyond > cutoff) return beyond;
  if (!insideTile(p.head<2>())) return kInf;
  double gx = 0.0, gy = 0.0;
  const double phi = chamferedCornerDistance(x, y, chamfer_, gx, gy);
  const Eigen::Vector2d lateral = (peg_ ? -gx : gx) * grad_d;
  normal = Eigen::Vector3d(lateral.x(), lateral.y(), sigma_ * gy);
  return phi;
}

double FeatureSolid::lowerBound(const Eigen::Vector3d& p) const {
  double x = 0.0, y = 0.0;
  Eigen::Vector2d grad_d;
  cornerCoordinates(p, x, y, grad_d);
  double gx = 0.0, gy = 0.0;
  return chamferedCornerDistance(x, y, chamfer_, gx, gy);
}

double FeatureSolid::cavitySide(const Eigen::Vector3d& p, Eigen::Vector3d& normal) const {
  if (peg_) return -kInf;
  double x = 0.0, y = 0.0;
  Eigen::Vector2d grad_d;
  cornerCoordinates(p, x, y, grad_d);
  if (y < 0.0 || y > length_) return -kInf;
  double gx = 0.0, gy = 0.0;
  const double phi = chamferedCornerDistance(x, y, chamfer_, gx, gy);
  const Eigen::Vector2d lateral = gx * grad_d;
  normal = Eigen::Vector3d(lateral.x(), lateral.y(), sigma_ * gy);
  return phi;
}

namespace {

// The hole's lateral bound: the 2-D hull (feature frame) of the pieces that wall it. A hole none
// of whose pieces names it (the USB plug's slot, walled by its shell) takes the smallest hull of
// another feature's pieces that holds its whole profile; failing that, the whole part.
std::vector<Eigen::Vector2d> tileOf(const PartSpec& spec, const core::PartFeature& f) {
  const core::Pose T_feature_part = f.T_part_feature.inverse();
  auto hullOfPieces = [&](const std::string& feature) {
    std::vector<Eigen::Vector2d> pts;
    for (size_t i = 0; i < spec.geometry.size(); ++i) {
      if (!feature.empty() && (i >= spec.piece_features.size() || !tagged(spec.piece_features[i], feature))) continue;
      for (const auto& p : pieceHullPoints(spec.geometry[i])) pts.push_back((T_feature_part * p).head<2>());
    }
    std::vector<Eigen::Vector2d> hull;
    for (const int i : core::convexHull2d(pts)) hull.push_back(pts[static_cast<size_t>(i)]);
    return hull;
  };
  std::vector<Eigen::Vector2d> own = hullOfPieces(f.name);
  if (own.size() >= 3) return own;
  std::vector<Eigen::Vector2d> best;
  for (const auto& g : spec.features) {
    if (g.name == f.name) continue;
    std::vector<Eigen::Vector2d> h = hullOfPieces(g.name);
    if (h.size() < 3) continue;
    const bool holds = std::all_of(f.profile.begin(), f.profile.end(),
                                   [&](const Eigen::Vector2d& q) { return insideConvex(h, q, 1e-9); });
    if (holds && (best.empty() || polygonArea(h) < polygonArea(best))) best = std::move(h);
  }
  return best.empty() ? hullOfPieces("") : best;
}

// The model takes a hole's cavity as empty over its axial range: a piece tagged as its wall with a
// point well inside the cavity (a floor) breaks that.
bool wallsLeaveCavityEmpty(const PartSpec& spec, const core::PartFeature& f, const FeatureSolid& solid) {
  if (solid.isPeg()) return true;
  constexpr double kTolerance = 1e-4;
  for (size_t i = 0; i < spec.geometry.size() && i < spec.piece_features.size(); ++i) {
    if (!tagged(spec.piece_features[i], f.name)) continue;
    for (const auto& p : pieceHullPoints(spec.geometry[i])) {
      const Eigen::Vector3d q = f.T_part_feature.inverse() * p;
      if (solid.lowerBound(q) > kTolerance) return false;
    }
  }
  return true;
}

const core::PartFeature* mateOf(const core::PartFeature& f, const PartSpec& other) {
  for (const auto& g : other.features)
    if (g.name == f.mates_with && g.mates_with == f.name && g.role != f.role) return &g;
  return nullptr;
}

}  // namespace

std::unique_ptr<FeaturePairModel> makeFeaturePair(const PartSpec& spec_a, const core::Pose& T_body_part_a,
                                                  double margin_a, const btCollisionObject* object_a,
                                                  const PartSpec& spec_b, const core::Pose& T_body_part_b,
                                                  double margin_b, const btCollisionObject* object_b) {
  auto model = std::make_unique<FeaturePairModel>();
  auto side = [](FeatureSide& s, const PartSpec& spec, const PartSpec& other, const core::Pose& T_body_part,
                 double margin, const btCollisionObject* object) {
    s.object = object;
    std::vector<std::string> names;
    for (const auto& f : spec.features) {
      const bool hole = f.role == "hole";
      FeatureSolid solid(f, T_body_part, hole ? tileOf(spec, f) : std::vector<Eigen::Vector2d>{}, kSampleSpacing);
      if (hole) s.holes.push_back(solid);
      if (!mateOf(f, other)) continue;
      if (!wallsLeaveCavityEmpty(spec, f, solid)) return false;
      s.features.push_back(std::move(solid));
      names.push_back(f.name);
    }
    // An edge point inside another feature (a hole's rim where a channel opens from it, a peg's
    // edge buried in another peg) is no edge.
    constexpr double kInside = 1e-6;
    for (auto& f : s.features) {
      f.filterRings([&](const Eigen::Vector3d& p_body) {
        for (const auto& g : f.isPeg() ? s.features : s.holes) {
          if (g.name() == f.name() || g.isPeg() != f.isPeg()) continue;
          Eigen::Vector3d n;
          const Eigen::Vector3d q = g.T_feature_body() * p_body;
          if (f.isPeg() ? g.signedDistance(q, n) < -kInside : g.cavitySide(q, n) > -kInside) return false;
        }
        return true;
      });
    }
    std::vector<core::CollisionGeometry> walls, rest;
    for (size_t i = 0; i < spec.geometry.size(); ++i) {
      const bool wall = i < spec.piece_features.size() &&
                        std::any_of(names.begin(), names.end(),
                                    [&](const std::string& n) { return tagged(spec.piece_features[i], n); });
      (wall ? walls : rest).push_back(spec.geometry[i]);
    }
    if (!walls.empty()) s.walls = buildCompound(walls, T_body_part, margin);
    if (!rest.empty()) s.rest = buildCompound(rest, T_body_part, margin);
    return true;
  };
  try {
    if (!side(model->a, spec_a, spec_b, T_body_part_a, margin_a, object_a)) return nullptr;
    if (!side(model->b, spec_b, spec_a, T_body_part_b, margin_b, object_b)) return nullptr;
  } catch (const std::invalid_argument&) {
    return nullptr;  // a feature the model cannot describe (a non-convex profile): compound model
  }
  if (model->a.features.empty() || model->b.features.empty()) return nullptr;
  return model;
}

namespace {

class FeatureContactAlgorithm final : public btActivatingCollisionAlgorithm {
 public:
  FeatureContactAlgorithm(const btCollisionAlgorithmConstructionInfo& ci, const btCollisionObjectWrapper* body0,
                          const btCollisionObjectWrapper* body1, const FeaturePairModel& model)
      : btActivatingCollisionAlgorithm(ci, body0, body1), model_(model) {
    slots_[0].resize(ringCount(model.a) * model.b.features.size(), nullptr);
    slots_[1].resize(ringCount(model.b) * model.a.features.size(), nullptr);
  }

  ~FeatureContactAlgorithm() override {
    for (auto& s : sub_)
      if (s) {
        s->~btCollisionAlgorithm();
        m_dispatcher->freeCollisionAlgorithm(s);
      }
    for (auto& slots : slots_)
      for (btPersistentManifold* m : slots)
        if (m) m_dispatcher->releaseManifold(m);
  }

  void processCollision(const btCollisionObjectWrapper* body0, const btCollisionObjectWrapper* body1,
                        const btDispatcherInfo& info, btManifoldResult* out) override {
    const bool a_first = body0->getCollisionObject() == model_.a.object;
    const btCollisionObjectWrapper* wa = a_first ? body0 : body1;
    const btCollisionObjectWrapper* wb = a_first ? body1 : body0;
    // The compound path for all but wall against wall: A whole against B's rest, A's rest
    // against B's walls.
    runCompound(0, wa, wa->getCollisionShape(), wb, model_.b.rest.compound.get(), a_first, info);
    runCompound(1, wa, model_.a.rest.compound.get(), wb, model_.b.walls.compound.get(), a_first, info);
    const core::Pose T_world_a = toEigen(wa->getWorldTransform());
    const core::Pose T_world_b = toEigen(wb->getWorldTransform());
    // Edges of A's features against B's, then of B's against A's.
    sampleEdges(model_.a, T_world_a, model_.b, T_world_b, !a_first, slots_[0], out);
    sampleEdges(model_.b, T_world_b, model_.a, T_world_a, a_first, slots_[1], out);
  }

  btScalar calculateTimeOfImpact(btCollisionObject*, btCollisionObject*, const btDispatcherInfo&,
                                 btManifoldResult*) override {
    return 1.0;  // no continuous collision detection in the twin
  }

  void getAllContactManifolds(btManifoldArray& manifolds) override {
    for (auto& s : sub_)
      if (s) s->getAllContactManifolds(manifolds);
    for (auto& slots : slots_)
      for (btPersistentManifold* m : slots)
        if (m) manifolds.push_back(m);
  }

 private:
  static size_t ringCount(const FeatureSide& s) {
    size_t n = 0;
    for (const auto& f : s.features) n += f.rings().size();
    return n;
  }

  void runCompound(int k, const btCollisionObjectWrapper* wa, const btCollisionShape* shape_a,
                   const btCollisionObjectWrapper* wb, const btCollisionShape* shape_b, bool a_first,
                   const btDispatcherInfo& info) {
    if (!shape_a || !shape_b) return;
    btCollisionObjectWrapper sa(nullptr, shape_a, wa->getCollisionObject(), wa->getWorldTransform(), -1, -1);
    btCollisionObjectWrapper sb(nullptr, shape_b, wb->getCollisionObject(), wb->getWorldTransform(), -1, -1);
    const btCollisionObjectWrapper* w0 = a_first ? &sa : &sb;
    const btCollisionObjectWrapper* w1 = a_first ? &sb : &sa;
    if (!sub_[k]) sub_[k] = m_dispatcher->findAlgorithm(w0, w1, nullptr, BT_CONTACT_POINT_ALGORITHMS);
    btManifoldResult result(w0, w1);
    sub_[k]->processCollision(w0, w1, info, &result);
  }

  // Points of `samples`' feature edges against the material of `solids`' features. The manifold
  // of each (ring, feature) is remade from this step's points, each keeping the impulses of the
  // point it continues (Bullet's own persistence rule: the same spot on the sampled body), so the
  // solver warm-starts as it does for Bullet's algorithms, and no point outlives its contact.
  void sampleEdges(const FeatureSide& samples, const core::Pose& T_world_s, const FeatureSide& solids,
                   const core::Pose& T_world_f, bool solids_first, std::vector<btPersistentManifold*>& slots,
                   btManifoldResult* out) {
    const core::Pose T_f_s = T_world_f.inverse() * T_world_s;
    size_t ring_index = 0;
    for (const auto& sf : samples.features) {
      for (const auto& ring : sf.rings()) {
        const Eigen::Vector3d centre_f = T_f_s * ring.centre;
        for (size_t k = 0; k < solids.features.size(); ++k) {
          const FeatureSolid& solid = solids.features[k];
          btPersistentManifold*& m = slots[ring_index * solids.features.size() + k];
          if (solid.isPeg() == sf.isPeg() || !reaches(solid, ring, centre_f)) {
            if (m) m->clearManifold();
            continue;
          }
          if (!m) m = m_dispatcher->getNewManifold(out->getBody0Internal(), out->getBody1Internal());
          remake(m, sf, solid, solids.holes, ring, T_f_s, T_world_f, solids_first, out);
        }
        ++ring_index;
      }
    }
  }

  static bool reaches(const FeatureSolid& solid, const FeatureSolid::Ring& ring, const Eigen::Vector3d& centre_body) {
    const Eigen::AlignedBox3d& box = solid.box();
    if ((box.min() - centre_body).maxCoeff() > ring.radius || (centre_body - box.max()).maxCoeff() > ring.radius)
      return false;
    return solid.lowerBound(solid.T_feature_body() * centre_body) - ring.radius <= kBoxPad;
  }

  void remake(btPersistentManifold* m, const FeatureSolid& sf, const FeatureSolid& solid,
              const std::vector<FeatureSolid>& cavities, const FeatureSolid::Ring& ring, const core::Pose& T_f_s,
              const core::Pose& T_world_f, bool solid_first, btManifoldResult* out) {
    const int old_count = m->getNumContacts();
    std::array<btManifoldPoint, 4> old;
    for (int i = 0; i < old_count; ++i) old[static_cast<size_t>(i)] = m->getContactPoint(i);
    m->clearManifold();
    out->setPersistentManifold(m);
    const double threshold = m->getContactBreakingThreshold();
    const core::Pose T_feature_s = solid.T_feature_body() * T_f_s;
    const core::Pose T_world_feature = T_world_f * solid.T_body_feature();
    touching_.clear();
    candidates(sf, solid, ring, T_feature_s, threshold);
    for (const size_t i : eval_) {
      if (!ring.live[i]) continue;
      Eigen::Vector3d n_feature;
      const Eigen::Vector3d q = T_feature_s * ring.points[i];
      double phi = solid.signedDistance(q, n_feature, threshold);
      if (!(phi < threshold)) continue;
      Eigen::Vector3d n_world = T_world_feature.linear() * n_feature;
      if (!solid.isPeg()) {
        // The wall's material stops where another cavity of the part opens from this one.
        const Eigen::Vector3d p_body = T_f_s * ring.points[i];
        for (const auto& g : cavities) {
          if (g.name() == solid.name() || !g.box().contains(p_body)) continue;
          Eigen::Vector3d n_g;
          const double phi_g = g.cavitySide(g.T_feature_body() * p_body, n_g);
          if (phi_g > phi) {
            phi = phi_g;
            n_world = T_world_f.linear() * (g.T_body_feature().linear() * n_g);
          }
        }
        if (!(phi < threshold)) continue;
      }
      touching_.push_back({i, phi, T_world_feature * q, n_world});
    }
    for (const Touch* t : loadBearing(ring.points.size())) {
      // Bullet's convention: the normal on body 1 points towards body 0, the point lies on body 1.
      if (solid_first) {
        out->addContactPoint(toBt(Eigen::Vector3d(-t->n_world)), toBt(t->p_world), t->phi);
      } else {
        out->addContactPoint(toBt(t->n_world), toBt(Eigen::Vector3d(t->p_world - t->phi * t->n_world)), t->phi);
      }
    }
    // A patch's load-bearing sample moves by a spacing or two as the contact slides: the point
    // continues the nearest old one of the patch (same side of the ring, same normal).
    const double match2 = 4.0 * kSampleSpacing * kSampleSpacing;
    for (int i = 0; i < m->getNumContacts(); ++i) {
      btManifoldPoint& pt = m->getContactPoint(i);
      int best = -1;
      double best2 = match2;
      for (int j = 0; j < old_count; ++j) {
        const btManifoldPoint& o = old[static_cast<size_t>(j)];
        const btVector3 moved = solid_first ? o.m_localPointB - pt.m_localPointB : o.m_localPointA - pt.m_localPointA;
        if (moved.length2() < best2 && o.m_normalWorldOnB.dot(pt.m_normalWorldOnB) > 0.9) {
          best2 = moved.length2();
          best = j;
        }
      }
      if (best < 0) continue;
      const btManifoldPoint& o = old[static_cast<size_t>(best)];
      pt.m_appliedImpulse = o.m_appliedImpulse;
      pt.m_appliedImpulseLateral1 = o.m_appliedImpulseLateral1;
      pt.m_appliedImpulseLateral2 = o.m_appliedImpulseLateral2;
      pt.m_lifeTime = o.m_lifeTime + 1;
    }
  }

  // The ring points that can come within `threshold` of the solid, into eval_ (in ring order).
  // A round ring against a round feature: only an arc about the direction of the ring's offset (a
  // hole's wall) or opposite it (a peg's side) can, from the ring's offset and tilt. A polygon
  // ring wholly below the hole's chamfer: its material's distance is concave along each edge, so
  // the corners find the deepest points. Otherwise every point.
  void candidates(const FeatureSolid& sf, const FeatureSolid& solid, const FeatureSolid::Ring& ring,
                  const core::Pose& T_feature_s, double threshold) {
    eval_.clear();
    const size_t n = ring.points.size();
    const Eigen::Vector3d c = T_feature_s * ring.centre;
    if (ring.circle_radius > 0.0 && solid.profile().isCircle()) {
      const Eigen::Matrix3d R = T_feature_s.linear() * sf.T_body_feature().linear();
      const Eigen::Vector2d u = R.col(0).head<2>(), v = R.col(1).head<2>(), cxy = c.head<2>();
      const double r = ring.circle_radius, a = cxy.dot(u), b = cxy.dot(v);
      const double rho = std::hypot(a, b), c2 = cxy.squaredNorm();
      // The ring's point at angle t lies at |xy|^2 = c2 + r^2 |u cos t + v sin t|^2 + 2 r rho cos(t - alpha).
      double centre = std::atan2(b, a), half = kPi;
      if (!solid.isPeg()) {  // a hole's material starts at its radius
        const double need = solid.profile().radius() - threshold;
        const double kappa =
            rho > 1e-15 ? (need * need - c2 - r * r) / (2.0 * r * rho) : (c2 + r * r >= need * need ? -2.0 : 2.0);
        if (kappa > 1.0) return;
        half = kappa <= -1.0 ? kPi : std::acos(kappa);
      } else {  // a peg's ends at its radius; |u cos t + v sin t| ≥ the smallest singular value
        const double uu = u.squaredNorm(), vv = v.squaredNorm(), uv = u.dot(v);
        const double tr = uu + vv, det = uu * vv - uv * uv;
        const double smin2 = std::max(0.0, 0.5 * (tr - std::sqrt(std::max(0.0, tr * tr - 4.0 * det))));
        const double reach = solid.profile().radius() + threshold;
        const double kappa = rho > 1e-15 ? (reach * reach - c2 - r * r * smin2) / (2.0 * r * rho)
                                         : (c2 + r * r * smin2 <= reach * reach ? 2.0 : -2.0);
        if (kappa < -1.0) return;
        centre += kPi;
        half = kappa >= 1.0 ? kPi : kPi - std::acos(kappa);
      }
      if (half < kPi) {
        const double step = 2.0 * kPi / static_cast<double>(n);
        const long first = static_cast<long>(std::ceil((centre - half) / step));
        const long last = static_cast<long>(std::floor((centre + half) / step));
        const long count = std::min<long>(last - first + 1, static_cast<long>(n));
        const long ln = static_cast<long>(n);
        for (long k = 0; k < count; ++k) eval_.push_back(static_cast<size_t>((((first + k) % ln) + ln) % ln));
        std::sort(eval_.begin(), eval_.end());
        return;
      }
    } else if (!solid.isPeg() && !ring.corners.empty() &&
               solid.axialDepth(c) - ring.radius >= solid.chamfer() + threshold) {
      eval_ = ring.corners;
      return;
    }
    for (size_t i = 0; i < n; ++i) eval_.push_back(i);
  }

  struct Touch {
    size_t index;  // in the ring
    double phi;
    Eigen::Vector3d p_world, n_world;
  };

  // The points of touching_ that carry the load. Consecutive ring points within the threshold make
  // one patch. Where the patch's surface is flat (a tip on the entry face, a rectangle's side on
  // its wall) its points share the deepest one's normal and all go to the manifold, which keeps the
  // four that span the most area; where it is curved (a round peg on its bore's wall or chamfer),
  // the normals turn from sample to sample and the patch bears at its deepest point alone. The
  // solver's work grows with the points, and the curved patch's others add nothing it needs.
  const std::vector<const Touch*>& loadBearing(size_t ring_size) {
    chosen_.clear();
    const size_t n = touching_.size();
    if (n == 0) return chosen_;
    auto patch = [&](size_t from, size_t count) {
      size_t best = from;
      for (size_t k = 1; k < count; ++k)
        if (touching_[(from + k) % n].phi < touching_[best].phi) best = (from + k) % n;
      for (size_t k = 0; k < count; ++k) {
        const Touch& t = touching_[(from + k) % n];
        if (&t == &touching_[best] || t.n_world.dot(touching_[best].n_world) > kFlatCos) chosen_.push_back(&t);
      }
    };
    if (n == ring_size) {
      patch(0, n);
      return chosen_;
    }
    // Patches start after a gap in the ring's indices (the ring is closed).
    for (size_t k = 0; k < n; ++k) {
      const size_t prev = touching_[(k + n - 1) % n].index;
      if ((prev + 1) % ring_size == touching_[k].index) continue;
      size_t count = 1;
      while (count < n && (touching_[(k + count - 1) % n].index + 1) % ring_size == touching_[(k + count) % n].index)
        ++count;
      patch(k, count);
    }
    return chosen_;
  }

  static constexpr double kFlatCos = 0.9962;  // cos 5°: normals this close are one flat surface

  const FeaturePairModel& model_;
  std::vector<size_t> eval_;     // this ring's points to evaluate
  std::vector<Touch> touching_;  // this ring's points within the threshold
  std::vector<const Touch*> chosen_;
  std::array<btCollisionAlgorithm*, 2> sub_{nullptr, nullptr};
  std::array<std::vector<btPersistentManifold*>, 2> slots_;  // A's rings × B's features; B's × A's
};

}  // namespace

btCollisionAlgorithm* createFeatureContactAlgorithm(const btCollisionAlgorithmConstructionInfo& ci,
                                                    const btCollisionObjectWrapper* body0,
                                                    const btCollisionObjectWrapper* body1,
                                                    const FeaturePairModel& model) {
  // Outside the dispatcher's pool, whose cells are sized for Bullet's own algorithms; the
  // dispatcher frees memory outside its pool with btAlignedFree.
  void* mem = btAlignedAlloc(sizeof(FeatureContactAlgorithm), 16);
  return new (mem) FeatureContactAlgorithm(ci, body0, body1, model);
}

}  // namespace twinsert::twin::detail
