#include "twinsert/server/insert_request.hpp"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "twinsert/compliance/parameters.hpp"
#include "twinsert/core/part_model.hpp"

namespace twinsert::server {

using protocol::ErrorCode;
using protocol::Json;
using protocol::ParamReader;
using protocol::ProtocolError;

namespace {

// What an assembly of the part library says about the insertion goal.
struct AssemblyGoal {
  std::optional<double> insertion_depth_m, approach_distance_m, depth_tolerance_m;
};

AssemblyGoal readAssemblyGoal(const std::string& dir) {
  core::AssemblyModel a;
  try {
    a = core::loadAssembly(dir);
  } catch (const std::exception& e) {
    throw ProtocolError(ErrorCode::InternalError, std::string("cannot load assembly: ") + e.what());
  }
  AssemblyGoal g;
  g.insertion_depth_m = a.insertion_depth;
  // The insertion starts at the pre-assembly pose: the entry surface is the back-off minus the depth.
  g.approach_distance_m = a.pre_assembly_offset - a.insertion_depth;
  if (a.mating.success_tolerance.axial > 0) g.depth_tolerance_m = a.mating.success_tolerance.axial;
  return g;
}

}  // namespace

std::vector<std::string> listAssemblyNames(const std::string& parts_dir) {
  std::error_code ec;
  if (!std::filesystem::is_directory(parts_dir, ec)) return {};
  return core::listAssemblies(parts_dir);
}

std::string knownAssemblyDirectory(const std::string& parts_dir, const std::string& name, const std::string& field) {
  const auto names = listAssemblyNames(parts_dir);
  if (std::find(names.begin(), names.end(), name) != names.end()) return parts_dir + "/" + name;
  std::string list;
  for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
  throw ProtocolError(ErrorCode::NotFound,
                      "unknown assembly '" + protocol::brief(name) +
                          "' (available: " + (list.empty() ? std::string("none") : list) + ")",
                      Json{{"field", field}});
}

std::vector<std::string> insertionParameterNames() { return compliance::insertionParameterNames(); }

Json insertionGoalToJson(const compliance::InsertionGoal& goal) {
  const Eigen::Vector3d& d = goal.insertion_direction_world;
  return Json{{"direction", {d.x(), d.y(), d.z()}},
              {"approach_distance_m", goal.approach_distance_m},
              {"insertion_depth_m", goal.insertion_depth_m},
              {"depth_tolerance_m", goal.depth_tolerance_m}};
}

Json insertionParametersToJson(const compliance::InsertionParameters& p) {
  Json j = Json::object();
  for (const auto& n : compliance::numericInsertionParameters()) j[n.name] = p.*(n.member);
  for (const auto& c : compliance::choiceInsertionParameters())
    j[c.name] = compliance::choiceInsertionParameter(p, c.name);
  return j;
}

InsertSpec parseInsertRequest(const ParamReader& params, const core::CellDescription& cell,
                              const std::string& parts_dir) {
  params.allowOnly({"arm", "assembly", "strategy", "goal", "parameters"});
  InsertSpec spec;
  spec.arm = params.string("arm");
  spec.arm_index = cell.armIndex(spec.arm);
  if (spec.arm_index < 0) {
    std::string names;
    for (const auto& a : cell.arms) names += (names.empty() ? "" : ", ") + a.name;
    // Appended piece by piece: GCC 12 warns falsely (-Wrestrict) on `"literal" + std::string`.
    std::string why = "'";
    why += protocol::brief(spec.arm);
    why += "' is not an arm of this cell (arms: " + names + ")";
    params.fail("arm", why);
  }
  // The strategy: a name from compliance's parameter table (also settable as parameters.strategy).
  std::string strategy;
  if (auto st = params.optionalString("strategy")) {
    try {
      spec.parameters.strategy = compliance::parseStrategy(*st);
    } catch (const std::invalid_argument& e) {
      params.fail("strategy", protocol::brief(e.what(), 200));
    }
    strategy = *st;
  } else if (auto p = params.optionalObject("parameters"); p && p->has("strategy")) {
    strategy = p->string("strategy");
    try {
      (void)compliance::parseStrategy(strategy);  // named against its field, before any file uses it
    } catch (const std::invalid_argument& e) {
      p->fail("strategy", protocol::brief(e.what(), 200));
    }
  }

  AssemblyGoal from_assembly;
  if (auto assembly = params.optionalString("assembly")) {
    const std::string dir = knownAssemblyDirectory(parts_dir, *assembly, params.fieldPath("assembly"));
    spec.assembly = *assembly;
    from_assembly = readAssemblyGoal(dir);
    // The assembly's tuned parameters (assets/compliance/<assembly>.json beside the parts folder),
    // under the request's own "parameters".
    const std::string file = compliance::insertionParameterFileFor(
        (std::filesystem::path(parts_dir).lexically_normal().parent_path() / "compliance").string(), *assembly);
    if (!file.empty()) {
      try {
        compliance::applyInsertionParameterFile(spec.parameters, file, strategy);
      } catch (const std::invalid_argument& e) {
        throw ProtocolError(ErrorCode::InternalError, std::string("bad assembly parameter file: ") + e.what());
      }
    }
  }

  compliance::InsertionGoal& goal = spec.goal;
  std::optional<ParamReader> g = params.optionalObject("goal");
  if (g) g->allowOnly({"direction", "approach_distance_m", "insertion_depth_m", "depth_tolerance_m"});
  if (g && g->has("direction")) {
    const std::vector<double> d = g->numberArray("direction", 3, -1e6, 1e6);
    const Eigen::Vector3d v(d[0], d[1], d[2]);
    // stableNorm: [1e200, 1e200, 0] would overflow norm() and normalise to zero.
    const double length = v.stableNorm();
    if (!(length >= 1e-6)) g->fail("direction", "must be a non-zero vector (a world-frame direction)");
    goal.insertion_direction_world = v / length;
  }
  auto pick = [&](const char* key, std::optional<double> fallback, double min, double max) -> double {
    if (g) {
      if (auto v = g->optionalNumber(key, min, max)) return *v;
    }
    if (fallback) return *fallback;
    throw ProtocolError(ErrorCode::InvalidParams,
                        params.fieldPath("goal") + "." + key + " is required" +
                            (spec.assembly.empty() ? " (no assembly given)"
                                                   : " (assembly '" + spec.assembly + "' does not provide it)"));
  };
  goal.approach_distance_m = pick("approach_distance_m", from_assembly.approach_distance_m, 0.0, 0.2);
  goal.insertion_depth_m = pick("insertion_depth_m", from_assembly.insertion_depth_m, 1e-4, 0.2);
  goal.depth_tolerance_m =
      pick("depth_tolerance_m", from_assembly.depth_tolerance_m.value_or(goal.depth_tolerance_m), 1e-6, 0.02);

  if (auto p = params.optionalObject("parameters")) {
    for (const auto& [key, value] : p->json().items()) {
      const compliance::NumericParameterInfo* n = compliance::findNumericInsertionParameter(key);
      if (n != nullptr) {
        spec.parameters.*(n->member) = p->number(key, n->min, n->max);
      } else if (compliance::findChoiceInsertionParameter(key) != nullptr) {
        const std::string text = p->string(key);
        try {
          compliance::setInsertionParameter(spec.parameters, key, text);
        } catch (const std::invalid_argument& e) {
          p->fail(key, protocol::brief(e.what(), 200));
        }
        if (key == "strategy" && params.has("strategy") && text != strategy)
          p->fail(key, "'" + protocol::brief(text) + "' contradicts " + params.fieldPath("strategy") + " '" +
                           protocol::brief(strategy) + "'");
      } else {
        std::string names;
        for (const auto& s : insertionParameterNames()) names += (names.empty() ? "" : ", ") + s;
        p->fail(key, "is not an insertion parameter (known: " + names + ")");
      }
    }
  }

  // The controller's own consistency checks (e.g. release force above contact force), reported
  // now rather than when the job starts.
  const core::ArmDescription& arm = cell.arms[static_cast<std::size_t>(spec.arm_index)];
  try {
    compliance::InsertionController probe(arm.kinematics(), arm.T_flange_tcp.inverse() * arm.T_flange_sensor,
                                          spec.parameters, spec.goal, 0.008);
  } catch (const std::invalid_argument& e) {
    // The controller checks goal and parameters together; name the one its message is about.
    const std::string what = e.what();
    const bool about_goal = what.rfind("insertion goal", 0) == 0 || what.rfind("insertion direction", 0) == 0;
    const std::string field = params.fieldPath(about_goal ? "goal" : "parameters");
    throw ProtocolError(ErrorCode::InvalidParams, field + ": " + what, Json{{"field", field}});
  }
  return spec;
}

}  // namespace twinsert::server
