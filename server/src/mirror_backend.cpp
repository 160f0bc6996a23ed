#include "twinsert/server/mirror_backend.hpp"

#include <chrono>
#include <cmath>
#include <map>
#include <stdexcept>

#include "twinsert/core/part_model.hpp"
#include "twinsert/planning/collision_world.hpp"
#include "twinsert/server/insert_request.hpp"
#include "twinsert/twin/twin_cell.hpp"

namespace twinsert::server {

namespace {

using protocol::Json;
using Clock = std::chrono::steady_clock;

// Checks a JointMotion against the twin's scene in slices of wall time, so that the control loop
// keeps its period: the collision world is brought to the twin's state (parts at their true poses,
// held parts attached, the other arm where it is), then the path is checked state by state.
// LinearMove steps (approach, lift, place) are not checked: their ends touch parts and the table
// by design, and the planner made them short and straight.
class MotionGuard {
 public:
  MotionGuard(const core::CellDescription& cell, std::string parts_dir, double step_rad)
      : world_(cell), parts_dir_(std::move(parts_dir)), step_rad_(step_rad) {}

  Backend::MotionVerdict check(int index, const planning::PlanStep& step, const twin::TwinCell& twin,
                               const std::vector<std::string>& part_names, double budget_s) {
    if (step.kind != planning::StepKind::JointMotion) return {};
    const auto deadline = Clock::now() + std::chrono::duration<double>(budget_s);
    if (index != index_) begin(index, step, twin, part_names);
    while (next_ + 1 < samples_.size()) {
      const planning::SegmentCheckResult r =
          world_.checkArmSegment(step.arm, samples_[next_], samples_[next_ + 1], step_rad_);
      if (!r.collision_free) {
        index_ = -1;
        return {false, "the motion collides in the twin's scene: " + r.pair.object_a + " with " + r.pair.object_b};
      }
      ++next_;
      if (Clock::now() > deadline && next_ + 1 < samples_.size()) return {true, std::nullopt};
    }
    index_ = -1;
    return {};
  }

 private:
  void begin(int index, const planning::PlanStep& step, const twin::TwinCell& twin,
             const std::vector<std::string>& part_names) {
    index_ = index;
    next_ = 0;
    for (std::size_t i = 0; i < part_names.size(); ++i) {
      const std::string& name = part_names[i];
      if (!world_.hasPart(name)) {
        const auto* pieces = geometry(name);
        if (!pieces) continue;  // not a library part (test blocks): not checked
        world_.addPart(name, *pieces, twin.truePartPose(static_cast<int>(i)));
      }
      if (world_.attachedArm(name)) world_.detachPart(name);
      world_.setPartPose(name, twin.truePartPose(static_cast<int>(i)));
    }
    const auto arms = world_.armNames();
    for (std::size_t a = 0; a < arms.size(); ++a) {
      const core::ArmState s = twin.read(static_cast<int>(a));
      world_.setArmJoints(arms[a], s.q);
      world_.setJawWidth(arms[a], s.gripper_width_m);
      if (const auto held = twin.heldPart(static_cast<int>(a))) {
        const std::string& name = part_names.at(static_cast<std::size_t>(*held));
        if (world_.hasPart(name))
          world_.attachPart(name, arms[a], world_.tcpPose(arms[a]).inverse() * twin.truePartPose(*held));
      }
    }
    // States of the trajectory no further apart than 0.1 rad; checkArmSegment fills in between.
    samples_.clear();
    const double duration = step.trajectory.duration();
    core::Joint6 last = step.positionAt(0.0);
    samples_.push_back(last);
    const double dt = std::max(1e-3, duration / 2000.0);
    for (double t = dt; t < duration + dt; t += dt) {
      const core::Joint6 q = step.positionAt(std::min(t, duration));
      if ((q - last).cwiseAbs().maxCoeff() >= 0.1 || t >= duration) {
        samples_.push_back(q);
        last = q;
      }
    }
  }

  const std::vector<core::CollisionGeometry>* geometry(const std::string& part) {
    auto it = geometry_.find(part);
    if (it != geometry_.end()) return it->second.empty() ? nullptr : &it->second;
    std::vector<core::CollisionGeometry> pieces;
    for (const char* role : {"_mating", "_assembly"}) {
      const std::string suffix = role;
      if (part.size() <= suffix.size() || part.compare(part.size() - suffix.size(), suffix.size(), suffix) != 0)
        continue;
      const std::string assembly = part.substr(0, part.size() - suffix.size());
      try {
        const core::AssemblyModel a = core::loadAssembly(knownAssemblyDirectory(parts_dir_, assembly, "part"));
        pieces = (suffix == "_mating" ? a.mating : a.assembly).compound;
      } catch (const std::exception&) {
        pieces.clear();
      }
    }
    return (geometry_[part] = std::move(pieces)).empty() ? nullptr : &geometry_[part];
  }

  planning::CollisionWorld world_;
  std::string parts_dir_;
  double step_rad_;
  std::map<std::string, std::vector<core::CollisionGeometry>> geometry_;
  int index_ = -1;
  std::size_t next_ = 0;
  std::vector<core::Joint6> samples_;
};

// The cell the control loop drives: the real one, with the twin stepped after each real cycle.
class MirroredCell final : public core::Cell {
 public:
  MirroredCell(core::Cell& real, twin::TwinCell& twin) : real_(real), twin_(twin) {
    synced_.assign(real.armNames().size(), false);
    gripper_m_.assign(real.armNames().size(), -1.0);
  }
  const std::vector<std::string>& armNames() const override { return real_.armNames(); }
  double controlPeriod() const override { return real_.controlPeriod(); }
  core::ArmLimits limits(int arm) const override { return real_.limits(arm); }
  core::ArmState read(int arm) const override { return real_.read(arm); }
  [[nodiscard]] core::WriteResult write(int arm, const core::ArmCommand& command) override {
    core::WriteResult r = real_.write(arm, command);
    if (r.ok() && command.zero_wrist_sensor) {
      // Both sensors are zeroed together, so that their wrenches compare.
      core::ArmCommand zero;
      zero.zero_wrist_sensor = true;
      (void)twin_.write(arm, zero);
    }
    return r;
  }
  void waitForNextCycle() override {
    real_.waitForNextCycle();
    follow();
  }
  [[nodiscard]] core::WriteResult unlockProtectiveStop(int arm) override { return real_.unlockProtectiveStop(arm); }
  void resync() { synced_.assign(synced_.size(), false); }

 private:
  void follow() {
    for (int a = 0; a < static_cast<int>(synced_.size()); ++a) {
      const core::ArmState s = real_.read(a);
      if (s.robot_mode == core::RobotMode::Disconnected) {
        synced_[static_cast<std::size_t>(a)] = false;
        continue;
      }
      const bool servoed = synced_[static_cast<std::size_t>(a)] && twin_.write(a, core::ArmCommand::servo(s.q)).ok();
      if (!servoed) {
        // First sight, or a jump the twin's servo cannot follow in one period: align at rest.
        twin_.resetArm(a, s.q);
        synced_[static_cast<std::size_t>(a)] = true;
      }
      double& commanded = gripper_m_[static_cast<std::size_t>(a)];
      if (std::abs(s.gripper_width_m - commanded) > 5e-4) {
        const core::ArmLimits lim = twin_.limits(a);
        const double w = std::clamp(s.gripper_width_m, 0.0, lim.gripper_width_max_m);
        if (twin_.write(a, core::ArmCommand::gripperTo(w, lim.gripper_speed_max_mps, 50.0)).ok()) commanded = w;
      }
    }
    twin_.waitForNextCycle();
  }
  core::Cell& real_;
  twin::TwinCell& twin_;
  std::vector<bool> synced_;
  std::vector<double> gripper_m_;
};

class MirroredBackend final : public Backend {
 public:
  MirroredBackend(std::unique_ptr<Backend> real, std::unique_ptr<Backend> twin, const std::string& parts_dir,
                  const MirrorOptions& o)
      : real_(std::move(real)),
        twin_backend_(std::move(twin)),
        options_(o),
        guard_(real_->description(), parts_dir, o.path_check_step_rad) {
    if (!(o.max_tcp_divergence_m > 0.0) || !std::isfinite(o.max_tcp_divergence_m) ||
        !(o.max_force_divergence_n > 0.0) || !std::isfinite(o.max_force_divergence_n) ||
        !(o.path_check_step_rad > 0.0) || !std::isfinite(o.path_check_step_rad))
      throw std::invalid_argument("mirror thresholds must be positive numbers");
    rebind();
  }

  std::string kind() const override { return real_->kind(); }
  core::Cell& cell() override { return *cell_; }
  const core::CellDescription& description() const override { return real_->description(); }
  bool pacedByCell() const override { return real_->pacedByCell(); }
  protocol::Json connections() const override { return real_->connections(); }
  void requestStartup(int arm) override { real_->requestStartup(arm); }
  StartupProgress startupProgress(int arm) const override { return real_->startupProgress(arm); }

  // The twin's scene is the mirror's belief about the parts.
  bool hasGroundTruth() const override { return true; }
  void truePartPoses(std::vector<PartPose>& out) const override { twin_backend_->truePartPoses(out); }
  std::vector<std::string> partNames() const override { return twin_backend_->partNames(); }
  bool supportsReset() const override { return true; }
  Json reset(const protocol::ParamReader& params) override {
    Json r = twin_backend_->reset(params);  // a new TwinCell: bind to it and align it again
    rebind();
    return r;
  }

  std::optional<JobFault> jobFault() override {
    for (std::size_t a = 0; a < divergence_.size(); ++a) {
      const Divergence& d = divergence_[a];
      const std::string& arm = description().arms[a].name;
      char text[200];
      if (d.tcp_m > options_.max_tcp_divergence_m) {
        std::snprintf(text, sizeof text, "mirror divergence: the %s TCP is %.1f mm from the twin's (threshold %.1f mm)",
                      arm.c_str(), d.tcp_m * 1e3, options_.max_tcp_divergence_m * 1e3);
        return JobFault{"mirror_divergence", text};
      }
      if (d.force_n > options_.max_force_divergence_n) {
        std::snprintf(text, sizeof text,
                      "mirror divergence: the %s wrist force differs from the twin's by %.1f N "
                      "(threshold %.1f N)",
                      arm.c_str(), d.force_n, options_.max_force_divergence_n);
        return JobFault{"mirror_divergence", text};
      }
    }
    return std::nullopt;
  }

  MotionVerdict checkMotion(int index, const planning::PlanStep& step) override {
    return guard_.check(index, step, *twin_, twin_backend_->partNames(), 0.25 * real_->cell().controlPeriod());
  }

  Json extraState() const override {
    Json arms = Json::object();
    for (std::size_t a = 0; a < divergence_.size(); ++a)
      arms[description().arms[a].name] = Json{
          {"tcp_divergence_m", divergence_[a].tcp_m},
          {"force_divergence_n", divergence_[a].force_n},
          {"twin_tcp_position", {divergence_[a].twin_tcp[0], divergence_[a].twin_tcp[1], divergence_[a].twin_tcp[2]}},
          {"twin_q", std::vector<double>(divergence_[a].twin_q.begin(), divergence_[a].twin_q.end())}};
    return Json{{"mirror",
                 {{"arms", arms},
                  {"max_tcp_divergence_m", options_.max_tcp_divergence_m},
                  {"max_force_divergence_n", options_.max_force_divergence_n}}}};
  }

  // Called by the mirrored cell's owner after every cycle (see MirroredCellWithDivergence).
  void measure() {
    for (std::size_t a = 0; a < divergence_.size(); ++a) {
      const core::ArmState r = real_->cell().read(static_cast<int>(a));
      const core::ArmState t = twin_->read(static_cast<int>(a));
      Divergence& d = divergence_[a];
      if (r.robot_mode == core::RobotMode::Disconnected) {
        d = {};
        continue;
      }
      d.twin_tcp = t.T_world_tcp.translation();
      d.twin_q = t.q;
      d.tcp_m = (r.T_world_tcp.translation() - d.twin_tcp).norm();
      d.force_n = (r.wrench_sensor.head<3>() - t.wrench_sensor.head<3>()).norm();
    }
  }

 private:
  struct Divergence {
    double tcp_m = 0.0, force_n = 0.0;
    Eigen::Vector3d twin_tcp = Eigen::Vector3d::Zero();
    core::Joint6 twin_q = core::Joint6::Zero();  // for the viewer's overlay of the twin's arm
  };
  class Cell final : public core::Cell {
   public:
    Cell(MirroredBackend& owner, core::Cell& real, twin::TwinCell& twin) : owner_(owner), mirrored_(real, twin) {}
    const std::vector<std::string>& armNames() const override { return mirrored_.armNames(); }
    double controlPeriod() const override { return mirrored_.controlPeriod(); }
    core::ArmLimits limits(int arm) const override { return mirrored_.limits(arm); }
    core::ArmState read(int arm) const override { return mirrored_.read(arm); }
    [[nodiscard]] core::WriteResult write(int arm, const core::ArmCommand& c) override {
      return mirrored_.write(arm, c);
    }
    void waitForNextCycle() override {
      mirrored_.waitForNextCycle();
      owner_.measure();
    }
    [[nodiscard]] core::WriteResult unlockProtectiveStop(int arm) override {
      return mirrored_.unlockProtectiveStop(arm);
    }

   private:
    MirroredBackend& owner_;
    MirroredCell mirrored_;
  };

  void rebind() {
    twin_ = dynamic_cast<twin::TwinCell*>(&twin_backend_->cell());
    if (!twin_) throw std::invalid_argument("the mirror needs the twin backend");
    cell_ = std::make_unique<Cell>(*this, real_->cell(), *twin_);
    divergence_.assign(real_->description().arms.size(), Divergence{});
  }

  std::unique_ptr<Backend> real_;
  std::unique_ptr<Backend> twin_backend_;
  twin::TwinCell* twin_ = nullptr;
  MirrorOptions options_;
  MotionGuard guard_;
  std::unique_ptr<Cell> cell_;
  std::vector<Divergence> divergence_;
};

}  // namespace

std::unique_ptr<Backend> makeMirroredBackend(std::unique_ptr<Backend> real, std::unique_ptr<Backend> twin,
                                             const std::string& parts_dir, const MirrorOptions& options) {
  return std::make_unique<MirroredBackend>(std::move(real), std::move(twin), parts_dir, options);
}

}  // namespace twinsert::server
