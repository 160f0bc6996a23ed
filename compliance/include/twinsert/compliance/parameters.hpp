// The tunable insertion parameters by name, with the ranges that are physically sensible for a
// UR3 with an FT300 (±300 N) — not the defaults. One table for every front end: the server's
// `insert` overrides, the trial tool's --param, per-assembly parameter files.
#pragma once

#include <string>
#include <vector>

#include "twinsert/compliance/insertion.hpp"

namespace twinsert::compliance {

struct NumericParameterInfo {
  const char* name;
  double InsertionParameters::*member;
  double min, max;
};

// Every numeric parameter of InsertionParameters.
const std::vector<NumericParameterInfo>& numericInsertionParameters();
// The numeric parameter called `name`, or nullptr.
const NumericParameterInfo* findNumericInsertionParameter(const std::string& name);
// The parameters that take one of a few names: "strategy" (paper, guided), "impedance_law"
// (paper, spring_to_start), and the recipe's pieces "approach" (auto, linear, guarded), "search"
// (auto, paper_spiral, guided_spiral, hop) and "insertion" (auto, impedance, guided_seating).
struct ChoiceParameterInfo {
  const char* name;
  std::vector<std::string> choices;
};
const std::vector<ChoiceParameterInfo>& choiceInsertionParameters();
const ChoiceParameterInfo* findChoiceInsertionParameter(const std::string& name);
// The current value of a choice parameter as its name; a recipe piece as it runs (an Auto one as
// the strategy's). Throws std::invalid_argument for others.
std::string choiceInsertionParameter(const InsertionParameters& params, const std::string& name);

// "paper", "guided"; parseStrategy throws std::invalid_argument naming the known ones.
std::vector<std::string> strategyNames();
Strategy parseStrategy(const std::string& name);

// All names, numeric ones then the choice ones.
std::vector<std::string> insertionParameterNames();

// Sets one parameter from text: a number in range, or one of a choice parameter's names.
// Throws std::invalid_argument naming the parameter and why.
void setInsertionParameter(InsertionParameters& params, const std::string& name, const std::string& value);

// Per-assembly parameter files (assets/compliance/<assembly>.json):
//   {"format": "twinsert-compliance-1", "assembly": NAME, "description": TEXT,
//    "extends": PRESET,                                   // optional: presets/PRESET.json first
//    "parameters": {NAME: VALUE, ...},                    // every strategy
//    "strategies": {"paper": {NAME: VALUE, ...}, ...}}    // only for that strategy
// VALUE is a number for numeric parameters, a string for choice ones. The preset (a file of the
// same format, in `preset_dir`, that extends nothing) is applied first, as a whole; then the
// file's "parameters"; then its section of `strategy` (or, when empty, of the strategy already
// selected). Every key and value is checked against the table; errors throw std::invalid_argument
// naming the file, the key and the reason. A preset name is a plain word, never a path.
void applyInsertionParameterText(InsertionParameters& params, const std::string& json_text, const std::string& source,
                                 const std::string& strategy = "", const std::string& preset_dir = "");
// The file's presets are read from presets/ beside it.
void applyInsertionParameterFile(InsertionParameters& params, const std::string& path,
                                 const std::string& strategy = "");
// The file for `assembly` under `dir` (dir/<assembly>.json), or "" when there is none.
std::string insertionParameterFileFor(const std::string& dir, const std::string& assembly);

}  // namespace twinsert::compliance
