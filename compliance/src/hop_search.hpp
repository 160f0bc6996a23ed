// The hop search (search = hop, hop_lift_m > 0): instead of dragging the part over the face
// under the preload, it lifts the part hop_lift_m, moves it guided_pitch_m along the spiral in the
// air and lowers it until the contact force is back. A landing hop_found_drop_m or more below the
// face's running contact depth is a find. After a false find it first lands again on the same spot
// with the tool turned by ±hop_yaw_probe_rad, then ±2 × that.
#pragma once

#include "guided_path.hpp"

namespace twinsert::compliance::detail {

class HopSearch final : public GuidedPathSearch {
 public:
  using GuidedPathSearch::GuidedPathSearch;

  // Lifts off from here (to its lift above the face) and hops on, first back onto this spot turned
  // by the yaw probes.
  bool resume(double t, const Eigen::Vector3d& p_cmd) override;
  // Each find's yaw probes count; the timeout bounds the search in any case.
  int maxResumes() const override { return kMaxHopResumes; }
  // The hop search follows its face's height from its landings, not the sliding running height.
  void trackHeight(double, double) override {}

 private:
  static constexpr int kMaxHopResumes = 30;
  enum class Stage { Lift, Move, Descend };

  bool stepOn(const SearchCycle& c, Eigen::Vector3d& p_cmd) override;
  // The returns from false finds restart the phase's clock: the timeout counts from the start.
  double timeoutFrom() const override { return started_t_; }
  void startPass() override {
    GuidedPathSearch::startPass();
    moved_ = 0.0;  // in the air here (the radius grows only then): it stays there
  }
  // The next yaw probe at the current find, or back to the pass's angle and on along the spiral.
  void startYawProbe();
  void stepLift(double axial_force);
  // Along the spiral in the air (or to the next pass's start, or turning for a probe); moves the
  // spiral's `reference` point.
  void stepMove(Eigen::Vector3d& reference);
  // True when the landing was a find.
  bool stepDescend(const SearchCycle& c);

  const double started_t_ = entered_t_;
  Stage stage_ = Stage::Lift;
  double face_axial_ = 0.0;    // axial command offset of the last face contact, m
  double face_depth_ = 0.0;    // running measured depth of the face contacts, m
  double moved_ = 0.0;         // path length moved in this hop, m
  int probe_ = 0;              // yaw probes done at the current find (0: none pending)
  double probe_yaw_ = 0.0;     // the yaw at the find the probes turn from, rad
  double pass_yaw_ = 0.0;      // the pass's angle, restored after the probes, rad
  bool probing_ = false;       // this hop lands on the same spot, turned
  bool turn_pending_ = false;  // a turn to turn_target_ starts once in the air
  double turn_target_ = 0.0;
};

}  // namespace twinsert::compliance::detail
