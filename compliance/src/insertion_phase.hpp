// The insertion after a find (or after a contact already in the hole), to full depth: the paper's
// impedance law (PaperImpedance) or the guided seating (GuidedSeating). Both share this base: the
// end checks (full depth at the part's stop, over-travel past it, the seat against the bottom, the
// timeout) and the impedance filter with its speed cap; they differ in the force the law is fed,
// the feed-forward and the seat time. Then the Ease, before the release. Private to compliance/:
// the controller makes one at the find and decides on false finds.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <string>

#include "twinsert/compliance/insertion.hpp"

namespace twinsert::compliance::detail {

// Where the depth's zero comes from: a contact at the surface, or the nominal surface when the
// part was found already in the hole (no contact before it: AssumedFree; contact below the
// surface: AssumedInHole).
enum class SurfaceReference : int { Measured, AssumedFree, AssumedInHole };

struct InsertionCycle {
  double t = 0.0;                                   // s since the insertion's start
  double depth = 0.0;                               // measured travel along v past the surface, m
  double axial_force = 0.0;                         // the resistance along −v, N
  Eigen::Vector3d force = Eigen::Vector3d::Zero();  // contact force on the tool, world, N
};

struct InsertionCheck {
  enum class Kind { Inserting, Reached, Overtravel };
  Kind kind = Kind::Inserting;
  std::string message;
};

class Insertion {
 public:
  // From the command `origin` (world, m) at `t` and measured `depth`. `params` and `goal` outlive
  // the insertion; `v` is the unit insertion direction.
  Insertion(const Eigen::Vector3d& v, double dt_s, const InsertionParameters& params, const InsertionGoal& goal,
            SurfaceReference surface, const Eigen::Vector3d& origin, double t, double depth);
  virtual ~Insertion() = default;
  Insertion(const Insertion&) = delete;
  Insertion& operator=(const Insertion&) = delete;

  // The end checks, in order: full depth at the part's stop, over-travel past full depth (from an
  // assumed surface), then the seat (no progress under the push for the seat time, near depth).
  InsertionCheck check(const InsertionCycle& c);
  // Since when the part has made no progress under the push, s.
  double stalledSince() const { return seat_since_; }
  // Past impedance_timeout_s since the entry: jammed.
  bool timedOut(double t) const { return t - entered_t_ > params_.impedance_timeout_s; }
  // One cycle of the law: the command in `p_cmd` (world, m).
  void command(const InsertionCycle& c, Eigen::Vector3d& p_cmd);

 protected:
  virtual double seatTime() const = 0;
  // The force the law is fed (world, N); may move the feed-forward.
  virtual Eigen::Vector3d lawInput(const InsertionCycle& c) = 0;
  // Travel along v added to the law's output, m.
  virtual double feed() const { return 0.0; }

  const Eigen::Vector3d v_;
  const double dt_s_;
  const InsertionParameters& params_;
  const InsertionGoal& goal_;

 private:
  const SurfaceReference surface_;
  const Eigen::Vector3d origin_;
  const double entered_t_;
  ImpedanceFilter impedance_;
  double seat_depth_, seat_since_;
};

// The paper's law: the push along v plus the contact force beyond impedance_dead_band_n.
class PaperImpedance final : public Insertion {
 public:
  using Insertion::Insertion;

 private:
  double seatTime() const override { return params_.seat_time_s; }
  Eigen::Vector3d lawInput(const InsertionCycle& c) override;
};

// The guided seating: the paper's law with separate bands (the axial one as the paper's, the
// lateral one light, so the walls centre the part instead of carrying a preload), a feed-forward
// up to guided_insert_speed_mps while the part slides freely, and guided_seat_time_s.
class GuidedSeating final : public Insertion {
 public:
  using Insertion::Insertion;

 private:
  double seatTime() const override { return params_.guided_seat_time_s; }
  Eigen::Vector3d lawInput(const InsertionCycle& c) override;
  double feed() const override { return feed_; }

  double feed_ = 0.0;  // feed-forward travel along v since the entry, m
  bool feed_backed_off_ = false;
};

// The recipe's insertion. `kind` is resolved (not Auto).
std::unique_ptr<Insertion> makeInsertion(InsertionKind kind, const Eigen::Vector3d& v, double dt_s,
                                         const InsertionParameters& params, const InsertionGoal& goal,
                                         SurfaceReference surface, const Eigen::Vector3d& origin, double t,
                                         double depth);

// Before the release, beyond the paper: the push eases to ease_push_force_n for ease_time_s, so
// the hand lets go of a part resting on its stop rather than of one pressed in by the full push.
class Ease {
 public:
  Ease(const Eigen::Vector3d& v, double dt_s, const InsertionParameters& params, double t)
      : v_(v), dt_s_(dt_s), params_(params), since_(t) {}
  // One cycle: true once the dwell is over (the command then stays); else eases `p_cmd`.
  bool step(double t, double axial_force, Eigen::Vector3d& p_cmd) const;

 private:
  const Eigen::Vector3d v_;
  const double dt_s_;
  const InsertionParameters& params_;
  const double since_;
};

}  // namespace twinsert::compliance::detail
