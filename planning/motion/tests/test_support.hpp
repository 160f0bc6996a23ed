// Shared set-up of the motion tests: the real dual-arm cell and small geometry helpers.
#pragma once

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>
#include <string>

#include "twinsert/core/cell.hpp"
#include "twinsert/planning/collision_world.hpp"
#include "twinsert/planning/motion.hpp"

namespace twinsert::planning::test {

inline const core::CellDescription& cell() {
  static const core::CellDescription c = core::loadCell(std::string(TWINSERT_ASSETS_DIR) + "/cells/dual_ur3.json");
  return c;
}

inline const ArmJointLimits& leftLimits() {
  static const ArmJointLimits limits = armJointLimits(cell().arm("left"));
  return limits;
}

inline core::Pose poseAt(const Eigen::Vector3d& p, const Eigen::Matrix3d& R = Eigen::Matrix3d::Identity()) {
  core::Pose T = core::Pose::Identity();
  T.linear() = R;
  T.translation() = p;
  return T;
}

// TCP approach axis (z) pointing down, fingers closing along world y.
inline Eigen::Matrix3d approachDown() { return (Eigen::Matrix3d() << 1, 0, 0, 0, -1, 0, 0, 0, -1).finished(); }

inline core::Joint6 solveTcp(const std::string& arm, const core::Pose& T_world_tcp) {
  const auto& desc = cell().arm(arm);
  const auto solutions = desc.kinematics().solveTcp(T_world_tcp, desc.home_q);
  if (solutions.empty()) throw std::runtime_error("test set-up: no IK solution for arm " + arm);
  return solutions.front();
}

inline core::CollisionGeometry box(const Eigen::Vector3d& size, const core::Pose& T = core::Pose::Identity()) {
  core::CollisionGeometry g;
  g.type = core::GeometryType::Box;
  g.box_size = size;
  g.T_link_geometry = T;
  return g;
}

inline core::Joint6 randomInLimits(std::mt19937_64& rng, const ArmJointLimits& limits) {
  core::Joint6 q;
  for (int i = 0; i < 6; ++i) q[i] = std::uniform_real_distribution<double>(limits.lower[i], limits.upper[i])(rng);
  return q;
}

// Uniform within one turn of the arm's home on every joint (the joint's limits where they span a
// turn or less). This holds every pose of the arm once; the full ±2π box also holds copies one turn
// away that the cell makes unreachable (the upper arm cannot swing a full turn past the torso and
// table), so random pairs there are often in different connected components of the free space.
inline core::Joint6 randomWithinOneTurn(std::mt19937_64& rng, const ArmJointLimits& limits, const core::Joint6& home) {
  core::Joint6 q;
  for (int i = 0; i < 6; ++i) {
    double lo = limits.lower[i], hi = limits.upper[i];
    if (hi - lo > 2.0 * M_PI) {
      lo = std::max(lo, home[i] - M_PI);
      hi = std::min(hi, home[i] + M_PI);
    }
    q[i] = std::uniform_real_distribution<double>(lo, hi)(rng);
  }
  return q;
}

// A collision-free configuration of `arm` within one turn of its home, in the world as it is (the
// arm is left there).
inline core::Joint6 randomFree(CollisionWorld& world, const std::string& arm, std::mt19937_64& rng,
                               const ArmJointLimits& limits) {
  for (;;) {
    const core::Joint6 q = randomWithinOneTurn(rng, limits, cell().arm(arm).home_q);
    world.setArmJoints(arm, q);
    if (!world.inCollision()) return q;
  }
}

// The colliding pairs of the world's current state, for failure messages.
inline std::string describe(CollisionWorld& world) {
  std::string out;
  for (const CollisionPair& p : world.collidingPairs()) out += p.object_a + " with " + p.object_b + "; ";
  return out;
}

}  // namespace twinsert::planning::test
