#include "twinsert/compliance/parameters.hpp"

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

namespace twinsert::compliance {

const std::vector<NumericParameterInfo>& numericInsertionParameters() {
  using P = InsertionParameters;
  static const std::vector<NumericParameterInfo> table = {
      {"approach_speed_mps", &P::approach_speed_mps, 1e-4, 0.1},
      {"contact_force_n", &P::contact_force_n, 0.5, 100.0},
      {"approach_overtravel_m", &P::approach_overtravel_m, 0.0, 0.05},
      {"surface_tolerance_m", &P::surface_tolerance_m, 0.0, 0.05},
      {"spiral_start_radius_m", &P::spiral_start_radius_m, 0.0, 0.01},
      {"spiral_pitch_m", &P::spiral_pitch_m, 1e-5, 0.01},
      {"spiral_delta_theta_rad", &P::spiral_delta_theta_rad, 1e-3, 1.6},
      {"spiral_step_time_s", &P::spiral_step_time_s, 1e-3, 1.0},
      {"spiral_max_path_speed_mps", &P::spiral_max_path_speed_mps, 0.0, 0.1},
      {"spiral_edge_ratio", &P::spiral_edge_ratio, 0.0, 5.0},
      {"spiral_dip_depth_m", &P::spiral_dip_depth_m, 1e-5, 0.005},
      {"spiral_dip_hold_s", &P::spiral_dip_hold_s, 0.0, 10.0},
      {"spiral_backoff_force_n", &P::spiral_backoff_force_n, 0.0, 300.0},
      {"spiral_backoff_m", &P::spiral_backoff_m, 0.0, 0.005},
      {"spiral_max_radius_m", &P::spiral_max_radius_m, 1e-4, 0.02},
      {"spiral_push_force_n", &P::spiral_push_force_n, 0.0, 100.0},
      {"spiral_admittance_mps_per_n", &P::spiral_admittance_mps_per_n, 0.0, 0.01},
      {"spiral_lateral_admittance_mps_per_n", &P::spiral_lateral_admittance_mps_per_n, 0.0, 0.01},
      {"spiral_lateral_dead_band_n", &P::spiral_lateral_dead_band_n, 0.0, 50.0},
      {"spiral_lateral_max_speed_mps", &P::spiral_lateral_max_speed_mps, 0.0, 0.1},
      {"spiral_release_force_n", &P::spiral_release_force_n, 0.0, 100.0},
      {"hole_found_drop_m", &P::hole_found_drop_m, 0.0, 0.01},
      {"hole_found_depth_m", &P::hole_found_depth_m, 0.0, 0.02},
      {"spiral_resume_time_s", &P::spiral_resume_time_s, 0.0, 10.0},
      {"impedance_mass", &P::impedance_mass, 1e-3, 100.0},
      {"impedance_damping", &P::impedance_damping, 0.0, 1e5},
      {"impedance_stiffness", &P::impedance_stiffness, 0.0, 1e5},
      {"impedance_push_force_n", &P::impedance_push_force_n, 0.0, 100.0},
      {"impedance_dead_band_n", &P::impedance_dead_band_n, 0.0, 50.0},
      {"impedance_max_speed_mps", &P::impedance_max_speed_mps, 1e-4, 0.25},
      {"seat_tolerance_m", &P::seat_tolerance_m, 0.0, 0.02},
      {"seat_time_s", &P::seat_time_s, 0.0, 10.0},
      {"ease_time_s", &P::ease_time_s, 0.0, 5.0},
      {"ease_push_force_n", &P::ease_push_force_n, 0.0, 100.0},
      {"yaw_admittance_radps_per_nm", &P::yaw_admittance_radps_per_nm, 0.0, 100.0},
      {"yaw_dead_band_nm", &P::yaw_dead_band_nm, 0.0, 5.0},
      {"yaw_max_rad", &P::yaw_max_rad, 0.0, 0.5},
      {"spiral_yaw_search_rad", &P::spiral_yaw_search_rad, 0.0, 0.3},
      {"spiral_yaw_step_rad", &P::spiral_yaw_step_rad, 0.001, 0.3},
      {"force_limit_n", &P::force_limit_n, 1.0, 300.0},
      {"torque_limit_nm", &P::torque_limit_nm, 0.1, 30.0},
      {"linear_timeout_s", &P::linear_timeout_s, 0.01, 600.0},
      {"spiral_timeout_s", &P::spiral_timeout_s, 0.01, 600.0},
      {"impedance_timeout_s", &P::impedance_timeout_s, 0.01, 600.0},
      {"retract_speed_mps", &P::retract_speed_mps, 1e-4, 0.1},
      {"retract_lateral_admittance_mps_per_n", &P::retract_lateral_admittance_mps_per_n, 0.0, 0.01},
      {"fast_approach_speed_mps", &P::fast_approach_speed_mps, 1e-4, 0.1},
      {"approach_slowdown_m", &P::approach_slowdown_m, 0.0, 0.05},
      {"guided_pitch_m", &P::guided_pitch_m, 1e-5, 0.01},
      {"guided_search_speed_mps", &P::guided_search_speed_mps, 1e-4, 0.05},
      {"guided_stall_force_n", &P::guided_stall_force_n, 0.0, 100.0},
      {"guided_edge_ratio", &P::guided_edge_ratio, 0.0, 10.0},
      {"guided_lateral_admittance_mps_per_n", &P::guided_lateral_admittance_mps_per_n, 0.0, 0.01},
      {"guided_insert_speed_mps", &P::guided_insert_speed_mps, 1e-4, 0.1},
      {"guided_slow_zone_m", &P::guided_slow_zone_m, 0.0, 0.05},
      {"guided_lateral_dead_band_n", &P::guided_lateral_dead_band_n, 0.0, 50.0},
      {"guided_seat_time_s", &P::guided_seat_time_s, 0.0, 10.0},
      {"guided_resume_time_s", &P::guided_resume_time_s, 0.01, 10.0},
      {"hop_lift_m", &P::hop_lift_m, 0.0, 0.005},
      {"hop_found_drop_m", &P::hop_found_drop_m, 1e-5, 0.005},
      {"hop_yaw_probe_rad", &P::hop_yaw_probe_rad, 0.0, 0.1},
  };
  return table;
}

const NumericParameterInfo* findNumericInsertionParameter(const std::string& name) {
  for (const NumericParameterInfo& p : numericInsertionParameters())
    if (name == p.name) return &p;
  return nullptr;
}

const std::vector<ChoiceParameterInfo>& choiceInsertionParameters() {
  static const std::vector<ChoiceParameterInfo> table = {
      {"strategy", {"paper", "guided"}},
      {"impedance_law", {"paper", "spring_to_start"}},
      {"approach", {"auto", "linear", "guarded"}},
      {"search", {"auto", "paper_spiral", "guided_spiral", "hop"}},
      {"insertion", {"auto", "impedance", "guided_seating"}},
  };
  return table;
}

const ChoiceParameterInfo* findChoiceInsertionParameter(const std::string& name) {
  for (const ChoiceParameterInfo& c : choiceInsertionParameters())
    if (name == c.name) return &c;
  return nullptr;
}

namespace {

// One piece of the recipe by its parameter name; `value` is one of its choices (checked before).
void setRecipePiece(Recipe& recipe, const std::string& name, const std::string& value) {
  if (name == "approach") {
    for (ApproachKind k : {ApproachKind::Auto, ApproachKind::Linear, ApproachKind::Guarded})
      if (value == approachKindName(k)) recipe.approach = k;
  } else if (name == "search") {
    for (SearchKind k : {SearchKind::Auto, SearchKind::PaperSpiral, SearchKind::GuidedSpiral, SearchKind::Hop})
      if (value == searchKindName(k)) recipe.search = k;
  } else {
    for (InsertionKind k : {InsertionKind::Auto, InsertionKind::Impedance, InsertionKind::GuidedSeating})
      if (value == insertionKindName(k)) recipe.insertion = k;
  }
}

}  // namespace

std::vector<std::string> strategyNames() { return findChoiceInsertionParameter("strategy")->choices; }

Strategy parseStrategy(const std::string& name) {
  for (Strategy s : {Strategy::Paper, Strategy::Guided})
    if (name == strategyName(s)) return s;
  std::string known;
  for (const auto& n : strategyNames()) known += (known.empty() ? "" : ", ") + n;
  throw std::invalid_argument("strategy must be one of " + known + ", got '" + name + "'");
}

std::string choiceInsertionParameter(const InsertionParameters& params, const std::string& name) {
  if (name == "strategy") return strategyName(params.strategy);
  if (name == "impedance_law") return params.impedance_law == ImpedanceLaw::Paper ? "paper" : "spring_to_start";
  // The pieces as they run: an Auto one as the strategy's.
  const Recipe recipe = resolvedRecipe(params);
  if (name == "approach") return approachKindName(recipe.approach);
  if (name == "search") return searchKindName(recipe.search);
  if (name == "insertion") return insertionKindName(recipe.insertion);
  throw std::invalid_argument("'" + name + "' is not a choice insertion parameter");
}

std::vector<std::string> insertionParameterNames() {
  std::vector<std::string> names;
  for (const NumericParameterInfo& p : numericInsertionParameters()) names.emplace_back(p.name);
  for (const ChoiceParameterInfo& c : choiceInsertionParameters()) names.emplace_back(c.name);
  return names;
}

void setInsertionParameter(InsertionParameters& params, const std::string& name, const std::string& value) {
  if (const ChoiceParameterInfo* c = findChoiceInsertionParameter(name)) {
    if (std::find(c->choices.begin(), c->choices.end(), value) == c->choices.end()) {
      std::string known;
      for (const auto& n : c->choices) known += (known.empty() ? "" : " or ") + n;
      throw std::invalid_argument(name + " must be " + known + ", got '" + value + "'");
    }
    if (name == "strategy") {
      params.strategy = parseStrategy(value);
    } else if (name == "impedance_law") {
      params.impedance_law = value == "paper" ? ImpedanceLaw::Paper : ImpedanceLaw::SpringToStart;
    } else {
      setRecipePiece(params.recipe, name, value);
    }
    return;
  }
  const NumericParameterInfo* p = findNumericInsertionParameter(name);
  if (p == nullptr) {
    std::string names;
    for (const auto& n : insertionParameterNames()) names += (names.empty() ? "" : ", ") + n;
    throw std::invalid_argument("'" + name + "' is not an insertion parameter (known: " + names + ")");
  }
  char* end = nullptr;
  const double x = std::strtod(value.c_str(), &end);
  if (value.empty() || end == nullptr || *end != '\0')
    throw std::invalid_argument(name + " needs a number, got '" + value + "'");
  if (!(x >= p->min && x <= p->max))
    throw std::invalid_argument(name + " must be in [" + std::to_string(p->min) + ", " + std::to_string(p->max) +
                                "], got " + value);
  params.*(p->member) = x;
}

namespace {

// One JSON value as the text setInsertionParameter takes, checked for its kind.
std::string parameterValueText(const std::string& name, const nlohmann::json& v) {
  if (findChoiceInsertionParameter(name) != nullptr) {
    if (!v.is_string()) throw std::invalid_argument(name + " needs a string, got " + v.dump());
    return v.get<std::string>();
  }
  if (findNumericInsertionParameter(name) != nullptr) {
    if (!v.is_number()) throw std::invalid_argument(name + " needs a number, got " + v.dump());
    std::ostringstream os;
    os.precision(17);
    os << v.get<double>();
    return os.str();
  }
  return v.dump();  // an unknown name: setInsertionParameter names the known ones
}

void applyParameterObject(InsertionParameters& params, const nlohmann::json& obj, const std::string& where) {
  if (!obj.is_object()) throw std::invalid_argument(where + " must be an object");
  for (const auto& [key, value] : obj.items()) {
    try {
      setInsertionParameter(params, key, parameterValueText(key, value));
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(where + "." + key + ": " + e.what());
    }
  }
}

// The text of the file at `path`; throws std::invalid_argument(`why`) when it cannot be read.
std::string readParameterFile(const std::string& path, const std::string& why) {
  std::ifstream in(path);
  if (!in) throw std::invalid_argument(why);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// The preset a file names: `dir`/<name>.json, the name a plain word (never a path).
std::string presetPath(const nlohmann::json& name, const std::string& preset_dir, const std::string& source) {
  if (!name.is_string()) throw std::invalid_argument(source + ": extends must be a string");
  const std::string n = name.get<std::string>();
  const bool plain = !n.empty() && n.size() <= 64 && std::all_of(n.begin(), n.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_';
  });
  if (!plain)
    throw std::invalid_argument(source + ": extends: '" + n.substr(0, 64) +
                                "' is not a preset name (lower-case letters, digits, '_')");
  if (preset_dir.empty())
    throw std::invalid_argument(source + ": extends '" + n +
                                "': presets are read beside a parameter file only, and a preset extends nothing");
  return (std::filesystem::path(preset_dir) / (n + ".json")).string();
}

}  // namespace

void applyInsertionParameterText(InsertionParameters& params, const std::string& text, const std::string& source,
                                 const std::string& strategy, const std::string& preset_dir) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw std::invalid_argument(source + ": not valid JSON: " + e.what());
  }
  if (!j.is_object()) throw std::invalid_argument(source + ": must be a JSON object");
  for (const auto& [key, value] : j.items()) {
    if (key != "format" && key != "assembly" && key != "description" && key != "extends" && key != "parameters" &&
        key != "strategies")
      throw std::invalid_argument(source + ": unknown key '" + key +
                                  "' (known: format, assembly, description, extends, parameters, strategies)");
  }
  if (!j.contains("format") || j["format"] != "twinsert-compliance-1")
    throw std::invalid_argument(source + ": format must be \"twinsert-compliance-1\"");
  if (j.contains("assembly") && !j["assembly"].is_string())
    throw std::invalid_argument(source + ": assembly must be a string");
  if (j.contains("description") && !j["description"].is_string())
    throw std::invalid_argument(source + ": description must be a string");
  InsertionParameters out = params;  // all or nothing
  if (!strategy.empty()) out.strategy = parseStrategy(strategy);
  if (j.contains("extends")) {
    // The shared preset first, the file's own settings over it. One level: a preset extends nothing.
    const std::string path = presetPath(j["extends"], preset_dir, source);
    applyInsertionParameterText(out, readParameterFile(path, source + ": extends: cannot read the preset " + path),
                                path, strategy, "");
  }
  if (j.contains("parameters")) applyParameterObject(out, j["parameters"], source + ": parameters");
  if (j.contains("strategies")) {
    const nlohmann::json& st = j["strategies"];
    if (!st.is_object()) throw std::invalid_argument(source + ": strategies must be an object");
    const auto known = strategyNames();
    for (const auto& [name, section] : st.items()) {
      if (std::find(known.begin(), known.end(), name) == known.end())
        throw std::invalid_argument(source + ": strategies." + name + ": not a strategy (known: paper, guided)");
      if (section.contains("strategy"))
        throw std::invalid_argument(source + ": strategies." + name + ".strategy: not allowed inside a section");
    }
    const std::string chosen = strategy.empty() ? std::string(strategyName(out.strategy)) : strategy;
    if (!strategy.empty()) out.strategy = parseStrategy(strategy);  // over the file's "parameters"
    // Every section is checked, the chosen one applied.
    for (const auto& [name, section] : st.items()) {
      InsertionParameters probe = out;
      applyParameterObject(probe, section, source + ": strategies." + name);
      if (name == chosen) out = probe;
    }
  }
  params = out;
}

void applyInsertionParameterFile(InsertionParameters& params, const std::string& path, const std::string& strategy) {
  applyInsertionParameterText(params, readParameterFile(path, path + ": cannot read the parameter file"), path,
                              strategy, (std::filesystem::path(path).parent_path() / "presets").string());
}

std::string insertionParameterFileFor(const std::string& dir, const std::string& assembly) {
  std::error_code ec;
  const std::filesystem::path p = std::filesystem::path(dir) / (assembly + ".json");
  return std::filesystem::is_regular_file(p, ec) ? p.string() : std::string();
}

}  // namespace twinsert::compliance
