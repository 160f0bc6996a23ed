#include "convex_pair_algorithm.hpp"

#include <BulletCollision/CollisionDispatch/btActivatingCollisionAlgorithm.h>
#include <BulletCollision/NarrowPhaseCollision/btGjkPairDetector.h>
#include <BulletCollision/NarrowPhaseCollision/btVoronoiSimplexSolver.h>

#include <algorithm>
#include <cmath>
#include <new>

namespace twinsert::twin::detail {

namespace {

// Contact generation for a pair of convex hulls. Bullet's btConvexConvexAlgorithm runs its GJK
// (btGjkPairDetector) on such a pair every step and puts the one point it reports into the pair's
// persistent manifold, then refreshes the manifold. Two things make that slow and inexact for
// millimetre parts:
//  - btVoronoiSimplexSolver's degeneracy tests are absolute (a tetrahedron whose signed volume is
//    under 1e-8 counts as flat; vertices within 1e-6 are equal), sized for metre-scale shapes. In
//    metres every simplex of a millimetre part is "degenerate", so GJK stops early with an
//    upper bound on the distance that can be off by micrometres to a millimetre, and then, as it
//    does for every degenerate exit within 1 mm, runs EPA as well.
//  - GJK starts from a fixed axis every step, even for the many pairs of a peg in a ring of hole
//    staves that are nowhere near touching.
// This algorithm runs the same GJK iteration (support points of the core shapes, Bullet's simplex
// solver for the closest point of the simplex) in millimetre coordinates, where those tolerances
// are sound, warm-started from the pair's last axis, and stops as soon as the answer is known:
//  - Apart: the separation along the axis (a lower bound on the distance) exceeds both margins +
//    the reach (the manifold's breaking threshold). Bullet drops points farther than that, so the
//    pair contributes nothing; the manifold is only refreshed, as Bullet would. Between steps the
//    bound is carried over without any support query while the relative motion of the two
//    pieces (bounded from their relative transform) has not used it up.
//  - Near: GJK converged (its upper and lower bounds within 1 nm or 1e-6 relative): the point
//    goes into the manifold exactly as Bullet's GJK reports one (normal from B to A, point on B's
//    surface, surface distance).
//  - anything else (the cores overlap, i.e. penetration deeper than the margins, or a degenerate
//    simplex): Bullet's own btGjkPairDetector with its EPA fallback, unchanged.
class SeparatingAxisHullAlgorithm final : public btActivatingCollisionAlgorithm {
 public:
  SeparatingAxisHullAlgorithm(const btCollisionAlgorithmConstructionInfo& ci, const btCollisionObjectWrapper* body0,
                              const btCollisionObjectWrapper* body1, btConvexPenetrationDepthSolver* pd_solver)
      : btActivatingCollisionAlgorithm(ci, body0, body1), pd_solver_(pd_solver) {}

  ~SeparatingAxisHullAlgorithm() override {
    if (manifold_) m_dispatcher->releaseManifold(manifold_);
  }

  void processCollision(const btCollisionObjectWrapper* body0, const btCollisionObjectWrapper* body1,
                        const btDispatcherInfo& info, btManifoldResult* out) override {
    if (!manifold_) manifold_ = m_dispatcher->getNewManifold(body0->getCollisionObject(), body1->getCollisionObject());
    out->setPersistentManifold(manifold_);
    const auto* a = static_cast<const btConvexShape*>(body0->getCollisionShape());
    const auto* b = static_cast<const btConvexShape*>(body1->getCollisionShape());
    const btTransform& ta = body0->getWorldTransform();
    const btTransform& tb = body1->getWorldTransform();
    const btScalar margins = a->getMarginNonVirtual() + b->getMarginNonVirtual();
    const btScalar reach = manifold_->getContactBreakingThreshold() + out->m_closestPointDistanceThreshold;
    Closest c;
    const Outcome o = closest(a, b, ta, tb, margins, reach, c);
    if (o == Outcome::Near) {
      // As Bullet's GJK reports it: the core point on B moved out by B's margin.
      out->addContactPoint(c.normal, c.on_b + c.normal * b->getMarginNonVirtual(), c.distance - margins);
    } else if (o == Outcome::Fallback) {
      btGjkPairDetector::ClosestPointInput input;
      input.m_maximumDistanceSquared = (margins + reach) * (margins + reach);
      input.m_transformA = ta;
      input.m_transformB = tb;
      btVoronoiSimplexSolver simplex;
      btGjkPairDetector gjk(a, b, &simplex, pd_solver_);
      gjk.getClosestPoints(input, *out, info.m_debugDraw);
    }
    out->refreshContactPoints();
  }

  btScalar calculateTimeOfImpact(btCollisionObject*, btCollisionObject*, const btDispatcherInfo&,
                                 btManifoldResult*) override {
    return 1.0;  // no continuous collision detection in the twin
  }

  void getAllContactManifolds(btManifoldArray& manifolds) override {
    if (manifold_) manifolds.push_back(manifold_);
  }

 private:
  enum class Outcome { Apart, Near, Fallback };
  struct Closest {
    btVector3 normal, on_b;  // unit, from B to A; B's closest core point (world)
    btScalar distance = 0;   // between the cores
  };

  Outcome closest(const btConvexShape* a, const btConvexShape* b, const btTransform& ta, const btTransform& tb,
                  btScalar margins, btScalar reach, Closest& c) {
    // B in A's frame. Since the last proof no point of B has moved relative to A by more than
    // |dR centre + dp| + |dR|_F radius (B's local box), and A's side of the separation along the
    // axis (fixed in A) is unchanged: while the old bound minus that still clears the reach, the
    // pair is apart.
    const btTransform rel = ta.inverseTimes(tb);
    if (!box_known_) {
      btVector3 lo, hi;
      btTransform identity;
      identity.setIdentity();
      b->getAabb(identity, lo, hi);
      box_centre_ = 0.5 * (lo + hi);
      box_radius_ = 0.5 * (hi - lo).length();
      box_known_ = true;
    }
    if (bound_valid_) {
      const btMatrix3x3 dr = rel.getBasis() - rel_at_bound_.getBasis();
      const btScalar dr_norm = std::sqrt(dr[0].length2() + dr[1].length2() + dr[2].length2());
      const btScalar moved =
          (dr * box_centre_ + (rel.getOrigin() - rel_at_bound_.getOrigin())).length() + dr_norm * box_radius_;
      if (bound_ - moved - margins > reach) return Outcome::Apart;
    }
    bound_valid_ = false;

    btVector3 v;  // search axis, from B to A
    if (has_axis_) {
      v = ta.getBasis() * axis_in_a_;
    } else {
      btVector3 lo_a, hi_a, lo_b, hi_b;
      a->getAabb(ta, lo_a, hi_a);
      b->getAabb(tb, lo_b, hi_b);
      v = 0.5 * (lo_a + hi_a - lo_b - hi_b);
      if (v.length2() < SIMD_EPSILON) v.setValue(0, 0, 1);
    }
    btVoronoiSimplexSolver simplex;
    simplex.reset();  // the constructor leaves it uninitialised
    for (int it = 0; it < kMaxIterations; ++it) {
      const btScalar len2 = v.length2();
      if (!(len2 > SIMD_EPSILON * SIMD_EPSILON)) return Outcome::Fallback;
      const btScalar len = std::sqrt(len2);
      const btVector3 n = v / len;
      axis_in_a_ = n * ta.getBasis();
      has_axis_ = true;
      const btVector3 pa = ta * a->localGetSupportVertexWithoutMarginNonVirtual(-n * ta.getBasis());
      const btVector3 qb = tb * b->localGetSupportVertexWithoutMarginNonVirtual(n * tb.getBasis());
      const btVector3 w = pa - qb;
      const btScalar lower = n.dot(w);  // separation of the cores along n (metres)
      if (lower - margins > reach) {
        bound_ = lower;
        rel_at_bound_ = rel;
        bound_valid_ = true;
        return Outcome::Apart;
      }
      if (it > 0) {
        const btScalar upper = len / kScale;  // distance of the simplex from the origin
        if (upper - lower <= std::max(kAbsTolerance, kRelTolerance * upper) || simplex.inSimplex(w * kScale)) {
          if (!(upper > 0.0)) return Outcome::Fallback;
          btVector3 on_a, on_b;
          simplex.compute_points(on_a, on_b);
          c.normal = n;
          c.on_b = on_b / kScale;
          c.distance = upper;
          return Outcome::Near;
        }
      }
      simplex.addVertex(w * kScale, pa * kScale, qb * kScale);
      if (!simplex.closest(v) || simplex.fullSimplex()) return Outcome::Fallback;  // degenerate or overlapping
    }
    return Outcome::Fallback;
  }

  static constexpr btScalar kScale = 1000.0;       // simplex coordinates in millimetres
  static constexpr btScalar kAbsTolerance = 1e-9;  // metres: GJK stops when its bounds are this close
  static constexpr btScalar kRelTolerance = 1e-6;  // or this close relative to the distance
  static constexpr int kMaxIterations = 32;

  btConvexPenetrationDepthSolver* pd_solver_;
  btPersistentManifold* manifold_ = nullptr;
  btVector3 axis_in_a_{0, 0, 0};  // last search axis, in A's frame
  bool has_axis_ = false;
  btTransform rel_at_bound_;  // B in A's frame when bound_ was proven
  btScalar bound_ = 0;        // lower bound on the core distance then
  bool bound_valid_ = false;
  btVector3 box_centre_{0, 0, 0};  // B's local box
  btScalar box_radius_ = 0;
  bool box_known_ = false;
};

}  // namespace

btCollisionAlgorithm* SeparatingAxisHullCreateFunc::CreateCollisionAlgorithm(btCollisionAlgorithmConstructionInfo& ci,
                                                                             const btCollisionObjectWrapper* body0,
                                                                             const btCollisionObjectWrapper* body1) {
  // Not from the dispatcher's pool (its cells are sized for Bullet's own algorithms); the
  // dispatcher frees memory outside its pool with btAlignedFree.
  void* mem = btAlignedAlloc(sizeof(SeparatingAxisHullAlgorithm), 16);
  return new (mem) SeparatingAxisHullAlgorithm(ci, body0, body1, pd_solver_);
}

void registerHullPairAlgorithm(btCollisionDispatcher& dispatcher, SeparatingAxisHullCreateFunc& create) {
  for (int t0 : {CONVEX_HULL_SHAPE_PROXYTYPE, CUSTOM_CONVEX_SHAPE_TYPE})
    for (int t1 : {CONVEX_HULL_SHAPE_PROXYTYPE, CUSTOM_CONVEX_SHAPE_TYPE})
      dispatcher.registerCollisionCreateFunc(t0, t1, &create);
}

}  // namespace twinsert::twin::detail
