// RRT-Connect in the arm's joint box with OMPL, the CollisionWorld as the validity checker.
//
// Determinism: OMPL's RNG::setSeed is process-wide and only works before the first RNG exists, so
// it cannot give "same seed => same path" per call. Instead every randomised object of one plan
// (the state sampler, the planner, the path simplifier) is constructed here and gets its own local
// seed derived from options.seed. The nearest-neighbour structure (GNAT) draws from an unseeded RNG
// but answers nearest() exactly, so it changes speed, not results.
#include <ompl/base/MotionValidator.h>
#include <ompl/base/PlannerTerminationCondition.h>
#include <ompl/base/ProblemDefinition.h>
#include <ompl/base/SpaceInformation.h>
#include <ompl/base/StateValidityChecker.h>
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/geometric/PathGeometric.h>
#include <ompl/geometric/PathSimplifier.h>
#include <ompl/geometric/planners/rrt/RRTConnect.h>
#include <ompl/util/Console.h>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>

#include "motion_internal.hpp"
#include "twinsert/planning/motion.hpp"

namespace twinsert::planning {
namespace {

namespace ob = ompl::base;
namespace og = ompl::geometric;
using Clock = std::chrono::steady_clock;

double secondsSince(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// SplitMix64 finaliser: decorrelates the per-object seeds drawn from one user seed.
std::uint_fast32_t streamSeed(std::uint64_t seed, std::uint64_t stream) {
  std::uint64_t z = seed + 0x9e3779b97f4a7c15ULL * (stream + 1);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  z ^= z >> 31;
  return static_cast<std::uint_fast32_t>(z & 0xffffffffULL);
}

// The rng_ members below are protected in OMPL 1.5; subclassing is the way to seed them per object.
class SeededSampler : public ob::RealVectorStateSampler {
 public:
  SeededSampler(const ob::StateSpace* space, std::uint_fast32_t seed) : ob::RealVectorStateSampler(space) {
    rng_.setLocalSeed(seed);
  }
};

class SeededRrtConnect : public og::RRTConnect {
 public:
  SeededRrtConnect(const ob::SpaceInformationPtr& si, std::uint_fast32_t seed) : og::RRTConnect(si) {
    rng_.setLocalSeed(seed);
  }
};

class SeededSimplifier : public og::PathSimplifier {
 public:
  SeededSimplifier(const ob::SpaceInformationPtr& si, std::uint_fast32_t seed) : og::PathSimplifier(si) {
    rng_.setLocalSeed(seed);
  }
};

core::Joint6 toJoint6(const ob::State* state) {
  const double* v = state->as<ob::RealVectorStateSpace::StateType>()->values;
  return core::Joint6(v[0], v[1], v[2], v[3], v[4], v[5]);
}

class ArmValidityChecker : public ob::StateValidityChecker {
 public:
  ArmValidityChecker(const ob::SpaceInformationPtr& si, CollisionWorld& world, std::string_view arm, double clearance)
      : ob::StateValidityChecker(si), world_(&world), arm_(arm), clearance_(clearance) {}
  bool isValid(const ob::State* state) const override {
    const double* v = state->as<ob::RealVectorStateSpace::StateType>()->values;
    world_->setArmJoints(arm_, core::Joint6(v[0], v[1], v[2], v[3], v[4], v[5]));
    return !world_->armInCollision(arm_, clearance_);
  }

 private:
  CollisionWorld* world_;  // OMPL's interface is const; the world's queries update caches
  std::string arm_;
  double clearance_;
};

// Edges checked at states no further apart than `step` on every joint (the max-norm resolution the
// API promises). OMPL's DiscreteMotionValidator splits by L2 length instead, which needs up to √6
// times more states for the same guarantee. Like OMPL's, it assumes s1 valid, checks s2 first and
// then the interior coarse to fine, so most colliding edges are rejected after a few states.
class MaxNormMotionValidator : public ob::MotionValidator {
 public:
  MaxNormMotionValidator(const ob::SpaceInformationPtr& si, CollisionWorld& world, std::string_view arm, double step,
                         double clearance)
      : ob::MotionValidator(si), world_(&world), arm_(arm), step_(step), clearance_(clearance) {}

  bool checkMotion(const ob::State* s1, const ob::State* s2) const override {
    const core::Joint6 a = toJoint6(s1), d = toJoint6(s2) - a;
    const int n = intervals(d);
    bool ok = valid(a + d);
    int stride = 1;
    while (stride < n) stride *= 2;
    // Every k in 1..n-1 is stride * odd for exactly one stride: each interior state once.
    for (; ok && stride >= 1; stride /= 2)
      for (int k = stride; ok && k < n; k += 2 * stride) ok = valid(a + (static_cast<double>(k) / n) * d);
    ++(ok ? valid_ : invalid_);
    return ok;
  }

  bool checkMotion(const ob::State* s1, const ob::State* s2, std::pair<ob::State*, double>& last_valid) const override {
    const core::Joint6 a = toJoint6(s1), d = toJoint6(s2) - a;
    const int n = intervals(d);
    for (int k = 1; k <= n; ++k) {
      if (valid(k == n ? core::Joint6(a + d) : core::Joint6(a + (static_cast<double>(k) / n) * d))) continue;
      last_valid.second = static_cast<double>(k - 1) / n;
      if (last_valid.first != nullptr) si_->getStateSpace()->interpolate(s1, s2, last_valid.second, last_valid.first);
      ++invalid_;
      return false;
    }
    ++valid_;
    return true;
  }

 private:
  int intervals(const core::Joint6& d) const {
    return std::max(1, static_cast<int>(std::ceil(d.cwiseAbs().maxCoeff() / step_)));
  }
  bool valid(const core::Joint6& q) const {
    world_->setArmJoints(arm_, q);
    return !world_->armInCollision(arm_, clearance_);
  }
  CollisionWorld* world_;
  std::string arm_;
  double step_;
  double clearance_;
};

void setState(ob::State* state, const core::Joint6& q) {
  double* v = state->as<ob::RealVectorStateSpace::StateType>()->values;
  for (int i = 0; i < 6; ++i) v[i] = q[i];
}

void checkOptions(const RrtConnectOptions& o, const ArmJointLimits& limits) {
  if (!(o.time_budget_s > 0.0) || !std::isfinite(o.time_budget_s))
    throw std::invalid_argument("planArmMotion: time_budget_s must be positive");
  if (!(o.range_rad > 0.0) || !std::isfinite(o.range_rad))
    throw std::invalid_argument("planArmMotion: range_rad must be positive");
  if (!(o.check_step_rad > 0.0) || !std::isfinite(o.check_step_rad))
    throw std::invalid_argument("planArmMotion: check_step_rad must be positive");
  if (!(o.simplify_budget_s >= 0.0) || !std::isfinite(o.simplify_budget_s))
    throw std::invalid_argument("planArmMotion: simplify_budget_s must be >= 0");
  if (!(o.clearance_m >= 0.0 && o.clearance_m <= 0.05))
    throw std::invalid_argument("planArmMotion: clearance_m must lie in [0, 0.05]");
  for (int i = 0; i < 6; ++i)
    if (!(limits.lower[i] <= limits.upper[i]) || !std::isfinite(limits.lower[i]) || !std::isfinite(limits.upper[i]))
      throw std::invalid_argument("planArmMotion: limits of joint " + std::to_string(i + 1) + " are not an interval");
}

// "" when the configuration is usable as an end of the plan, else why not.
std::string checkEndpoint(CollisionWorld& world, std::string_view arm, const core::Joint6& q,
                          const ArmJointLimits& limits, const char* which) {
  if (std::string v = detail::limitViolation(q, limits); !v.empty())
    return std::string(which) + " configuration out of joint limits: " + v;
  world.setArmJoints(arm, q);
  if (world.inCollision())
    return std::string(which) + " configuration in collision: " + detail::describeCollidingPairs(world);
  return {};
}

bool segmentsFree(CollisionWorld& world, std::string_view arm, const std::vector<core::Joint6>& path,
                  const ArmJointLimits& limits, double step, double clearance) {
  for (size_t k = 0; k < path.size(); ++k) {
    if (!detail::limitViolation(path[k], limits).empty()) return false;
    if (k > 0 && !world.checkArmSegment(arm, path[k - 1], path[k], step, clearance).collision_free) return false;
  }
  return true;
}

// Below this the endpoints leave no clearance worth keeping: the search only avoids contact.
constexpr double kMinUsefulClearance = 2e-4;

// The clearance the search keeps (RrtConnectOptions::clearance_m): the option, but at most half
// what the start and the goal have, so that both stay valid states of the search.
double searchClearance(CollisionWorld& world, std::string_view arm, const core::Joint6& start, const core::Joint6& goal,
                       double wanted) {
  if (wanted <= 0.0) return 0.0;
  double c = wanted;
  for (const core::Joint6& q : {start, goal}) {
    world.setArmJoints(arm, q);
    const DistanceResult d = world.armClearance(arm, 2.0 * wanted);
    if (d.found) c = std::min(c, 0.5 * d.distance);
  }
  return c >= kMinUsefulClearance ? c : 0.0;
}

std::vector<core::Joint6> toPath(const og::PathGeometric& path) {
  std::vector<core::Joint6> out;
  out.reserve(path.getStateCount());
  for (std::size_t i = 0; i < path.getStateCount(); ++i)
    out.push_back(toJoint6(path.getState(static_cast<unsigned>(i))));
  return out;
}

}  // namespace

MotionPlanResult planArmMotion(CollisionWorld& world, std::string_view arm, const core::Joint6& start,
                               const core::Joint6& goal, const ArmJointLimits& limits,
                               const RrtConnectOptions& options) {
  checkOptions(options, limits);
  const detail::ArmConfigurationGuard restore(world, arm);  // also rejects an unknown arm
  const Clock::time_point t0 = Clock::now();
  MotionPlanResult result;
  auto fail = [&](std::string reason) {
    result.failure_reason = std::move(reason);
    result.planning_time_s = secondsSince(t0);
    return result;
  };

  if (std::string why = checkEndpoint(world, arm, start, limits, "start"); !why.empty()) return fail(why);
  if (std::string why = checkEndpoint(world, arm, goal, limits, "goal"); !why.empty()) return fail(why);

  const double clearance = searchClearance(world, arm, start, goal, options.clearance_m);
  // The returned path keeps half the search's clearance on every configuration, not only at the
  // checked ones (certifyClearance); without a clearance, the segment check is the guarantee.
  auto certified = [&](const std::vector<core::Joint6>& path) {
    if (clearance <= 0.0) return true;
    const ClearanceCertificate cert = certifyClearance(world, arm, path, 0.5 * clearance);
    if (cert.certified) result.certified_clearance_m = 0.5 * clearance;
    return cert.certified;
  };
  // Many planner queries (approach, retreat, short transfers) are straight lines already.
  if (world.checkArmSegment(arm, start, goal, options.check_step_rad, clearance).collision_free &&
      certified({start, goal})) {
    result.success = true;
    result.path = {start, goal};
    result.planning_time_s = secondsSince(t0);
    return result;
  }

  // OMPL prints progress at info level; a library call should stay quiet unless told otherwise.
  if (ompl::msg::getLogLevel() < ompl::msg::LOG_WARN) ompl::msg::setLogLevel(ompl::msg::LOG_WARN);

  // The UR joints span ±2π: a real-vector box, not SO(2), so that paths never wrap through the
  // limits (the cables and the URDF limits forbid it).
  auto space = std::make_shared<ob::RealVectorStateSpace>(6);
  ob::RealVectorBounds bounds(6);
  for (int i = 0; i < 6; ++i) {
    bounds.setLow(static_cast<unsigned>(i), limits.lower[i]);
    bounds.setHigh(static_cast<unsigned>(i), limits.upper[i]);
  }
  space->setBounds(bounds);
  // Edges are checked by MaxNormMotionValidator below; the fraction is set for OMPL's own
  // interpolation-based code, and with L2 lengths it is at least as fine as the max-norm step.
  const double extent = space->getMaximumExtent();
  space->setLongestValidSegmentFraction(std::clamp(options.check_step_rad / extent, 1e-12, 1.0 - 1e-9));
  const std::uint64_t seed = options.seed;
  space->setStateSamplerAllocator(
      [seed](const ob::StateSpace* s) { return std::make_shared<SeededSampler>(s, streamSeed(seed, 0)); });

  auto si = std::make_shared<ob::SpaceInformation>(space);
  si->setStateValidityChecker(std::make_shared<ArmValidityChecker>(si, world, arm, clearance));
  si->setMotionValidator(std::make_shared<MaxNormMotionValidator>(si, world, arm, options.check_step_rad, clearance));
  si->setup();

  auto pdef = std::make_shared<ob::ProblemDefinition>(si);
  {
    ob::ScopedState<ob::RealVectorStateSpace> s(space), g(space);
    setState(s.get(), start);
    setState(g.get(), goal);
    pdef->setStartAndGoalStates(s.get(), g.get());
  }
  auto planner = std::make_shared<SeededRrtConnect>(si, streamSeed(seed, 1));
  planner->setRange(options.range_rad);
  planner->setProblemDefinition(pdef);
  planner->setup();

  const std::atomic<bool>* cancel = options.cancel;
  const ob::PlannerStatus status = planner->solve(ob::plannerOrTerminationCondition(
      ob::timedPlannerTerminationCondition(options.time_budget_s),
      ob::PlannerTerminationCondition([cancel] { return cancel != nullptr && cancel->load(); })));
  if (cancel != nullptr && cancel->load()) return fail("planning cancelled");
  if (status != ob::PlannerStatus::EXACT_SOLUTION || !pdef->getSolutionPath())
    return fail("no path found within " + detail::formatNumber(options.time_budget_s) + " s");

  auto* solution = pdef->getSolutionPath()->as<og::PathGeometric>();
  std::vector<core::Joint6> raw = toPath(*solution);

  std::vector<core::Joint6> simplified;
  if (options.simplify && solution->getStateCount() > 2 && options.simplify_budget_s > 0.0) {
    const Clock::time_point ts = Clock::now();
    SeededSimplifier simplifier(si, streamSeed(seed, 2));
    // Reducing vertices first drops most of RRT's range-spaced waypoints cheaply (vertex to vertex);
    // shortcuts between random points on the path then straighten it, and a last reduction drops
    // the waypoints they made redundant (each waypoint is a stop in the time parameterization).
    // Measured on the bench queries, this order is faster than shortcuts first and leaves fewer
    // waypoints (docs/motion.md); more rounds did not pay.
    simplifier.reduceVertices(*solution);
    if (secondsSince(ts) < options.simplify_budget_s && simplifier.shortcutPath(*solution))
      simplifier.reduceVertices(*solution);
    simplified = toPath(*solution);
    result.simplify_time_s = secondsSince(ts);
  }

  // Our own segment check, independent of OMPL's interpolation pattern: the result never carries a
  // segment that checkArmSegment would reject. The unsimplified path is the fallback.
  auto finish = [&](std::vector<core::Joint6> path) {
    path.front() = start;
    path.back() = goal;
    if (!segmentsFree(world, arm, path, limits, options.check_step_rad, clearance) || !certified(path)) return false;
    result.path = std::move(path);
    return true;
  };
  if ((simplified.size() >= 2 && finish(std::move(simplified))) || finish(std::move(raw))) {
    result.success = true;
    result.planning_time_s = secondsSince(t0);
    return result;
  }
  std::string why =
      "planned path failed re-validation at check_step_rad " + detail::formatNumber(options.check_step_rad);
  if (clearance > 0.0) {
    why += " or its certificate of ";
    why += detail::formatNumber(0.5 * clearance * 1e3);
    why += " mm clearance";
  }
  return fail(why);
}

}  // namespace twinsert::planning
