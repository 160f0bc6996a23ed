// The backend the server hosts: a core::Cell plus what only some backends offer (ground truth,
// scene reset). The control-loop thread is the only caller once the server runs.
#pragma once

#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "twinsert/core/cell.hpp"
#include "twinsert/core/cell_interface.hpp"
#include "twinsert/planning/plan.hpp"
#include "twinsert/protocol/jsonrpc.hpp"

namespace twinsert::server {

struct PartPose {
  std::string name;
  core::Pose T_world_part = core::Pose::Identity();
};

// Where an assembly's mating part is against a reference pose of it (pre-assembly, or fully
// assembled), both in the assembly part's frame: the twin's ground truth.
struct MatingError {
  double axial_m = 0.0;    // along the insertion axis; positive: short of the reference
  double lateral_m = 0.0;  // across the insertion axis
  double angle_rad = 0.0;  // the rotation between the two
};

// The error of the mating part (true pose T_world_mating) against T_assembly_mating_reference,
// with the insertion direction in the assembly part's frame (normalised here).
MatingError matingError(const core::Pose& T_world_assembly, const core::Pose& T_world_mating,
                        const core::Pose& T_assembly_mating_reference, const Eigen::Vector3d& direction_assembly);

// Ground truth of the scene's assembly (twin): the mating part against its pre-assembly and its
// assembled pose, and whether it counts as mated (the twin's insertion verdict: depth and fits).
struct MatingTruth {
  MatingError from_preassembly;
  MatingError from_assembled;
  bool mated = false;
};

class Backend {
 public:
  virtual ~Backend() = default;
  virtual std::string kind() const = 0;  // "mock", "twin", "ur"
  virtual core::Cell& cell() = 0;
  virtual const core::CellDescription& description() const = 0;

  virtual bool hasGroundTruth() const { return false; }
  // True part poses (twin only). Fills `out`, reusing its storage.
  virtual void truePartPoses(std::vector<PartPose>& out) const { out.clear(); }
  // Names of the parts in the scene, for cell.describe.
  virtual std::vector<std::string> partNames() const { return {}; }

  // Where the backend can tell (the twin knows the parts' true poses), why an insertion of
  // `assembly`'s mating part cannot start now: e.g. the part is not at its pre-assembly pose over
  // the assembly part. nullopt when it can start, or when the backend cannot tell.
  virtual std::optional<std::string> insertionStartError(const std::string& assembly) const {
    (void)assembly;
    return std::nullopt;
  }

  // Where the backend has ground truth and the scene holds `assembly`'s two parts (scene.reset
  // scenario table or insertion): the mating part against its pre-assembly and assembled poses.
  // nullopt otherwise.
  virtual std::optional<MatingTruth> trueMating(const std::string& assembly) const {
    (void)assembly;
    return std::nullopt;
  }

  // True for a backend whose waitForNextCycle() blocks on its own controller's clock (the
  // physical cell): the control loop then adds no pacing of its own.
  virtual bool pacedByCell() const { return false; }
  // Per-arm connection state for server.info and cell.describe (thread-safe); null where a backend
  // has no connections (twin, mock).
  virtual protocol::Json connections() const { return nullptr; }
  // Start-up (cell.startup): power on, brake release, program. `arm` -1 means all. Called on the
  // loop thread; returns at once. Throws ProtocolError NotSupported by default.
  virtual void requestStartup(int arm);
  struct StartupProgress {
    bool finished = true;  // no start-up running or asked for
    bool ready = true;     // the arm takes commands
    std::string reason;    // why not, when finished and not ready
  };
  // Thread-safe.
  virtual StartupProgress startupProgress(int arm) const {
    (void)arm;
    return {};
  }

  // A reason to stop the running job that the backend sees and the job does not (mirror mode's
  // divergence between the real cell and the twin). Checked every cycle on the loop thread.
  struct JobFault {
    std::string reason;   // result.reason, e.g. "mirror_divergence"
    std::string message;  // what diverged, by how much
  };
  virtual std::optional<JobFault> jobFault() { return std::nullopt; }
  // Checks a planned motion step before its first command is sent. A check may take several
  // cycles (it is given a slice of each so that the loop keeps its period): `pending` asks to be
  // called again next cycle with the same step, the arms holding meanwhile. Loop thread.
  struct MotionVerdict {
    bool pending = false;
    std::optional<std::string> refusal;  // why the motion may not run (the colliding pair)
  };
  virtual MotionVerdict checkMotion(int step_index, const planning::PlanStep& step) {
    (void)step_index;
    (void)step;
    return {};
  }
  // Backend-specific state for cell.state (mirror mode's divergence); null when there is none.
  // Loop thread (published with the snapshot).
  virtual protocol::Json extraState() const { return nullptr; }

  virtual bool supportsReset() const { return false; }
  // Rebuilds the scene from validated `params`; returns a summary. Throws ProtocolError
  // (NotSupported by default, InvalidParams for bad settings).
  virtual protocol::Json reset(const protocol::ParamReader& params);
};

// Backend kinds this build offers, in order of preference (the first is the default).
std::vector<std::string> availableBackends();

// Throws std::invalid_argument naming the kind and the ones available.
std::unique_ptr<Backend> makeBackend(const std::string& kind, const core::CellDescription& cell);

}  // namespace twinsert::server
