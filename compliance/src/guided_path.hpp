// What the two guided searches share (GuidedSpiral slides, HopSearch hops): an Archimedean spiral
// r = r0 + guided_pitch_m θ / 2π about the contact, followed at a constant path speed (the paper's
// fixed angular step makes the path speed grow with the radius: 27 mm/s at 3 mm), the find, radius
// and timeout checks in that order, and the return from a false find.
#pragma once

#include "search.hpp"

namespace twinsert::compliance::detail {

class GuidedPathSearch : public Search {
 public:
  GuidedPathSearch(const SearchFrame& frame, const InsertionParameters& params, YawCommand& yaw, double t);

  // The find, the radius (then the next yaw pass) and the timeout, then stepOn().
  SearchStep step(const SearchCycle& c, Eigen::Vector3d& p_cmd) final;
  // The offsets take over where the insertion left the command: no jump; always possible.
  bool resume(double t, const Eigen::Vector3d& p_cmd) override;
  // Always resumes, after guided_resume_time_s.
  std::optional<double> falseFindHoldS() const override { return params_.guided_resume_time_s; }

 protected:
  // One cycle after the checks; true for a find made in it (the command then stays as it was).
  virtual bool stepOn(const SearchCycle& c, Eigen::Vector3d& p_cmd) = 0;
  // The time the search's timeout counts from.
  virtual double timeoutFrom() const { return entered_t_; }
  // A new yaw pass starts from the centre.
  virtual void startPass() {
    theta_ = 0.0;
    radius_ = 0.0;
  }

  // The spiral's point at (theta_, radius_).
  Eigen::Vector3d point() const;
  // Moves `ds_m` along the spiral (dθ = ds / sqrt(r² + b²), b = pitch / 2π).
  void advance(double ds_m);

  Eigen::Vector3d u_;  // the spiral's start direction in the plane
  double theta_ = 0.0, radius_ = 0.0;
};

}  // namespace twinsert::compliance::detail
