// The twin's per-feature contact model (private to the twin; docs/twin.md "Feature contact").
//
// A mating part and its counterpart touch mostly through their mating features: pegs in holes.
// Tiled as rings of convex staves, a round bore costs some 32 GJK runs per peg every physics step,
// and its walls are chords 15 µm inside the true circle. Here each feature is its own exact solid:
//  - a peg is its profile (exact circle, or the part library's convex polygon) extruded over its
//    axial range, with its 45° chamfer at the tip;
//  - a hole is the material around its cavity: outside the profile, from the entry face down its
//    axial range, with its chamfer at the entry, bounded laterally by its tile (the 2-D hull of the
//    pieces that wall it).
// In a feature's own coordinates (x: depth into the material across the wall, y: depth from the
// entry end along the axis) both are the same region {x ≥ 0, y ≥ 0, x + y ≥ chamfer}, so one
// exact 2-D signed distance serves every feature. Contacts come from points sampled on the convex
// edges of each feature (a peg's tip and chamfer rings; a hole's rim and chamfer rings), tested
// against the signed distance of the features of the other part: peg edges find the hole's walls,
// entry face and chamfer, hole edges find the peg's sides and tip. Everything else of the two
// parts (bodies, floors, shoulders) keeps Bullet's compound path, minus the feature-wall pieces
// against each other.
#pragma once

#include <btBulletCollisionCommon.h>

#include <Eigen/Geometry>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "bullet_shapes.hpp"
#include "twinsert/core/part_model.hpp"
#include "twinsert/twin/twin_cell.hpp"

namespace twinsert::twin::detail {

// Points of a collision piece in its owner's frame whose hull holds the piece: a hull's or mesh's
// vertices, a primitive's bounding box corners.
std::vector<Eigen::Vector3d> pieceHullPoints(const core::CollisionGeometry& g);

// Signed distance (m) from (x, y) to the region {x ≥ 0, y ≥ 0, x + y ≥ c}: negative inside. The
// gradient (unit, pointing out of the region) goes to (gx, gy). Exact (the region is convex).
double chamferedCornerDistance(double x, double y, double c, double& gx, double& gy);

// A feature's cross-section: an exact circle or a convex polygon (counter-clockwise).
class Profile {
 public:
  static Profile circle(double radius);
  // Throws std::invalid_argument when the polygon is degenerate or not convex.
  static Profile polygon(const std::vector<Eigen::Vector2d>& ccw);

  // Signed distance (m) to the boundary, positive outside; unit gradient to `grad`.
  double distance(const Eigen::Vector2d& p, Eigen::Vector2d& grad) const;
  // Points along the boundary offset by `offset` (m, outward positive), at most `spacing` apart;
  // a polygon's vertices are among them, at the indices put in `corners`.
  std::vector<Eigen::Vector2d> sample(double offset, double spacing, std::vector<size_t>* corners = nullptr) const;
  bool isCircle() const { return radius_ > 0.0; }
  double radius() const { return radius_; }
  size_t vertexCount() const { return vertices_.size(); }

 private:
  double radius_ = 0.0;                    // circle
  std::vector<Eigen::Vector2d> vertices_;  // polygon, counter-clockwise
  std::vector<Eigen::Vector2d> normals_;   // outward normal of edge i (vertex i to i + 1)
};

// One feature of a part as a solid (peg) or as the material around a cavity (hole), placed in its
// body's frame.
class FeatureSolid {
 public:
  struct Ring {  // points on one convex edge of the feature, body frame
    std::vector<Eigen::Vector3d> points;
    std::vector<char> live;  // per point: 0 where the edge is no edge (see filterRings)
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    double radius = 0.0;          // of a sphere about `centre` holding every point
    double circle_radius = 0.0;   // > 0: a circle about the feature axis, point i at angle 2 pi i / n
    std::vector<size_t> corners;  // a polygon's: the indices of its vertices
  };

  // tile: the hole's lateral bound in the feature frame's xy (convex, counter-clockwise; ignored
  // for pegs). Throws std::invalid_argument for an unknown kind or a bad profile.
  FeatureSolid(const core::PartFeature& feature, const core::Pose& T_body_part, std::vector<Eigen::Vector2d> tile,
               double sample_spacing_m);

  const std::string& name() const { return name_; }
  bool isPeg() const { return peg_; }
  const core::Pose& T_body_feature() const { return T_body_feature_; }
  const core::Pose& T_feature_body() const { return T_feature_body_; }
  const std::vector<Ring>& rings() const { return rings_; }
  // Axis-aligned box (body frame) holding the feature's material, padded by `pad`.
  const Eigen::AlignedBox3d& box() const { return box_; }

  // Signed distance (m) of a point (feature frame) to the material, with the unit normal out of
  // the material (feature frame); +infinity beyond the feature's axial range or tile. A point
  // provably farther than `cutoff` gets a lower bound above it and no normal.
  double signedDistance(const Eigen::Vector3d& p, Eigen::Vector3d& normal,
                        double cutoff = std::numeric_limits<double>::infinity()) const;
  // The same without the axial and tile bounds: 1-Lipschitz, so a sphere of radius r about p holds
  // no point closer than lowerBound(p) - r.
  double lowerBound(const Eigen::Vector3d& p) const;
  // For a hole, over its axial range: the lateral-unbounded signed distance to its material, with
  // its normal (positive inside the cavity); -infinity elsewhere and for a peg. Another feature's
  // material that opens into this cavity (a latch channel beside a plug opening) is cut by it.
  double cavitySide(const Eigen::Vector3d& p, Eigen::Vector3d& normal) const;
  // Drops ring points for which keep(point in body frame) is false (edges that are not edges:
  // where another feature's cavity or solid joins this one).
  template <typename Keep>
  void filterRings(Keep keep) {
    for (auto& ring : rings_)
      for (size_t i = 0; i < ring.points.size(); ++i) ring.live[i] = keep(ring.points[i]) ? 1 : 0;
  }
  const Profile& profile() const { return profile_; }
  double chamfer() const { return chamfer_; }
  // Depth from the entry end along the axis of a point in the feature frame.
  double axialDepth(const Eigen::Vector3d& p) const { return sigma_ * (p.z() - entry_); }

 private:
  double cornerCoordinates(const Eigen::Vector3d& p, double& x, double& y, Eigen::Vector2d& grad_d) const;
  bool insideTile(const Eigen::Vector2d& p) const;

  std::string name_;
  bool peg_ = false;
  Profile profile_;
  double chamfer_ = 0.0;
  double entry_ = 0.0;   // feature-frame z of the entry end
  double sigma_ = 1.0;   // +1: the material lies towards +z from the entry end
  double length_ = 0.0;  // axial extent
  std::vector<Eigen::Vector2d> tile_;
  Eigen::AlignedBox2d tile_box_;
  core::Pose T_body_feature_ = core::Pose::Identity(), T_feature_body_ = core::Pose::Identity();
  std::vector<Ring> rings_;
  Eigen::AlignedBox3d box_;
};

// A part as the feature model sees it: its features, which geometry pieces wall them, and its
// compound split into the pieces that wall an analytic feature and the rest.
struct FeatureSide {
  const btCollisionObject* object = nullptr;
  std::vector<FeatureSolid> features;  // those with a mate on the other part
  std::vector<FeatureSolid> holes;     // every hole of the part: their cavities are empty
  OwnedCompound walls;                 // pieces tagged with one of `features` (may be empty)
  OwnedCompound rest;                  // every other piece (may be empty)
};

// The feature model of one pair of bodies.
struct FeaturePairModel {
  FeatureSide a, b;
};

// Builds the model for two parts (PartSpec with features and piece tags) already in the world as
// `object_a` and `object_b`, each with its T_body_part and collision margin. Returns null when the
// parts have no mating features in common, or when a feature's walls are not what the model
// assumes (a hole whose wall pieces reach into its cavity, e.g. a floor tagged as wall): then the
// pair keeps the compound model.
std::unique_ptr<FeaturePairModel> makeFeaturePair(const PartSpec& spec_a, const core::Pose& T_body_part_a,
                                                  double margin_a, const btCollisionObject* object_a,
                                                  const PartSpec& spec_b, const core::Pose& T_body_part_b,
                                                  double margin_b, const btCollisionObject* object_b);

// The collision algorithm for a registered pair (see FeatureDispatcher in twin_cell.cpp).
btCollisionAlgorithm* createFeatureContactAlgorithm(const btCollisionAlgorithmConstructionInfo& ci,
                                                    const btCollisionObjectWrapper* body0,
                                                    const btCollisionObjectWrapper* body1,
                                                    const FeaturePairModel& model);

}  // namespace twinsert::twin::detail
