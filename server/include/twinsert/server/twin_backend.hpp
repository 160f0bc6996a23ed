// The Bullet twin as a server backend: ground truth in cell.state, scene.reset with a seed, error
// injection and an optional test scenario. Built only when twin/ is part of the build.
#pragma once

#include <memory>

#include "twinsert/server/backend.hpp"

namespace twinsert::server {

// control_period_s is the twin's control period: 0.008 s (CB3, 125 Hz, the default) or 0.002 s
// (e-Series, 500 Hz); it must be a whole number of the twin's 1 ms physics steps. scene.reset keeps it.
std::unique_ptr<Backend> makeTwinBackend(const core::CellDescription& cell, double control_period_s = 0.008);

}  // namespace twinsert::server
