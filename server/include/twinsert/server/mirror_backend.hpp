// Mirror mode (docs/ur.md, "Mirror mode"): the physical cell drives, and a twin runs beside it.
//
// Every command goes to the real cell (UrCell). After each of its cycles the twin is set to the
// measured joints (servo targets equal to the measured q, so the twin's physics follow; a jump it
// cannot servo to is a reset at rest) and the measured gripper widths, and is stepped once: it
// runs at the real cell's clock. Then:
//  - every planned motion is checked against the twin's scene before its first command is sent
//    (the arms along the whole path, with the parts the twin's hands hold attached); a colliding
//    one is refused, naming the pair, and the job fails with reason "motion_refused";
//  - the divergence between real and twin (TCP position, wrist force after zeroing both) is in
//    cell.state's "mirror" section and so in the state event stream; beyond a threshold during a
//    job, the job fails with reason "mirror_divergence" and the arms stop.
// The twin's scene is set with scene.reset, as on the twin backend; its part poses are what
// `plan` and `assemble` use when a request gives none.
#pragma once

#include <memory>
#include <string>

#include "twinsert/server/backend.hpp"

namespace twinsert::server {

struct MirrorOptions {
  double max_tcp_divergence_m = 0.01;    // TCP position, real vs twin
  double max_force_divergence_n = 40.0;  // wrist force magnitude of the difference, N
  double path_check_step_rad = 0.02;     // joint-space spacing of the states checked along a motion
};

// Mirror mode on `real` (the ur backend) with a fresh twin at its control period. Throws
// std::invalid_argument when this build has no twin.
std::unique_ptr<Backend> makeMirror(std::unique_ptr<Backend> real, const core::CellDescription& cell,
                                    const std::string& parts_dir, const MirrorOptions& options);

// The mirror and the twin's scene: `real` is the UR backend. Throws std::invalid_argument for
// thresholds that are not positive and finite.
std::unique_ptr<Backend> makeMirroredBackend(std::unique_ptr<Backend> real, std::unique_ptr<Backend> twin,
                                             const std::string& parts_dir, const MirrorOptions& options);

}  // namespace twinsert::server
