// Validation of `insert` parameters into an InsertSpec: every name is checked (typos are errors
// that name the field), every number against its range, the goal against the assembly.
#pragma once

#include <string>
#include <vector>

#include "twinsert/core/cell.hpp"
#include "twinsert/protocol/jsonrpc.hpp"
#include "twinsert/server/jobs.hpp"

namespace twinsert::server {

// Assemblies under parts_dir (folders holding assembly.json), sorted; empty when none.
std::vector<std::string> listAssemblyNames(const std::string& parts_dir);

// The folder of a known assembly. A request's name is looked up in listAssemblyNames, never
// joined into a path as given: "../x", "a\0b" or a FIFO's name is simply unknown. Throws
// ProtocolError NotFound naming `field` and the assemblies there are (the name echoed bounded).
std::string knownAssemblyDirectory(const std::string& parts_dir, const std::string& name, const std::string& field);

// Names of the tunable InsertionParameters, as accepted in params.parameters.
std::vector<std::string> insertionParameterNames();

// Throws ProtocolError: InvalidParams naming the field, NotFound for an unknown arm or assembly.
InsertSpec parseInsertRequest(const protocol::ParamReader& params, const core::CellDescription& cell,
                              const std::string& parts_dir);

// InsertionParameters as JSON (defaults in cell.describe, effective values in job records).
protocol::Json insertionParametersToJson(const compliance::InsertionParameters& p);

// The goal an insertion runs with, as a job record's request.effective_goal: direction ([x,y,z],
// world), approach_distance_m, insertion_depth_m, depth_tolerance_m.
protocol::Json insertionGoalToJson(const compliance::InsertionGoal& goal);

}  // namespace twinsert::server
