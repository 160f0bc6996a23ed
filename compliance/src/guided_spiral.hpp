// The guided strategy's sliding search: the Archimedean spiral at guided_search_speed_mps under the
// preload, slowed to a crawl while the lateral force is beyond what friction can give (the part
// caught on the hole's edge, pushed towards the hole by the wall), and the lateral admittance
// following the part of the force beyond that friction bound.
#pragma once

#include "guided_path.hpp"

namespace twinsert::compliance::detail {

class GuidedSpiral final : public GuidedPathSearch {
 public:
  using GuidedPathSearch::GuidedPathSearch;

 private:
  bool stepOn(const SearchCycle& c, Eigen::Vector3d& p_cmd) override;
};

}  // namespace twinsert::compliance::detail
