#include "twinsert/planning/collision_world.hpp"

#include <BulletCollision/CollisionShapes/btBoxShape.h>
#include <BulletCollision/CollisionShapes/btConvexHullShape.h>
#include <BulletCollision/CollisionShapes/btCylinderShape.h>
#include <BulletCollision/CollisionShapes/btSphereShape.h>
#include <BulletCollision/NarrowPhaseCollision/btGjkEpaPenetrationDepthSolver.h>
#include <BulletCollision/NarrowPhaseCollision/btGjkPairDetector.h>
#include <BulletCollision/NarrowPhaseCollision/btPointCollector.h>
#include <BulletCollision/NarrowPhaseCollision/btVoronoiSimplexSolver.h>
#include <LinearMath/btConvexHullComputer.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <stdexcept>
#include <utility>

namespace twinsert::planning {

namespace {

using core::Pose;

constexpr double kMaxMargin = 2e-4;

Eigen::Vector3d toEigen(const btVector3& v) { return Eigen::Vector3d(v.x(), v.y(), v.z()); }

// ---------------------------------------------------------------------------------------------
// Shapes

// One convex piece as Bullet sees it, with a bounding box in the piece frame for the cheap
// rejection tests. Immutable once built, so clones of a world share it.
struct ConvexPiece {
  std::unique_ptr<btConvexShape> shape;
  double margin = 0.0;                                   // shape->getMargin(), kept to avoid a virtual call
  Eigen::Vector3d box_center = Eigen::Vector3d::Zero();  // bounds of the true (outer) shape
  Eigen::Vector3d box_half = Eigen::Vector3d::Zero();
  double box_radius = 0.0;  // |box_half|: the bounding sphere about box_center
};

// The polygon faces of the convex hull of points (from Bullet's hull computer) as outward unit
// normals n and offsets d from the point c (n . (x - c) = d). False for flat or degenerate sets.
bool hullFaces(const std::vector<Eigen::Vector3d>& points, Eigen::Vector3d& c, std::vector<Eigen::Vector3d>& normals,
               std::vector<double>& offsets) {
  btConvexHullComputer hull;
  hull.compute(points.front().data(), static_cast<int>(sizeof(Eigen::Vector3d)), static_cast<int>(points.size()), 0.0,
               0.0);
  if (hull.vertices.size() < 4 || hull.faces.size() < 4) return false;
  c.setZero();
  for (int i = 0; i < hull.vertices.size(); ++i) c += toEigen(hull.vertices[i]);
  c /= hull.vertices.size();
  normals.clear();
  offsets.clear();
  for (int f = 0; f < hull.faces.size(); ++f) {
    // Area-weighted normal of the face's triangle fan: robust for nearly collinear neighbours.
    const btConvexHullComputer::Edge* start = &hull.edges[hull.faces[f]];
    const btConvexHullComputer::Edge* e = start;
    Eigen::Vector3d n = Eigen::Vector3d::Zero();
    const Eigen::Vector3d v0 = toEigen(hull.vertices[start->getSourceVertex()]);
    do {
      const Eigen::Vector3d a = toEigen(hull.vertices[e->getSourceVertex()]);
      const Eigen::Vector3d b = toEigen(hull.vertices[e->getTargetVertex()]);
      n += (a - v0).cross(b - v0);
      e = e->getNextEdgeOfFace();
    } while (e != start);
    if (n.norm() < 1e-300) return false;
    n.normalize();
    double d = n.dot(v0 - c);
    if (d < 0.0) {
      n = -n;
      d = -d;
    }
    if (!(d > 0.0)) return false;
    normals.push_back(n);
    offsets.push_back(d);
  }
  return true;
}

// The hull of points with every face moved inwards by margin: the intersection of the shifted
// half-spaces, found as the polar dual of the hull of the dual points n / (d - margin), whose
// faces map back to the vertices. Bullet's own shrink (btConvexHullComputer's shrink argument) is
// off by a few percent of the margin, too much for micrometre distances. False when a face lies
// closer than 4 margins to the centre (a thin piece) or the hull is degenerate.
bool shrinkHull(const std::vector<Eigen::Vector3d>& points, double margin, std::vector<btVector3>& shrunk) {
  Eigen::Vector3d c;
  std::vector<Eigen::Vector3d> normals;
  std::vector<double> offsets;
  if (!hullFaces(points, c, normals, offsets)) return false;
  std::vector<Eigen::Vector3d> dual(normals.size());
  for (size_t f = 0; f < normals.size(); ++f) {
    if (offsets[f] < 4.0 * margin) return false;
    dual[f] = normals[f] / (offsets[f] - margin);
  }
  Eigen::Vector3d dual_c;
  std::vector<Eigen::Vector3d> dual_normals;
  std::vector<double> dual_offsets;
  // The origin (c) is inside the dual hull, so its faces have positive offsets from the origin:
  // shift them back by the dual centroid.
  if (!hullFaces(dual, dual_c, dual_normals, dual_offsets)) return false;
  shrunk.clear();
  for (size_t f = 0; f < dual_normals.size(); ++f) {
    const double e = dual_offsets[f] + dual_normals[f].dot(dual_c);  // offset from the origin
    if (!(e > 0.0)) return false;
    const Eigen::Vector3d x = c + dual_normals[f] / e;
    shrunk.emplace_back(x.x(), x.y(), x.z());
  }
  return shrunk.size() >= 4;
}

std::shared_ptr<const ConvexPiece> makeHullPiece(const std::vector<Eigen::Vector3d>& points, double margin,
                                                 const std::string& what) {
  if (points.size() < 4) throw std::invalid_argument(what + ": a convex hull needs at least 4 points");
  auto piece = std::make_shared<ConvexPiece>();
  Eigen::Vector3d lo = points.front(), hi = points.front();
  for (const auto& p : points) {
    if (!p.allFinite()) throw std::invalid_argument(what + ": hull point is not finite");
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  // Bullet adds a hull's margin outside it: shrink the hull by the margin first so that the shape
  // Bullet sees is the given one (with edges rounded by the margin).
  //
  // The margin is set before any point goes in: btConvexHullShape caches its local AABB (margin
  // included) when points are added, and setMargin() afterwards leaves that cache at Bullet's
  // default 4 cm margin. This world bounds pieces with its own boxes and never asks Bullet for an
  // AABB, so the stale cache cost nothing here, but a shape handed to Bullet's broadphase (as the
  // twin does) would carry it.
  std::vector<btVector3> shrunk;
  auto shape = std::make_unique<btConvexHullShape>();
  shape->setMargin(margin);
  if (shrinkHull(points, margin, shrunk)) {
    for (const btVector3& p : shrunk) shape->addPoint(p, false);
  } else {
    // Thin or flat pieces keep their points; the margin then thickens them slightly, which errs
    // on the side of reporting a collision.
    for (const auto& p : points) shape->addPoint(btVector3(p.x(), p.y(), p.z()), false);
    lo.array() -= margin;
    hi.array() += margin;
  }
  shape->recalcLocalAabb();
  piece->margin = shape->getMargin();
  piece->shape = std::move(shape);
  piece->box_center = 0.5 * (lo + hi);
  piece->box_half = 0.5 * (hi - lo);
  piece->box_radius = piece->box_half.norm();
  return piece;
}

std::shared_ptr<const ConvexPiece> makePiece(const core::CollisionGeometry& g, double margin, const std::string& what) {
  auto piece = std::make_shared<ConvexPiece>();
  switch (g.type) {
    case core::GeometryType::Box: {
      if (!(g.box_size.array() > 0.0).all() || !g.box_size.allFinite())
        throw std::invalid_argument(what + ": box size must be positive");
      const Eigen::Vector3d h = 0.5 * g.box_size;
      auto box = std::make_unique<btBoxShape>(btVector3(h.x(), h.y(), h.z()));
      // The box keeps its margin inside; on tiny boxes a quarter of the smallest half extent
      // leaves it a core.
      box->setMargin(std::min(margin, 0.25 * h.minCoeff()));
      piece->shape = std::move(box);
      piece->box_half = h;
      break;
    }
    case core::GeometryType::Cylinder: {
      if (!(g.radius > 0.0) || !(g.length > 0.0) || !std::isfinite(g.radius) || !std::isfinite(g.length))
        throw std::invalid_argument(what + ": cylinder radius and length must be positive");
      const double hz = 0.5 * g.length;
      auto cylinder = std::make_unique<btCylinderShapeZ>(btVector3(g.radius, g.radius, hz));
      cylinder->setMargin(std::min(margin, 0.25 * std::min(g.radius, hz)));
      piece->shape = std::move(cylinder);
      piece->box_half = Eigen::Vector3d(g.radius, g.radius, hz);
      break;
    }
    case core::GeometryType::Sphere: {
      if (!(g.radius > 0.0) || !std::isfinite(g.radius))
        throw std::invalid_argument(what + ": sphere radius must be positive");
      // A Bullet sphere is a point with the radius as its margin: exact, nothing to set.
      piece->shape = std::make_unique<btSphereShape>(g.radius);
      piece->box_half = Eigen::Vector3d::Constant(g.radius);
      break;
    }
    case core::GeometryType::ConvexHull:
      return makeHullPiece(g.hull_points, margin, what);
    case core::GeometryType::Mesh:
      if (!g.mesh) throw std::invalid_argument(what + ": mesh geometry without a loaded mesh");
      return makeHullPiece(g.mesh->vertices, margin, what);
  }
  piece->margin = piece->shape->getMargin();
  piece->box_radius = piece->box_half.norm();
  return piece;
}

// ---------------------------------------------------------------------------------------------
// Bounding volumes

// An oriented box with its bounding sphere, in the world.
struct WorldBox {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  Eigen::Vector3d half = Eigen::Vector3d::Zero();
  double radius = 0.0;
};

void placeBox(const Pose& T_world_frame, const Eigen::Vector3d& center_frame, const Eigen::Vector3d& half,
              double radius, WorldBox& out) {
  out.R = T_world_frame.linear();
  out.center = T_world_frame * center_frame;
  out.half = half;
  out.radius = radius;
}

// True when the boxes are provably more than pad apart. The bounding spheres go first (cheapest);
// then the separating-axis test on the six face normals, which bounds the distance from below;
// with cross_axes also the nine edge-edge axes, which only prove separation (pad must be 0).
bool boxesApart(const WorldBox& a, const WorldBox& b, double pad, bool cross_axes) {
  const Eigen::Vector3d d = b.center - a.center;
  const double rr = a.radius + b.radius + pad;
  if (d.squaredNorm() > rr * rr) return true;
  const Eigen::Matrix3d R = a.R.transpose() * b.R;  // b's axes in a's frame
  const Eigen::Vector3d t = a.R.transpose() * d;
  // The epsilon keeps near-parallel edges from producing a false separating axis.
  const Eigen::Matrix3d absR = R.cwiseAbs().array() + 1e-12;
  for (int i = 0; i < 3; ++i) {
    if (std::abs(t[i]) > a.half[i] + b.half.dot(absR.row(i)) + pad) return true;
  }
  for (int j = 0; j < 3; ++j) {
    if (std::abs(t.dot(R.col(j))) > a.half.dot(absR.col(j)) + b.half[j] + pad) return true;
  }
  if (!cross_axes) return false;
  for (int i = 0; i < 3; ++i) {
    const int i1 = (i + 1) % 3, i2 = (i + 2) % 3;
    for (int j = 0; j < 3; ++j) {
      const int j1 = (j + 1) % 3, j2 = (j + 2) % 3;
      const double ra = a.half[i1] * absR(i2, j) + a.half[i2] * absR(i1, j);
      const double rb = b.half[j1] * absR(i, j2) + b.half[j2] * absR(i, j1);
      if (std::abs(t[i2] * R(i1, j) - t[i1] * R(i2, j)) > ra + rb) return true;
    }
  }
  return false;
}

btTransform toBullet(const Pose& T) {
  const Eigen::Matrix3d& R = T.linear();
  const Eigen::Vector3d& p = T.translation();
  return btTransform(btMatrix3x3(R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2), R(2, 0), R(2, 1), R(2, 2)),
                     btVector3(p.x(), p.y(), p.z()));
}

// ---------------------------------------------------------------------------------------------
// Objects

enum class ObjectKind { ArmLink, Fixture, Table, Part };

struct PieceInstance {
  std::shared_ptr<const ConvexPiece> piece;
  Pose T_object_piece = Pose::Identity();
  // Cached at the object's current pose.
  btTransform T_world_piece = btTransform::getIdentity();
  WorldBox box;
};

struct Object {
  std::string name;
  ObjectKind kind = ObjectKind::Fixture;
  int arm = -1;        // arm links: their arm; parts: the arm holding them, -1 when free
  int link = -1;       // arm links: index in the arm's model
  bool moves = false;  // pose follows arm joints (moving arm links, attached parts)
  std::vector<PieceInstance> pieces;
  Eigen::Vector3d box_center = Eigen::Vector3d::Zero();  // bounds of all pieces, object frame
  Eigen::Vector3d box_half = Eigen::Vector3d::Zero();
  double box_radius = 0.0;
  Pose T_world_object = Pose::Identity();
  WorldBox box;
  Pose T_tcp_part = Pose::Identity();  // attached parts
};

// Moves with `arm` (index): one of its moving links, or a part it holds.
bool movesWithArm(const Object& o, int arm) { return o.moves && o.arm == arm; }

void computeObjectBounds(Object& o) {
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  for (const auto& p : o.pieces) {
    for (int corner = 0; corner < 8; ++corner) {
      const Eigen::Vector3d s((corner & 1) ? 1.0 : -1.0, (corner & 2) ? 1.0 : -1.0, (corner & 4) ? 1.0 : -1.0);
      const Eigen::Vector3d c = p.T_object_piece * (p.piece->box_center + s.cwiseProduct(p.piece->box_half));
      lo = lo.cwiseMin(c);
      hi = hi.cwiseMax(c);
    }
  }
  o.box_center = 0.5 * (lo + hi);
  o.box_half = 0.5 * (hi - lo);
  o.box_radius = o.box_half.norm();
}

void placeObject(Object& o, const Pose& T_world_object) {
  o.T_world_object = T_world_object;
  placeBox(T_world_object, o.box_center, o.box_half, o.box_radius, o.box);
  for (auto& p : o.pieces) {
    const Pose T_world_piece = T_world_object * p.T_object_piece;
    p.T_world_piece = toBullet(T_world_piece);
    placeBox(T_world_piece, p.piece->box_center, p.piece->box_half, p.piece->box_radius, p.box);
  }
}

// ---------------------------------------------------------------------------------------------
// Arms

// Forward kinematics of one link from its parent, precomputed from the model so that a query
// needs neither name look-ups nor allocation.
struct FkStep {
  int parent = -1;
  Pose T_parent_joint = Pose::Identity();
  core::JointType type = core::JointType::Fixed;
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  int source = -1;  // actuated index driving the joint (its own or the mimicked one), -1 if fixed
  double multiplier = 1.0;
  double offset = 0.0;
};

// What one arm's model tells about its links; immutable, shared by clones.
struct ArmModel {
  std::shared_ptr<const core::RobotModel> model;
  std::vector<FkStep> fk;  // indexed like model->links()
  std::array<int, 6> arm_actuated{};
  int finger_actuated = -1;
  double finger_lower = 0.0, finger_upper = 0.0;
  int tcp_link = -1;
  std::vector<char> link_moves;    // some moving joint lies between the root and the link
  std::vector<char> gripper_link;  // the palm (parent of the finger joint) and links below it
  std::vector<char> allowed;       // link x link, default ACM within the arm
  int link_count = 0;
  int base_link = -1;
  Pose T_root_base = Pose::Identity();
};

struct ArmState {
  std::string name;
  std::shared_ptr<const ArmModel> m;
  Pose T_world_root = Pose::Identity();
  std::vector<double> q_model;  // actuated vector
  std::vector<Pose> T_world_link;
  std::vector<int> link_objects;  // object indices of this arm's links
  bool dirty = true;
};

std::shared_ptr<const ArmModel> buildArmModel(const core::ArmDescription& arm) {
  auto am = std::make_shared<ArmModel>();
  const core::RobotModel& model = *arm.model;
  am->model = arm.model;
  const auto& links = model.links();
  const auto& joints = model.joints();
  const int n = static_cast<int>(links.size());
  am->link_count = n;
  const std::string what = "CollisionWorld: arm '" + arm.name + "'";

  auto actuatedOf = [&](const std::string& joint_name) {
    const int j = model.jointIndex(joint_name);
    if (j < 0 || joints[j].actuated_index < 0)
      throw std::invalid_argument(what + ": no actuated joint '" + joint_name + "' in its model");
    return joints[j].actuated_index;
  };
  if (arm.arm_joints.size() != 6)
    throw std::invalid_argument(what + ": needs 6 arm joints, has " + std::to_string(arm.arm_joints.size()));
  for (int i = 0; i < 6; ++i) am->arm_actuated[i] = actuatedOf(arm.arm_joints[i]);
  am->finger_actuated = actuatedOf(arm.finger_joint);
  const int finger_joint = model.jointIndex(arm.finger_joint);
  am->finger_lower = joints[finger_joint].lower;
  am->finger_upper = joints[finger_joint].upper;
  am->tcp_link = model.linkIndex(arm.tcp_link);
  am->base_link = model.linkIndex(arm.base_link);
  if (am->tcp_link < 0) throw std::invalid_argument(what + ": no TCP link '" + arm.tcp_link + "'");
  if (am->base_link < 0) throw std::invalid_argument(what + ": no base link '" + arm.base_link + "'");

  // A joint belongs to the gripper when it is the finger joint or mimics it.
  std::vector<char> gripper_joint(joints.size(), 0);
  am->fk.resize(n);
  for (int i = 1; i < n; ++i) {
    const core::Joint& j = joints[links[i].parent_joint];
    FkStep& s = am->fk[i];
    s.parent = j.parent_link;
    s.T_parent_joint = j.T_parent_joint;
    s.type = j.type;
    s.axis = j.axis;
    if (j.type != core::JointType::Fixed) {
      if (j.mimic) {
        const core::Joint& target = joints[model.jointIndex(j.mimic->joint)];
        s.source = target.actuated_index;
        s.multiplier = j.mimic->multiplier;
        s.offset = j.mimic->offset;
        gripper_joint[links[i].parent_joint] = target.name == arm.finger_joint;
      } else {
        s.source = j.actuated_index;
        gripper_joint[links[i].parent_joint] = j.name == arm.finger_joint;
      }
    }
  }

  am->link_moves.assign(n, 0);
  for (int i = 1; i < n; ++i) {
    const int j = links[i].parent_joint;
    am->link_moves[i] = am->link_moves[am->fk[i].parent] || joints[j].type != core::JointType::Fixed;
  }
  const int palm = joints[finger_joint].parent_link;
  am->gripper_link.assign(n, 0);
  for (int i = 0; i < n; ++i) am->gripper_link[i] = i == palm || (i > 0 && am->gripper_link[am->fk[i].parent]);

  // Default ACM within the arm from the tree path between two links: allowed when it holds at most
  // one moving joint, or when every moving joint on it belongs to the gripper.
  std::vector<int> depth(n, 0);
  for (int i = 1; i < n; ++i) depth[i] = depth[am->fk[i].parent] + 1;
  am->allowed.assign(static_cast<size_t>(n) * n, 0);
  for (int a = 0; a < n; ++a) {
    for (int b = a + 1; b < n; ++b) {
      int moving = 0, moving_arm = 0;
      int x = a, y = b;
      auto climb = [&](int& link) {
        const int j = links[link].parent_joint;
        if (joints[j].type != core::JointType::Fixed) {
          ++moving;
          if (!gripper_joint[j]) ++moving_arm;
        }
        link = am->fk[link].parent;
      };
      while (x != y) {
        if (depth[x] >= depth[y]) {
          climb(x);
        } else {
          climb(y);
        }
      }
      const char allowed = moving <= 1 || moving_arm == 0;
      am->allowed[static_cast<size_t>(a) * n + b] = allowed;
      am->allowed[static_cast<size_t>(b) * n + a] = allowed;
    }
  }

  std::vector<Pose> T_root_link;
  model.linkPoses(Eigen::VectorXd::Zero(model.actuatedCount()), T_root_link);
  if (am->link_moves[am->base_link])
    throw std::invalid_argument(what + ": base link '" + arm.base_link + "' moves with a joint");
  am->T_root_base = T_root_link[am->base_link];
  return am;
}

void forwardKinematics(ArmState& arm) {
  const auto& fk = arm.m->fk;
  arm.T_world_link[0] = arm.T_world_root;
  for (size_t i = 1; i < fk.size(); ++i) {
    const FkStep& s = fk[i];
    Pose& T = arm.T_world_link[i];
    T = arm.T_world_link[s.parent] * s.T_parent_joint;
    if (s.source < 0) continue;
    const double value = s.multiplier * arm.q_model[s.source] + s.offset;
    if (s.type == core::JointType::Revolute) {
      T.linear() = T.linear() * Eigen::AngleAxisd(value, s.axis).toRotationMatrix();
    } else {
      T.translation() += T.linear() * (s.axis * value);
    }
  }
}

std::pair<std::string, std::string> orderedNames(std::string_view a, std::string_view b) {
  if (b < a) std::swap(a, b);
  return {std::string(a), std::string(b)};
}

// Stands in for EPA in yes/no queries: btGjkPairDetector calls the penetration solver only when
// the shapes' cores touch or intersect, which already means the shapes overlap; the depth that
// EPA would compute at some cost is not needed.
struct OverlapProbe : public btConvexPenetrationDepthSolver {
  bool called = false;
  bool calcPenDepth(btSimplexSolverInterface&, const btConvexShape*, const btConvexShape*, const btTransform&,
                    const btTransform&, btVector3&, btVector3&, btVector3&, btIDebugDraw*) override {
    called = true;
    return false;
  }
};

struct CandidatePair {
  int a;
  int b;
};

}  // namespace

// -----------------------------------------------------------------------------------------------

struct CollisionWorld::Impl {
  double margin = 1e-4;
  std::vector<ArmState> arms;
  int left = -1, right = -1;
  std::vector<Object> objects;
  std::map<std::pair<std::string, std::string>, bool> rules;  // user overrides: true = allowed

  std::vector<CandidatePair> candidates;
  bool candidates_dirty = true;
  size_t last_hit = 0;  // the pair that collided last is tried first: successive states are alike

  // GJK scratch; the reason a world serves one thread at a time.
  btVoronoiSimplexSolver simplex;
  btGjkEpaPenetrationDepthSolver epa;
  OverlapProbe overlap_probe;

  Impl() = default;
  // Copies everything but the GJK scratch (a fresh one per world); list new members here.
  Impl(const Impl& other)
      : margin(other.margin),
        arms(other.arms),
        left(other.left),
        right(other.right),
        objects(other.objects),
        rules(other.rules),
        candidates(other.candidates),
        candidates_dirty(other.candidates_dirty),
        last_hit(other.last_hit) {}

  // ---- look-ups

  int armIndex(std::string_view name) const {
    for (size_t i = 0; i < arms.size(); ++i)
      if (arms[i].name == name) return static_cast<int>(i);
    std::string known;
    for (const auto& a : arms) known += (known.empty() ? "" : ", ") + a.name;
    throw std::invalid_argument("CollisionWorld: unknown arm '" + std::string(name) + "' (arms: " + known + ")");
  }

  int findObject(std::string_view name) const {
    for (size_t i = 0; i < objects.size(); ++i)
      if (objects[i].name == name) return static_cast<int>(i);
    return -1;
  }

  int objectIndex(std::string_view name) const {
    const int i = findObject(name);
    if (i < 0) throw std::invalid_argument("CollisionWorld: unknown object '" + std::string(name) + "'");
    return i;
  }

  int partIndex(std::string_view name) const {
    const int i = findObject(name);
    if (i < 0 || objects[i].kind != ObjectKind::Part)
      throw std::invalid_argument("CollisionWorld: unknown part '" + std::string(name) + "'");
    return i;
  }

  // ---- state

  void setArmModelVector(ArmState& arm, const double* q6, const double* finger) {
    for (int i = 0; i < 6; ++i) {
      if (!std::isfinite(q6[i]))
        throw std::invalid_argument("CollisionWorld: arm '" + arm.name + "' joint " + std::to_string(i) +
                                    " is not finite");
    }
    if (finger) setFinger(arm, *finger);
    for (int i = 0; i < 6; ++i) arm.q_model[arm.m->arm_actuated[i]] = q6[i];
    arm.dirty = true;
  }

  void setFinger(ArmState& arm, double value) {
    constexpr double kTolerance = 1e-9;
    if (!(value >= arm.m->finger_lower - kTolerance && value <= arm.m->finger_upper + kTolerance))
      throw std::invalid_argument("CollisionWorld: arm '" + arm.name + "' finger value " + std::to_string(value) +
                                  " m is outside [" + std::to_string(arm.m->finger_lower) + ", " +
                                  std::to_string(arm.m->finger_upper) + "]");
    arm.q_model[arm.m->finger_actuated] = std::clamp(value, arm.m->finger_lower, arm.m->finger_upper);
    arm.dirty = true;
  }

  void updatePoses() {
    for (size_t a = 0; a < arms.size(); ++a) {
      ArmState& arm = arms[a];
      if (!arm.dirty) continue;
      forwardKinematics(arm);
      for (int o : arm.link_objects) placeObject(objects[o], arm.T_world_link[objects[o].link]);
      const Pose& T_world_tcp = arm.T_world_link[arm.m->tcp_link];
      for (auto& o : objects) {
        if (o.kind == ObjectKind::Part && o.arm == static_cast<int>(a)) placeObject(o, T_world_tcp * o.T_tcp_part);
      }
      arm.dirty = false;
    }
  }

  // ---- rules

  bool defaultAllowed(int ia, int ib) const {
    const Object& a = objects[ia];
    const Object& b = objects[ib];
    if (a.kind == ObjectKind::ArmLink && b.kind == ObjectKind::ArmLink && a.arm == b.arm) {
      const ArmModel& m = *arms[a.arm].m;
      return m.allowed[static_cast<size_t>(a.link) * m.link_count + b.link] != 0;
    }
    auto baseWithFixture = [&](const Object& link, const Object& other) {
      return link.kind == ObjectKind::ArmLink && other.kind == ObjectKind::Fixture &&
             link.link == arms[link.arm].m->base_link;
    };
    if (baseWithFixture(a, b) || baseWithFixture(b, a)) return true;
    auto heldByGripper = [&](const Object& part, const Object& link) {
      return part.kind == ObjectKind::Part && part.arm >= 0 && link.kind == ObjectKind::ArmLink &&
             link.arm == part.arm && arms[link.arm].m->gripper_link[link.link] != 0;
    };
    return heldByGripper(a, b) || heldByGripper(b, a);
  }

  bool allowed(int a, int b) const {
    if (!rules.empty()) {
      auto it = rules.find(orderedNames(objects[a].name, objects[b].name));
      if (it != rules.end()) return it->second;
    }
    return defaultAllowed(a, b);
  }

  void rebuildCandidates() {
    if (!candidates_dirty) return;
    candidates.clear();
    const int n = static_cast<int>(objects.size());
    for (int a = 0; a < n; ++a) {
      for (int b = a + 1; b < n; ++b) {
        if (!objects[a].moves && !objects[b].moves) continue;
        if (a == b || allowed(a, b)) continue;
        candidates.push_back({a, b});
      }
    }
    last_hit = 0;
    candidates_dirty = false;
  }

  void prepare() {
    rebuildCandidates();
    updatePoses();
  }

  // ---- narrowphase

  // Bullet's GJK on the shapes without their margins; the shapes (with margins) overlap when the
  // cores are closer than the two margins. GJK failing means touching cores: counted as contact.
  // Bullet's GJK pair detector with its early exit once a separating plane clears the margins;
  // when the cores touch or intersect it asks the penetration solver, and that alone answers yes.
  bool piecesOverlap(const PieceInstance& a, const PieceInstance& b, double clearance) {
    overlap_probe.called = false;
    btGjkPairDetector detector(a.piece->shape.get(), b.piece->shape.get(), &simplex, &overlap_probe);
    btGjkPairDetector::ClosestPointInput input;
    input.m_transformA = a.T_world_piece;
    input.m_transformB = b.T_world_piece;
    const double reach = a.piece->margin + b.piece->margin + clearance;
    input.m_maximumDistanceSquared = reach * reach;
    btPointCollector out;
    detector.getClosestPoints(input, out, nullptr);
    return overlap_probe.called || (out.m_hasResult && out.m_distance < clearance);
  }

  // Closer than `clearance` (0: overlapping). The edge-edge axes only prove separation at zero
  // padding, so a padded test uses the face axes alone.
  bool objectsOverlap(const Object& a, const Object& b, double clearance = 0.0) {
    // With one piece on each side the piece test below is the same test.
    const bool compound = a.pieces.size() > 1 || b.pieces.size() > 1;
    if (compound && boxesApart(a.box, b.box, clearance, false)) return false;
    for (const auto& pa : a.pieces) {
      for (const auto& pb : b.pieces) {
        if (boxesApart(pa.box, pb.box, clearance, clearance == 0.0)) continue;
        if (piecesOverlap(pa, pb, clearance)) return true;
      }
    }
    return false;
  }

  // Signed distance of two pieces if below limit; Bullet's GJK pair detector with EPA for
  // penetration, margins accounted for.
  bool pieceDistance(const PieceInstance& a, const PieceInstance& b, double limit, double& distance,
                     Eigen::Vector3d& point_a, Eigen::Vector3d& point_b) {
    btGjkPairDetector detector(a.piece->shape.get(), b.piece->shape.get(), &simplex, &epa);
    btGjkPairDetector::ClosestPointInput input;
    input.m_transformA = a.T_world_piece;
    input.m_transformB = b.T_world_piece;
    const double reach = std::max(limit, 0.0) + a.piece->margin + b.piece->margin;
    input.m_maximumDistanceSquared = reach * reach;
    btPointCollector out;
    detector.getClosestPoints(input, out, nullptr);
    if (!out.m_hasResult || !(out.m_distance < limit)) return false;
    distance = out.m_distance;
    point_b = toEigen(out.m_pointInWorld);
    point_a = toEigen(out.m_pointInWorld + out.m_normalOnBInWorld * out.m_distance);
    return true;
  }

  // Index into candidates of a colliding pair, -1 if none.
  // The first checked pair in collision, or with clearance > 0 closer than that; with arm >= 0 the
  // clearance applies to the pairs with an object that moves with that arm only, and the others
  // count at contact (they stand still while that arm moves). -1: none.
  int firstCollision(double clearance = 0.0, int arm = -1) {
    prepare();
    const size_t n = candidates.size();
    size_t i = last_hit < n ? last_hit : 0;
    for (size_t k = 0; k < n; ++k) {
      const CandidatePair& c = candidates[i];
      const double pad =
          arm < 0 || movesWithArm(objects[c.a], arm) || movesWithArm(objects[c.b], arm) ? clearance : 0.0;
      if (objectsOverlap(objects[c.a], objects[c.b], pad)) {
        last_hit = i;
        return static_cast<int>(i);
      }
      if (++i == n) i = 0;
    }
    return -1;
  }

  // The checked pair at the smallest signed distance below max_distance; with arm >= 0 only pairs
  // with an object that moves with that arm (its moving links and the parts it holds).
  DistanceResult minimumDistance(double max_distance, int arm) {
    if (!(max_distance > 0.0) || !std::isfinite(max_distance))
      throw std::invalid_argument("CollisionWorld: max_distance " + std::to_string(max_distance) +
                                  " must be positive and finite");
    prepare();
    double best = max_distance;
    int best_pair = -1;
    Eigen::Vector3d best_a, best_b;
    for (size_t i = 0; i < candidates.size(); ++i) {
      const Object& a = objects[candidates[i].a];
      const Object& b = objects[candidates[i].b];
      if (arm >= 0 && !movesWithArm(a, arm) && !movesWithArm(b, arm)) continue;
      // Negative distances (penetration) are never pruned: pad stays at least zero.
      if (boxesApart(a.box, b.box, std::max(best, 0.0), false)) continue;
      for (const auto& pa : a.pieces) {
        for (const auto& pb : b.pieces) {
          if (boxesApart(pa.box, pb.box, std::max(best, 0.0), false)) continue;
          double d;
          Eigen::Vector3d xa, xb;
          if (pieceDistance(pa, pb, best, d, xa, xb)) {
            best = d;
            best_pair = static_cast<int>(i);
            best_a = xa;
            best_b = xb;
          }
        }
      }
    }
    DistanceResult r;
    if (best_pair < 0) return r;
    const CollisionPair names = pairNames(best_pair);
    r.found = true;
    r.distance = best;
    r.object_a = names.object_a;
    r.object_b = names.object_b;
    r.point_a_world = best_a;
    r.point_b_world = best_b;
    return r;
  }

  CollisionPair pairNames(int candidate) const {
    const CandidatePair& c = candidates[candidate];
    return {objects[c.a].name, objects[c.b].name};
  }

  // Link pairs of one arm that overlap in every sampled configuration overlap by the model's
  // construction (e.g. a joint housing modelled on both links): checking them would make every
  // state a collision, so the default ACM allows them, as MoveIt's setup assistant does.
  void allowAlwaysColliding(int arm_index, const core::ArmDescription& desc) {
    constexpr int kSamples = 200;
    constexpr unsigned kSeed = 20240611;
    ArmState& arm = arms[arm_index];
    std::vector<std::pair<int, int>> pairs;
    for (size_t x = 0; x < arm.link_objects.size(); ++x) {
      for (size_t y = x + 1; y < arm.link_objects.size(); ++y) {
        const int a = arm.link_objects[x], b = arm.link_objects[y];
        if ((objects[a].moves || objects[b].moves) && !defaultAllowed(a, b)) pairs.emplace_back(a, b);
      }
    }
    std::vector<char> always(pairs.size(), 1);
    std::mt19937 rng(kSeed);
    const std::vector<double> home = arm.q_model;
    const auto& model = *desc.model;
    for (int s = 0; s < kSamples; ++s) {
      for (int i = 0; i < model.actuatedCount(); ++i) {
        const core::Joint& j = model.joints()[model.actuatedJoints()[i]];
        const double lo = std::isfinite(j.lower) ? j.lower : -M_PI, hi = std::isfinite(j.upper) ? j.upper : M_PI;
        arm.q_model[i] = std::uniform_real_distribution<double>(lo, hi)(rng);
      }
      arm.dirty = true;
      updatePoses();
      for (size_t k = 0; k < pairs.size(); ++k) {
        if (always[k] && !objectsOverlap(objects[pairs[k].first], objects[pairs[k].second])) always[k] = 0;
      }
    }
    auto m = std::make_shared<ArmModel>(*arm.m);
    for (size_t k = 0; k < pairs.size(); ++k) {
      if (!always[k]) continue;
      const int la = objects[pairs[k].first].link, lb = objects[pairs[k].second].link;
      m->allowed[static_cast<size_t>(la) * m->link_count + lb] = 1;
      m->allowed[static_cast<size_t>(lb) * m->link_count + la] = 1;
    }
    arm.m = std::move(m);
    arm.q_model = home;
    arm.dirty = true;
    updatePoses();
    candidates_dirty = true;
  }

  void addObject(Object o, const Pose& T_world_object) {
    computeObjectBounds(o);
    placeObject(o, T_world_object);
    objects.push_back(std::move(o));
    candidates_dirty = true;
  }
};

// -----------------------------------------------------------------------------------------------

CollisionWorld::CollisionWorld(const core::CellDescription& cell, const CollisionWorldOptions& options)
    : impl_(std::make_unique<Impl>()) {
  if (!(options.margin > 0.0 && options.margin <= kMaxMargin))
    throw std::invalid_argument("CollisionWorld: margin " + std::to_string(options.margin) +
                                " m must lie in (0, 2e-4]");
  Impl& w = *impl_;
  w.margin = options.margin;

  for (const auto& desc : cell.arms) {
    if (!desc.model) throw std::invalid_argument("CollisionWorld: arm '" + desc.name + "' has no robot model");
    ArmState arm;
    arm.name = desc.name;
    arm.m = buildArmModel(desc);
    arm.T_world_root = desc.T_world_base * arm.m->T_root_base.inverse();
    arm.q_model.assign(desc.model->actuatedCount(), 0.0);
    arm.T_world_link.assign(arm.m->link_count, Pose::Identity());
    const double open = arm.m->finger_upper;
    w.setArmModelVector(arm, desc.home_q.data(), &open);
    forwardKinematics(arm);
    arm.dirty = false;
    const int arm_index = static_cast<int>(w.arms.size());
    const auto& links = desc.model->links();
    for (size_t l = 0; l < links.size(); ++l) {
      if (links[l].collisions.empty()) continue;
      Object o;
      o.name = desc.name + "/" + links[l].name;
      o.kind = ObjectKind::ArmLink;
      o.arm = arm_index;
      o.link = static_cast<int>(l);
      o.moves = arm.m->link_moves[l] != 0;
      for (size_t g = 0; g < links[l].collisions.size(); ++g) {
        const auto& geom = links[l].collisions[g];
        o.pieces.push_back({makePiece(geom, w.margin, o.name + " collision " + std::to_string(g)),
                            geom.T_link_geometry,
                            btTransform::getIdentity(),
                            {}});
      }
      arm.link_objects.push_back(static_cast<int>(w.objects.size()));
      w.addObject(std::move(o), arm.T_world_link[l]);
    }
    w.arms.push_back(std::move(arm));
  }
  for (size_t i = 0; i < w.arms.size(); ++i) {
    if (w.arms[i].name == "left") w.left = static_cast<int>(i);
    if (w.arms[i].name == "right") w.right = static_cast<int>(i);
    w.allowAlwaysColliding(static_cast<int>(i), cell.arms[i]);
  }

  auto boxObject = [&](const std::string& name, ObjectKind kind, const Eigen::Vector3d& size, const Pose& T) {
    core::CollisionGeometry g;
    g.type = core::GeometryType::Box;
    g.box_size = size;
    Object o;
    o.name = name;
    o.kind = kind;
    o.pieces.push_back({makePiece(g, w.margin, name), Pose::Identity(), btTransform::getIdentity(), {}});
    w.addObject(std::move(o), T);
  };
  for (const auto& f : cell.fixtures) {
    if (w.findObject(f.name) >= 0)
      throw std::invalid_argument("CollisionWorld: duplicate object name '" + f.name + "'");
    boxObject(f.name, ObjectKind::Fixture, f.size, f.T_world_box);
  }
  // The table's box hangs below its top surface.
  Pose T_world_table = cell.table.T_world_top;
  T_world_table.translate(Eigen::Vector3d(0.0, 0.0, -0.5 * cell.table.thickness));
  boxObject("table", ObjectKind::Table, Eigen::Vector3d(cell.table.size.x(), cell.table.size.y(), cell.table.thickness),
            T_world_table);
}

CollisionWorld::CollisionWorld(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
CollisionWorld::~CollisionWorld() = default;
CollisionWorld::CollisionWorld(CollisionWorld&&) noexcept = default;
CollisionWorld& CollisionWorld::operator=(CollisionWorld&&) noexcept = default;

CollisionWorld CollisionWorld::clone() const { return CollisionWorld(std::make_unique<Impl>(*impl_)); }

// ---- arms

std::vector<std::string> CollisionWorld::armNames() const {
  std::vector<std::string> names;
  for (const auto& a : impl_->arms) names.push_back(a.name);
  return names;
}

void CollisionWorld::setArmJoints(std::string_view arm, const core::Joint6& q) {
  Impl& w = *impl_;
  w.setArmModelVector(w.arms[w.armIndex(arm)], q.data(), nullptr);
}

void CollisionWorld::setArmPositions(std::string_view arm, const Eigen::VectorXd& q) {
  Impl& w = *impl_;
  ArmState& a = w.arms[w.armIndex(arm)];
  const int full = static_cast<int>(a.q_model.size());
  if (q.size() != 6 && q.size() != full)
    throw std::invalid_argument("CollisionWorld: arm '" + a.name + "' needs 6 or " + std::to_string(full) +
                                " joint values, got " + std::to_string(q.size()));
  if (q.size() == 6) {
    w.setArmModelVector(a, q.data(), nullptr);
    return;
  }
  if (!q.allFinite()) throw std::invalid_argument("CollisionWorld: arm '" + a.name + "' joint values are not finite");
  std::array<double, 6> q6{};
  for (int i = 0; i < 6; ++i) q6[i] = q[a.m->arm_actuated[i]];
  const double finger = q[a.m->finger_actuated];
  // Other actuated joints of a richer model take the given values as they are.
  std::vector<double> saved = a.q_model;
  for (int i = 0; i < full; ++i) a.q_model[i] = q[i];
  try {
    w.setArmModelVector(a, q6.data(), &finger);
  } catch (...) {
    a.q_model = std::move(saved);
    throw;
  }
}

void CollisionWorld::setJawWidth(std::string_view arm, double width) {
  Impl& w = *impl_;
  if (!std::isfinite(width)) throw std::invalid_argument("CollisionWorld: jaw width is not finite");
  w.setFinger(w.arms[w.armIndex(arm)], 0.5 * width);
}

void CollisionWorld::setDualArmJoints(const core::Joint6& q_left, const core::Joint6& q_right) {
  Impl& w = *impl_;
  if (w.left < 0 || w.right < 0)
    throw std::invalid_argument("CollisionWorld: the cell needs arms named 'left' and 'right' for dual-arm use");
  w.setArmModelVector(w.arms[w.left], q_left.data(), nullptr);
  w.setArmModelVector(w.arms[w.right], q_right.data(), nullptr);
}

core::Joint6 CollisionWorld::armJoints(std::string_view arm) const {
  const ArmState& a = impl_->arms[impl_->armIndex(arm)];
  core::Joint6 q;
  for (int i = 0; i < 6; ++i) q[i] = a.q_model[a.m->arm_actuated[i]];
  return q;
}

double CollisionWorld::jawWidth(std::string_view arm) const {
  const ArmState& a = impl_->arms[impl_->armIndex(arm)];
  return 2.0 * a.q_model[a.m->finger_actuated];
}

core::Pose CollisionWorld::tcpPose(std::string_view arm) const {
  Impl& w = *impl_;
  const int i = w.armIndex(arm);
  w.updatePoses();
  return w.arms[i].T_world_link[w.arms[i].m->tcp_link];
}

// ---- parts

void CollisionWorld::addPart(const std::string& name, const std::vector<core::CollisionGeometry>& pieces,
                             const core::Pose& T_world_part) {
  Impl& w = *impl_;
  if (name.empty() || name.find('/') != std::string::npos)
    throw std::invalid_argument("CollisionWorld: part name '" + name + "' must be non-empty and hold no '/'");
  if (w.findObject(name) >= 0) throw std::invalid_argument("CollisionWorld: object name '" + name + "' is taken");
  if (pieces.empty()) throw std::invalid_argument("CollisionWorld: part '" + name + "' has no pieces");
  Object o;
  o.name = name;
  o.kind = ObjectKind::Part;
  for (size_t i = 0; i < pieces.size(); ++i) {
    o.pieces.push_back({makePiece(pieces[i], w.margin, "part '" + name + "' piece " + std::to_string(i)),
                        pieces[i].T_link_geometry,
                        btTransform::getIdentity(),
                        {}});
  }
  w.addObject(std::move(o), T_world_part);
}

void CollisionWorld::removePart(std::string_view part) {
  Impl& w = *impl_;
  const int i = w.partIndex(part);
  for (auto it = w.rules.begin(); it != w.rules.end();) {
    it = (it->first.first == part || it->first.second == part) ? w.rules.erase(it) : std::next(it);
  }
  w.objects.erase(w.objects.begin() + i);
  // Indices above the removed part shift down; arm links come first, so only parts are affected,
  // but keep the arms' lists right regardless.
  for (auto& arm : w.arms)
    for (int& o : arm.link_objects)
      if (o > i) --o;
  w.candidates_dirty = true;
}

bool CollisionWorld::hasPart(std::string_view part) const {
  const int i = impl_->findObject(part);
  return i >= 0 && impl_->objects[i].kind == ObjectKind::Part;
}

void CollisionWorld::setPartPose(std::string_view part, const core::Pose& T_world_part) {
  Impl& w = *impl_;
  Object& o = w.objects[w.partIndex(part)];
  if (o.arm >= 0)
    throw std::invalid_argument("CollisionWorld: part '" + o.name + "' is attached to arm '" + w.arms[o.arm].name +
                                "'; detach it before placing it");
  placeObject(o, T_world_part);
}

core::Pose CollisionWorld::partPose(std::string_view part) const {
  Impl& w = *impl_;
  const int i = w.partIndex(part);
  w.updatePoses();
  return w.objects[i].T_world_object;
}

void CollisionWorld::attachPart(std::string_view part, std::string_view arm, const core::Pose& T_tcp_part) {
  Impl& w = *impl_;
  Object& o = w.objects[w.partIndex(part)];
  const int a = w.armIndex(arm);
  o.arm = a;
  o.moves = true;
  o.T_tcp_part = T_tcp_part;
  w.arms[a].dirty = true;  // places the part on the next query
  w.candidates_dirty = true;
}

void CollisionWorld::detachPart(std::string_view part) {
  Impl& w = *impl_;
  const int i = w.partIndex(part);
  w.updatePoses();  // the part stays at the pose the arm gave it
  Object& o = w.objects[i];
  o.arm = -1;
  o.moves = false;
  w.candidates_dirty = true;
}

std::optional<std::string> CollisionWorld::attachedArm(std::string_view part) const {
  const Object& o = impl_->objects[impl_->partIndex(part)];
  if (o.arm < 0) return std::nullopt;
  return impl_->arms[o.arm].name;
}

// ---- rules

std::vector<std::string> CollisionWorld::objectNames() const {
  std::vector<std::string> names;
  for (const auto& o : impl_->objects) names.push_back(o.name);
  return names;
}

void CollisionWorld::allowCollision(std::string_view a, std::string_view b) {
  Impl& w = *impl_;
  w.objectIndex(a);
  w.objectIndex(b);
  w.rules[orderedNames(a, b)] = true;
  w.candidates_dirty = true;
}

void CollisionWorld::forbidCollision(std::string_view a, std::string_view b) {
  Impl& w = *impl_;
  w.objectIndex(a);
  w.objectIndex(b);
  w.rules[orderedNames(a, b)] = false;
  w.candidates_dirty = true;
}

void CollisionWorld::resetCollisionRule(std::string_view a, std::string_view b) {
  Impl& w = *impl_;
  w.objectIndex(a);
  w.objectIndex(b);
  w.rules.erase(orderedNames(a, b));
  w.candidates_dirty = true;
}

bool CollisionWorld::isCollisionAllowed(std::string_view a, std::string_view b) const {
  return impl_->allowed(impl_->objectIndex(a), impl_->objectIndex(b));
}

// ---- queries

bool CollisionWorld::inCollision(double clearance_m) {
  if (!(clearance_m >= 0.0) || !std::isfinite(clearance_m))
    throw std::invalid_argument("CollisionWorld: clearance " + std::to_string(clearance_m) +
                                " must be >= 0 and finite");
  return impl_->firstCollision(clearance_m) >= 0;
}

bool CollisionWorld::armInCollision(std::string_view arm, double clearance_m) {
  if (!(clearance_m >= 0.0) || !std::isfinite(clearance_m))
    throw std::invalid_argument("CollisionWorld: clearance " + std::to_string(clearance_m) +
                                " must be >= 0 and finite");
  return impl_->firstCollision(clearance_m, impl_->armIndex(arm)) >= 0;
}

std::vector<CollisionPair> CollisionWorld::collidingPairs() {
  Impl& w = *impl_;
  w.prepare();
  std::vector<CollisionPair> out;
  for (size_t i = 0; i < w.candidates.size(); ++i) {
    const CandidatePair& c = w.candidates[i];
    if (w.objectsOverlap(w.objects[c.a], w.objects[c.b])) out.push_back(w.pairNames(static_cast<int>(i)));
  }
  return out;
}

DistanceResult CollisionWorld::minimumDistance(double max_distance) { return impl_->minimumDistance(max_distance, -1); }

DistanceResult CollisionWorld::armClearance(std::string_view arm, double max_distance) {
  return impl_->minimumDistance(max_distance, impl_->armIndex(arm));
}

double CollisionWorld::sweepRadius(std::string_view arm) {
  Impl& w = *impl_;
  const int index = w.armIndex(arm);
  w.prepare();
  const ArmState& a = w.arms[static_cast<size_t>(index)];
  const ArmModel& m = *a.m;
  // A link is distal to joint j when the joint's child link is among its ancestors (or itself).
  auto distal = [&](int link, int child) {
    for (int l = link; l >= 0; l = m.fk[static_cast<size_t>(l)].parent)
      if (l == child) return true;
    return false;
  };
  double sum = 0.0;
  for (int j = 0; j < 6; ++j) {
    int child = -1;
    for (int l = 0; l < m.link_count && child < 0; ++l)
      if (m.fk[static_cast<size_t>(l)].source == m.arm_actuated[static_cast<size_t>(j)] &&
          m.fk[static_cast<size_t>(l)].type != core::JointType::Fixed)
        child = l;
    if (child < 0) continue;
    // The child frame's origin lies on the joint axis (URDF), so distances to it bound the radius.
    const Eigen::Vector3d o = a.T_world_link[static_cast<size_t>(child)].translation();
    double r = 0.0;
    for (const Object& obj : w.objects) {
      const bool held = obj.kind == ObjectKind::Part && obj.arm == index;
      const bool link = obj.kind == ObjectKind::ArmLink && obj.arm == index && distal(obj.link, child);
      if (held || link) r = std::max(r, (obj.box.center - o).norm() + obj.box.radius);
    }
    sum += r;
  }
  return sum;
}

bool CollisionWorld::dualArmInCollision(const core::Joint6& q_left, const core::Joint6& q_right) {
  setDualArmJoints(q_left, q_right);
  return inCollision();
}

SegmentCheckResult CollisionWorld::checkArmSegment(std::string_view arm, const core::Joint6& q_from,
                                                   const core::Joint6& q_to, double max_joint_step,
                                                   double clearance_m) {
  Impl& w = *impl_;
  ArmState& a = w.arms[w.armIndex(arm)];
  if (!(max_joint_step > 0.0) || !std::isfinite(max_joint_step))
    throw std::invalid_argument("CollisionWorld: max_joint_step " + std::to_string(max_joint_step) +
                                " must be positive and finite");
  if (!q_from.allFinite() || !q_to.allFinite())
    throw std::invalid_argument("CollisionWorld: segment of arm '" + a.name + "' has non-finite joint values");
  if (!(clearance_m >= 0.0) || !std::isfinite(clearance_m))
    throw std::invalid_argument("CollisionWorld: clearance " + std::to_string(clearance_m) +
                                " must be >= 0 and finite");
  const core::Joint6 delta = q_to - q_from;
  const double steps = std::ceil(delta.cwiseAbs().maxCoeff() / max_joint_step);
  constexpr double kMaxSteps = 1e7;
  if (steps > kMaxSteps)
    throw std::invalid_argument("CollisionWorld: segment of arm '" + a.name + "' would need " + std::to_string(steps) +
                                " states; raise max_joint_step");
  const int n = std::max(1, static_cast<int>(steps));

  std::array<double, 6> saved{};
  for (int i = 0; i < 6; ++i) saved[i] = a.q_model[a.m->arm_actuated[i]];
  SegmentCheckResult result;
  for (int k = 0; k <= n; ++k) {
    const double t = static_cast<double>(k) / n;
    const core::Joint6 q = q_from + t * delta;
    w.setArmModelVector(a, q.data(), nullptr);
    ++result.states_checked;
    const int hit = w.firstCollision(clearance_m, w.armIndex(arm));
    if (hit >= 0) {
      result.collision_free = false;
      result.first_collision_fraction = t;
      result.pair = w.pairNames(hit);
      break;
    }
  }
  w.setArmModelVector(a, saved.data(), nullptr);
  return result;
}

}  // namespace twinsert::planning
