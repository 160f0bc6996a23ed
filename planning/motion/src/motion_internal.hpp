// Helpers shared by the motion sources (not installed).
#pragma once

#include <string>
#include <string_view>

#include "twinsert/planning/collision_world.hpp"
#include "twinsert/planning/motion.hpp"

namespace twinsert::planning::detail {

// "" if q lies within [lower, upper] on every joint, else "joint N = x rad (limits [lo, hi])" for
// the first joint outside (N counts from 1). NaN counts as outside.
std::string limitViolation(const core::Joint6& q, const ArmJointLimits& limits);

// "a with b, c with d" for the pairs in collision in the world's current state.
std::string describeCollidingPairs(CollisionWorld& world);

// Shortest decimal form of a number for messages ("0.5", "6.5").
std::string formatNumber(double x);

// Restores an arm's configuration when leaving a scope, so every exit path (early returns,
// exceptions) leaves the world as the caller had it.
class ArmConfigurationGuard {
 public:
  ArmConfigurationGuard(CollisionWorld& world, std::string_view arm)
      : world_(world), arm_(arm), q_(world.armJoints(arm)) {}
  ~ArmConfigurationGuard() { world_.setArmJoints(arm_, q_); }
  ArmConfigurationGuard(const ArmConfigurationGuard&) = delete;
  ArmConfigurationGuard& operator=(const ArmConfigurationGuard&) = delete;

 private:
  CollisionWorld& world_;
  std::string arm_;
  core::Joint6 q_;
};

}  // namespace twinsert::planning::detail
