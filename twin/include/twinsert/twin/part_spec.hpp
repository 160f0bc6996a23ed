// PartSpec from the part library's model (core/part_model.hpp): the compound of convex pieces and
// the mass properties computed from the mesh.
#pragma once

#include <algorithm>

#include "twinsert/core/part_model.hpp"
#include "twinsert/twin/twin_cell.hpp"

namespace twinsert::twin {

// fixed: the part is bolted down (a static body), as the assembly object is in a fixture.
// The collision margin is a fifth of the tightest radial clearance of the part's features (FACTS
// §5): a larger one rounds the entry edges by more than the fit allows. Parts without features
// keep the twin's default.
inline PartSpec partSpecFromModel(const core::PartModel& model, bool fixed) {
  PartSpec p;
  for (const auto& f : model.features) {
    if (f.diametral_clearance <= 0.0) continue;
    const double m = 0.2 * 0.5 * f.diametral_clearance;
    p.margin_m = p.margin_m > 0.0 ? std::min(p.margin_m, m) : m;
  }
  p.name = model.name;
  p.geometry = model.compound;
  p.mass_kg = fixed ? 0.0 : model.mass.mass;
  p.com_part = model.mass.center_of_mass;
  p.inertia_com = model.mass.inertia;
  p.features = model.features;
  p.piece_features = model.compound_features;
  return p;
}

}  // namespace twinsert::twin
