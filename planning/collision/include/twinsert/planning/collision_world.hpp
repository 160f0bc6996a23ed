// Collision world of the cell for planning: both arms with their grippers, the fixtures (torso),
// the table and parts, on Bullet's collision module (GJK/EPA narrowphase, no dynamics).
//
// Objects are named: arm links "<arm>/<link>" (e.g. "left/forearm_link", only links with
// collision geometry), fixtures by their cell name ("torso"), "table", and parts by the name given
// to addPart(). A part is a compound of convex pieces; it either stands still in the world or is
// attached to an arm's TCP and moves with it.
//
// What is checked: every pair of objects of which at least one moves with an arm (arm links that
// follow a moving joint, attached parts) and that the allowed-collision matrix (ACM) does not
// allow. Pairs of still objects (table, torso, base links, free parts) are never checked: no arm
// motion can change them, and a part resting on the table must not count as a collision.
//
// Default ACM (isCollisionAllowed() answers these; allowCollision()/forbidCollision() override):
//  - links of one arm joined by at most one moving joint, where fixed joints do not count
//    (wrist_3_link and ft300_link are rigidly joined, so also wrist_2_link and ft300_link);
//  - links of one arm whose relative pose depends only on the gripper's joints (the finger joint
//    and its mimics): the fingers with each other and with the palm, which touch by design;
//  - each arm's base link with every fixture (the bases are mounted on the torso);
//  - an attached part with the gripper links of the arm holding it (the palm, i.e. the finger
//    joint's parent link, and everything below it);
//  - links of one arm that overlap in every one of 200 configurations sampled within the joint
//    limits (seeded) when the world is built: their geometry overlaps by the model's construction
//    (in ur3_2f85.urdf the forearm's wrist housing reaches into wrist_2_link's), as MoveIt's setup
//    assistant finds such pairs.
//
// Margins: Bullet shapes get a small margin (CollisionWorldOptions::margin, at most 0.2 mm; less
// on primitives under 0.8 mm across; a sphere is exact). Boxes and cylinders keep it inside their
// extents; convex hulls are shrunk by it first (thin ones are not, and grow by it), so reported
// distances are those of the true shapes, with edges and corners rounded by the margin.
//
// Thread safety: a CollisionWorld is not safe for concurrent use, not even for two concurrent
// queries or const accessors, because they update cached poses and Bullet's GJK scratch state.
// Use one world per thread: clone() is cheap (it shares the immutable Bullet shapes and copies
// state and rules). Distinct worlds, including clones of one another, may be used concurrently.
//
// Queries allocate nothing except their returned lists and names (collidingPairs(), the names in
// DistanceResult/SegmentCheckResult); changing parts, attachments or rules rebuilds the list of
// candidate pairs once, on the next query.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "twinsert/core/cell.hpp"
#include "twinsert/core/frames.hpp"
#include "twinsert/core/shapes.hpp"

namespace twinsert::planning {

struct CollisionWorldOptions {
  // Bullet collision margin for every shape, m; must lie in (0, 2e-4].
  double margin = 1e-4;
};

// Two objects by name, in the world's object order.
struct CollisionPair {
  std::string object_a;
  std::string object_b;
};

struct DistanceResult {
  // False when no checked pair is closer than the query's max_distance; the fields below are then
  // left at their defaults.
  bool found = false;
  double distance = 0.0;  // signed, m: negative is the penetration depth
  std::string object_a;
  std::string object_b;
  Eigen::Vector3d point_a_world = Eigen::Vector3d::Zero();  // witness point on object_a
  Eigen::Vector3d point_b_world = Eigen::Vector3d::Zero();  // witness point on object_b
};

struct SegmentCheckResult {
  bool collision_free = true;
  // Valid when !collision_free: the first interpolated state in collision, as the fraction of the
  // way from q_from (0) to q_to (1), and one colliding pair there.
  double first_collision_fraction = 0.0;
  CollisionPair pair;
  int states_checked = 0;
};

class CollisionWorld {
 public:
  // Builds the world from the cell: arms at their home configuration with the jaws fully open,
  // fixtures and table; no parts. Throws std::invalid_argument for options out of range or an arm
  // whose model lacks the joints and links its description names (loadCell() checks those).
  explicit CollisionWorld(const core::CellDescription& cell, const CollisionWorldOptions& options = {});
  ~CollisionWorld();
  CollisionWorld(CollisionWorld&&) noexcept;
  CollisionWorld& operator=(CollisionWorld&&) noexcept;
  // Copies are explicit (clone()) so that a per-thread copy is a visible choice.
  CollisionWorld(const CollisionWorld&) = delete;
  CollisionWorld& operator=(const CollisionWorld&) = delete;

  // An independent world in the same state (configurations, parts, attachments, rules); shares
  // the immutable Bullet shapes with this one.
  CollisionWorld clone() const;

  // ---- Arms. Unknown arm names throw std::invalid_argument naming the arm.
  std::vector<std::string> armNames() const;
  // The six UR joints, in the cell's arm_joints order (base to wrist 3).
  void setArmJoints(std::string_view arm, const core::Joint6& q);
  // The model's actuated vector: the six arm joints, optionally followed by the finger joint value
  // (6 or 7 values, URDF joint order); any other size throws std::invalid_argument.
  void setArmPositions(std::string_view arm, const Eigen::VectorXd& q);
  // Jaw width, m: twice the finger joint value (the cell's convention), within the joint limits.
  void setJawWidth(std::string_view arm, double width);
  // Both arms named "left" and "right" at once (the common case of dual-arm planning).
  void setDualArmJoints(const core::Joint6& q_left, const core::Joint6& q_right);
  core::Joint6 armJoints(std::string_view arm) const;
  double jawWidth(std::string_view arm) const;
  core::Pose tcpPose(std::string_view arm) const;  // T_world_tcp at the current configuration

  // ---- Parts: compounds of convex pieces, each placed by its T_link_geometry in the part frame.
  // Throws std::invalid_argument for an empty piece list, a name already taken or holding '/',
  // or a degenerate piece (non-positive size, fewer than 4 hull points).
  void addPart(const std::string& name, const std::vector<core::CollisionGeometry>& pieces,
               const core::Pose& T_world_part);
  void removePart(std::string_view part);  // also forgets the part's allow/forbid rules
  bool hasPart(std::string_view part) const;
  // Places a free part; throws std::invalid_argument if the part is attached.
  void setPartPose(std::string_view part, const core::Pose& T_world_part);
  core::Pose partPose(std::string_view part) const;  // current T_world_part, attached or not
  // The part moves with the arm's TCP from now on (T_world_part = T_world_tcp * T_tcp_part); its
  // pairs with that arm's gripper links become allowed. Re-attaching moves it to the new arm.
  void attachPart(std::string_view part, std::string_view arm, const core::Pose& T_tcp_part);
  // The part stays where it is now, in the world.
  void detachPart(std::string_view part);
  std::optional<std::string> attachedArm(std::string_view part) const;

  // ---- Allowed-collision matrix, by object name (unknown names throw std::invalid_argument).
  // Object order (also that of the names in results): arm links per arm in the model's link order,
  // fixtures, the table, then parts in the order added.
  std::vector<std::string> objectNames() const;
  void allowCollision(std::string_view object_a, std::string_view object_b);
  void forbidCollision(std::string_view object_a, std::string_view object_b);     // overrides defaults
  void resetCollisionRule(std::string_view object_a, std::string_view object_b);  // back to default
  bool isCollisionAllowed(std::string_view object_a, std::string_view object_b) const;

  // ---- Queries on the current state.
  // Any checked pair in collision (shapes overlapping), or with clearance_m > 0 (m) closer than
  // that; stops at the first one found. Throws std::invalid_argument for a negative clearance.
  bool inCollision(double clearance_m = 0.0);
  // The same for a motion of `arm`: any checked pair in collision, and the pairs with an object
  // that moves with `arm` (its moving links, the parts it holds) closer than clearance_m (m); the
  // other pairs stand still while it moves, so a clearance that they lack does not make its states
  // invalid. Throws std::invalid_argument for an unknown arm or a negative clearance.
  bool armInCollision(std::string_view arm, double clearance_m);
  // Every checked pair in collision, each object pair once.
  std::vector<CollisionPair> collidingPairs();
  // The checked pair at the smallest signed distance, if any is below max_distance (m, > 0).
  DistanceResult minimumDistance(double max_distance);
  // The same over the pairs with an object that moves with `arm` (its moving links, the parts it
  // holds): how close that arm comes to anything, whatever the other arm's state.
  DistanceResult armClearance(std::string_view arm, double max_distance);
  // R, m/rad: no point of the arm's moving geometry (links, attached parts) moves further than
  // R * max_j |dq_j| for a small joint change dq from the current configuration. The sum over the
  // six joints of the farthest distal bounding sphere from the joint's axis point; it changes by
  // O(R * |dq|) along the change, which callers absorb in a safety factor.
  double sweepRadius(std::string_view arm);

  // Sets both arms (see setDualArmJoints) and answers inCollision(); the world keeps these
  // configurations, so collidingPairs() can explain a positive answer.
  bool dualArmInCollision(const core::Joint6& q_left, const core::Joint6& q_right);

  // Moves one arm from q_from to q_to along the straight joint-space line, the other arm and the
  // parts as they are now, checking states no further apart than max_joint_step (rad, > 0, on
  // every joint) including both ends, in order from q_from. Reports the first state in collision
  // (with clearance_m > 0, m: the arm's objects closer than that to anything, as armInCollision).
  // The arm returns to its configuration from before the call.
  SegmentCheckResult checkArmSegment(std::string_view arm, const core::Joint6& q_from, const core::Joint6& q_to,
                                     double max_joint_step, double clearance_m = 0.0);

 private:
  struct Impl;
  explicit CollisionWorld(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace twinsert::planning
