// The insertion's trace: one sample per control cycle, and its one format. A sample is
//   {"t", "phase", "p", "q", "p_cmd", "wrench", "force_world"}
// (s since the insertion's start; the phase's name; measured TCP position, m, and orientation,
// quaternion x y z w, world frame; commanded TCP position, m; the wrist wrench as read, N and N·m,
// sensor frame; its force in the world frame, N). The server's job.trace and its journal carry
// samples as JSON objects with these keys; the CSV export has one column per number, named after
// the key and the component (t, phase, p_x, p_y, p_z, q_x, ..., force_world_z).
#pragma once

#include <iosfwd>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "twinsert/core/cell_interface.hpp"

namespace twinsert::compliance {

enum class Phase { Idle, LinearSearch, SpiralSearch, Impedance, Retract, Succeeded, Failed, Stopped };

// "idle", "linear", "spiral", "impedance", "retract", "succeeded", "failed", "stopped".
const char* phaseName(Phase p);
// The phase called `name`, or nothing.
std::optional<Phase> parsePhase(std::string_view name);

struct TraceSample {
  double t_s;  // since the start of the insertion
  Phase phase;
  Eigen::Vector3d p_world_tcp;      // measured
  Eigen::Vector4d q_world_tcp;      // measured orientation, x y z w
  Eigen::Vector3d p_world_command;  // commanded TCP position
  core::Vector6d wrench_sensor;     // as read
  Eigen::Vector3d force_world;      // force part, rotated into the world frame
};

nlohmann::json traceSampleToJson(const TraceSample& s);
// Throws std::invalid_argument naming the key that is missing or malformed, or an unknown phase.
TraceSample traceSampleFromJson(const nlohmann::json& j);

// CSV with a header row (the columns above), one row per sample.
void writeTraceCsv(const std::vector<TraceSample>& trace, std::ostream& out);

}  // namespace twinsert::compliance
