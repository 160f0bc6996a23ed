// The paper's spiral search: Rodrigues points at a fixed angular step, each reached in
// spiral_step_time_s (or longer under spiral_max_path_speed_mps), with the search's compliance
// (search.hpp) and, where the parameters turn them on, the edge hold, the dip hold and yaw passes.
#pragma once

#include <memory>

#include "search.hpp"

namespace twinsert::compliance::detail {

class PaperSpiral final : public Search {
 public:
  // The spiral starts at the contact (frame.centre).
  PaperSpiral(const SearchFrame& frame, const InsertionParameters& params, YawCommand& yaw, double t);

  SearchStep step(const SearchCycle& c, Eigen::Vector3d& p_cmd) override;
  // Takes over at the current point with its offsets set to where the insertion left the command;
  // false where that offset leaves the search radius.
  bool resume(double t, const Eigen::Vector3d& p_cmd) override;
  // After spiral_resume_time_s where it is > 0; the paper's spiral does not resume.
  std::optional<double> falseFindHoldS() const override {
    if (params_.spiral_resume_time_s > 0.0) return params_.spiral_resume_time_s;
    return std::nullopt;
  }
  const SpiralPath* spiral() const override { return &spiral_; }
  long spiralIndex() const override { return index_; }

 private:
  // Time for the segment from point i to i+1: the step time, or longer where the path-speed cap asks.
  double stepTime(long i) const;

  SpiralPath spiral_;
  long index_ = 0;
  double clock_ = 0.0;  // time into the current segment, s
};

}  // namespace twinsert::compliance::detail
