// The built-in parts of the twin: a box, a square peg with a chamfered tip, and a blind square hole
// built from box staves (a concave static body as a compound of convex pieces). The server's square
// peg job, the insertion trials and the twin's tests use them.
#pragma once

#include "twinsert/twin/twin_cell.hpp"

namespace twinsert::twin {

// Solid box centred on its frame origin.
PartSpec makeBoxPart(const std::string& name, const Eigen::Vector3d& size, double mass_kg);

struct SquarePegHole {
  double peg_side = 0.010;  // m
  double peg_length = 0.040;
  double peg_chamfer = 0.001;        // 45° chamfer at the tip
  double peg_mass = 0.030;           // kg
  double radial_clearance = 0.0005;  // per side: hole side = peg side + 2 × clearance
  double hole_depth = 0.020;
  double block_side = 0.040;
  double floor_thickness = 0.005;

  double holeSide() const { return peg_side + 2.0 * radial_clearance; }
  double blockHeight() const { return floor_thickness + hole_depth; }
};

// Peg frame: origin at the centre of the tip face, z along the peg towards its top.
PartSpec makeSquarePeg(const std::string& name, const SquarePegHole& d);
// Hole block frame: origin at the centre of the block's bottom face, z up; the hole opens at
// z = blockHeight() and its floor is at z = floor_thickness. Static (mass 0).
PartSpec makeSquareHoleBlock(const std::string& name, const SquarePegHole& d);

}  // namespace twinsert::twin
