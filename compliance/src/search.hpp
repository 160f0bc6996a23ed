// The hole searches of an insertion, from the first contact to a find: one class per search behind
// one interface (PaperSpiral, GuidedSpiral, HopSearch), sharing the search's compliance in this
// base: the axial preload's admittance, the lateral admittance and its bound, the wedge back-off,
// the running height and its dips, and the yaw passes with their glide back to the centre. Private
// to compliance/: the controller (insertion.cpp) makes one at the contact, the recipe's, and
// enforces the safety limits around it.
#pragma once

#include <optional>

#include <Eigen/Core>
#include <memory>
#include <string>

#include "twinsert/compliance/insertion.hpp"
#include "yaw_command.hpp"

namespace twinsert::compliance::detail {

// What a search is set in, fixed for the insertion.
struct SearchFrame {
  Eigen::Vector3d v;        // insertion direction, unit, world frame
  Eigen::Vector3d p_start;  // TCP at the insertion's start (pre-assembly), world, m
  Eigen::Vector3d centre;   // TCP at the first contact: the search's centre, world, m
  double dt_s = 0.008;      // control period
};

// One cycle's measurements, as the controller computed them.
struct SearchCycle {
  double t = 0.0;                                   // s since the insertion's start
  Eigen::Vector3d p = Eigen::Vector3d::Zero();      // measured TCP, world, m
  double depth = 0.0;                               // measured travel along v past the contact, m
  double axial_force = 0.0;                         // the resistance along −v, N
  Eigen::Vector3d force = Eigen::Vector3d::Zero();  // contact force on the tool, world, N
};

// What a search's cycle ended in. Searching: the command was written. The others leave it as it
// was: Found goes on to the insertion, the failures to the controller's abort with `message`.
struct SearchStep {
  enum class Kind { Searching, Found, HoleNotFound, TimedOut };
  Kind kind = Kind::Searching;
  std::string message;
  double radius_m = 0.0;  // Found: the search's radius at the find
};

class Search {
 public:
  // `t`: the contact's time (s since the insertion's start). `params` and `yaw` outlive the search.
  Search(const SearchFrame& frame, const InsertionParameters& params, YawCommand& yaw, double t);
  virtual ~Search() = default;
  Search(const Search&) = delete;
  Search& operator=(const Search&) = delete;

  // One cycle. Searching: the command for this cycle in `p_cmd` (world, m).
  virtual SearchStep step(const SearchCycle& c, Eigen::Vector3d& p_cmd) = 0;
  // Back from the insertion after a false find, from the command `p_cmd` the insertion left, at
  // `t`. False where the search cannot take over without a jump (the insertion then goes on).
  virtual bool resume(double t, const Eigen::Vector3d& p_cmd) = 0;
  // The returns from false finds this search allows.
  virtual int maxResumes() const { return kMaxResumes; }
  // How long a find held without progress near the surface waits before it counts as false and
  // the search resumes, s; none: this search does not resume.
  virtual std::optional<double> falseFindHoldS() const = 0;
  // Before the yaw compliance each cycle: the running height and its dips (sliding searches).
  virtual void trackHeight(double t, double depth);

  bool dipped() const { return dipped_; }
  int passes() const { return passes_; }      // spiral passes run (more than one: yaw search)
  int backoffs() const { return backoffs_; }  // lifts off a wedge
  int resumes() const { return resumes_; }    // returns from false finds

  // The paper's spiral and its index, for tests of the Rodrigues law; null for the others.
  virtual const SpiralPath* spiral() const { return nullptr; }
  virtual long spiralIndex() const { return 0; }

 protected:
  static constexpr int kMaxResumes = 5;

  // The search's end: the force gone and the part sunk, or (hole_found_depth_m) sunk deep enough.
  bool holeFound(const SearchCycle& c) const;
  bool dipHold(double t) const;  // the search waits in a dip (spiral_dip_hold_s)
  // The axial admittance: keeps spiral_push_force_n, within its travel bounds.
  void holdPreload(double axial_force);
  // The lateral admittance: offset += gain × force × dt, at most spiral_lateral_max_speed_mps.
  void followLateralForce(double gain_mps_per_n, const Eigen::Vector3d& force_beyond_band);
  // Keeps the reference and the lateral offset together inside spiral_max_radius_m.
  void clampLateralOffset(const Eigen::Vector3d& reference);
  void backOffIfWedged(double force_norm);
  // One compliant cycle about `reference`: the wedge back-off, the preload, the lateral admittance
  // on the force beyond its band, the radius clamp; p_cmd is the reference plus both offsets.
  void complyAbout(const Eigen::Vector3d& reference, const SearchCycle& c, double gain_mps_per_n,
                   const Eigen::Vector3d& force_beyond_band, Eigen::Vector3d& p_cmd);
  // Starts the next yaw pass (the command glides back to the centre while the tool turns); false
  // when the angles are used up.
  bool nextYawPass(const Eigen::Vector3d& p_cmd);
  // Moves the glide's point towards `target` at kPassReturnSpeed; true once there.
  bool glideTowards(const Eigen::Vector3d& target);
  // One cycle of the glide to the next pass's start, the preload held.
  void glideStep(const Eigen::Vector3d& pass_start, double axial_force, Eigen::Vector3d& p_cmd);
  std::string passesText() const;  // " (N passes)" for the hole-not-found message
  void resumedAt(double t) {
    entered_t_ = t;
    ++resumes_;
  }

  static constexpr double kPassReturnSpeed = 0.005;  // m/s, below the spiral's capped path speed
  // A search caught on an edge crawls at this share of its pace (friction alone cannot hold it).
  static constexpr double kCaughtPaceShare = 0.2;

  const SearchFrame frame_;
  const InsertionParameters& params_;
  YawCommand& yaw_;
  double entered_t_;                                   // the search's (re)entry, s
  double axial_ = 0.0;                                 // preload offset along v, m
  Eigen::Vector3d lateral_ = Eigen::Vector3d::Zero();  // admittance offset in the plane, m
  double height_;                                      // running depth while not dipped (NaN: not yet measured), m
  double dip_since_ = -1.0;                            // when the current dip began; < 0: not in a dip
  bool dipped_ = false;
  bool pass_transition_ = false;  // gliding to the next pass's start
  Eigen::Vector3d transition_point_ = Eigen::Vector3d::Zero();

 private:
  bool backed_off_ = false;  // lifted off a wedge; rearmed once the force has fallen
  int passes_ = 1;
  int backoffs_ = 0;
  int resumes_ = 0;
};

// The recipe's search: PaperSpiral, GuidedSpiral or HopSearch. `kind` is resolved (not Auto).
std::unique_ptr<Search> makeSearch(SearchKind kind, const SearchFrame& frame, const InsertionParameters& params,
                                   YawCommand& yaw, double t);

}  // namespace twinsert::compliance::detail
