// Narrow phase for pairs of convex hulls (private to the twin): Bullet's GJK contact generation with
// a per-pair separating-axis cull in front of it. See convex_pair_algorithm.cpp.
#pragma once

#include <btBulletCollisionCommon.h>

namespace twinsert::twin::detail {

// Creates SeparatingAxisHullAlgorithm instances; register it on a dispatcher for hull-hull pairs
// with registerHullPairAlgorithm. Must outlive the dispatcher's algorithms.
class SeparatingAxisHullCreateFunc : public btCollisionAlgorithmCreateFunc {
 public:
  explicit SeparatingAxisHullCreateFunc(btConvexPenetrationDepthSolver* pd_solver) : pd_solver_(pd_solver) {}
  btCollisionAlgorithm* CreateCollisionAlgorithm(btCollisionAlgorithmConstructionInfo& ci,
                                                 const btCollisionObjectWrapper* body0,
                                                 const btCollisionObjectWrapper* body1) override;

 private:
  btConvexPenetrationDepthSolver* pd_solver_;
};

// Routes contact generation of every convex hull pair (btConvexHullShape and the twin's climbing
// hulls, any order) through the create function.
void registerHullPairAlgorithm(btCollisionDispatcher& dispatcher, SeparatingAxisHullCreateFunc& create);

}  // namespace twinsert::twin::detail
