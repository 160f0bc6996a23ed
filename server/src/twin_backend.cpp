#include "twinsert/server/twin_backend.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>

#include "twinsert/core/part_model.hpp"
#include "twinsert/planning/assembly_planner.hpp"
#include "twinsert/server/insert_request.hpp"
#include "twinsert/twin/builtin_parts.hpp"
#include "twinsert/twin/insertion_scene.hpp"
#include "twinsert/twin/part_spec.hpp"
#include "twinsert/twin/twin_cell.hpp"

namespace twinsert::server {

namespace {

using protocol::ErrorCode;
using protocol::Json;
using protocol::ParamReader;
using protocol::ProtocolError;

class TwinBackend final : public Backend {
 public:
  TwinBackend(const core::CellDescription& cell, double control_period_s) : description_(cell) {
    config_.control_period_s = control_period_s;
    twin_ = std::make_unique<twin::TwinCell>(description_, config_);
  }
  std::string kind() const override { return "twin"; }
  core::Cell& cell() override { return *twin_; }
  const core::CellDescription& description() const override { return description_; }
  bool hasGroundTruth() const override { return true; }
  void truePartPoses(std::vector<PartPose>& out) const override {
    out.resize(part_names_.size());
    for (std::size_t i = 0; i < part_names_.size(); ++i) {
      out[i].name = part_names_[i];
      out[i].T_world_part = twin_->truePartPose(static_cast<int>(i));
    }
  }
  std::vector<std::string> partNames() const override { return part_names_; }

  std::optional<std::string> insertionStartError(const std::string& assembly) const override {
    if (!scene_assembly_ || !scene_assembly_->insertion_scenario || scene_assembly_->assembly != assembly)
      return "the scene holds no " + assembly + " insertion (scene.reset with scenario 'insertion' and assembly '" +
             assembly + "' puts its mating part at the pre-assembly pose)";
    const SceneAssembly& sa = *scene_assembly_;
    const MatingError e = matingError(truePose(sa.assembly_part), truePose(sa.mating_part),
                                      sa.T_assembly_mating_preassembly, sa.task->insertion_direction_assembly);
    // Wide enough for every scene error scene.reset allows (hole offset 10 mm, grasp offset 5 mm,
    // tilt 0.1 rad, yaw 0.2 rad), narrow enough to refuse a part left anywhere else.
    if (e.lateral_m > 0.02 || std::abs(e.axial_m) > 0.02 || e.angle_rad > 0.35) {
      char why[200];
      std::snprintf(why, sizeof why,
                    "%s is not at its pre-assembly pose over %s (off by %.1f mm sideways, %.1f mm along the "
                    "insertion, %.2f rad)",
                    sa.mating_part.c_str(), sa.assembly_part.c_str(), e.lateral_m * 1e3, -e.axial_m * 1e3, e.angle_rad);
      return std::string(why);
    }
    return std::nullopt;
  }
  std::optional<MatingTruth> trueMating(const std::string& assembly) const override {
    if (!scene_assembly_ || scene_assembly_->assembly != assembly) return std::nullopt;
    const SceneAssembly& sa = *scene_assembly_;
    const core::Pose T_world_assembly = truePose(sa.assembly_part), T_world_mating = truePose(sa.mating_part);
    const Eigen::Vector3d& direction = sa.task->insertion_direction_assembly;
    MatingTruth t;
    t.from_preassembly = matingError(T_world_assembly, T_world_mating, sa.T_assembly_mating_preassembly, direction);
    t.from_assembled = matingError(T_world_assembly, T_world_mating, sa.task->T_assembly_mating_assembled, direction);
    // The insertion trials' verdict (depth and every fit), so that both judge "mated" alike.
    t.mated = twin::evaluateInsertion(*sa.task, T_world_assembly.inverse() * T_world_mating).inserted;
    return t;
  }
  bool supportsReset() const override { return true; }

  static std::string partsDir() { return std::string(TWINSERT_ASSETS_DIR) + "/parts"; }

  core::Pose truePose(const std::string& part) const {
    for (std::size_t i = 0; i < part_names_.size(); ++i)
      if (part_names_[i] == part) return twin_->truePartPose(static_cast<int>(i));
    return core::Pose::Identity();
  }

  Json reset(const ParamReader& p) override {
    p.allowOnly({"seed", "errors", "scenario", "arm", "assembly", "scene_errors"});
    twin::TwinConfig config = config_;
    if (auto seed = p.optionalInteger("seed", 0, INT64_MAX)) config.seed = static_cast<std::uint64_t>(*seed);
    if (auto e = p.optionalObject("errors")) {
      e->allowOnly({"part_position_sigma_m", "part_yaw_sigma_rad", "grasp_offset_sigma_m", "grasp_rotation_sigma_rad",
                    "base_position_sigma_m", "base_rotation_sigma_rad"});
      auto& x = config.errors;
      x.part_position_sigma_m = e->optionalNumber("part_position_sigma_m", 0.0, 0.05).value_or(0.0);
      x.part_yaw_sigma_rad = e->optionalNumber("part_yaw_sigma_rad", 0.0, 0.5).value_or(0.0);
      x.grasp_offset_sigma_m = e->optionalNumber("grasp_offset_sigma_m", 0.0, 0.01).value_or(0.0);
      x.grasp_rotation_sigma_rad = e->optionalNumber("grasp_rotation_sigma_rad", 0.0, 0.2).value_or(0.0);
      x.base_position_sigma_m = e->optionalNumber("base_position_sigma_m", 0.0, 0.01).value_or(0.0);
      x.base_rotation_sigma_rad = e->optionalNumber("base_rotation_sigma_rad", 0.0, 0.05).value_or(0.0);
    }
    const std::string scenario =
        p.optionalChoice("scenario", {"empty", "square_hole", "insertion", "table"}).value_or("empty");
    const std::string arm = p.optionalChoice("arm", {"left", "right"}).value_or("right");
    // Built completely before it replaces the current twin: a failure leaves the old scene intact.
    auto fresh = std::make_unique<twin::TwinCell>(description_, config);
    std::vector<std::string> names;
    if (scenario == "square_hole") {
      // A static hole block on the table right below the arm's TCP at home: an insertion from
      // home then meets its top face (no grasped part: the fingertips are the peg).
      const int index = description_.armIndex(arm);
      const core::Pose T_tcp = fresh->read(index).T_world_tcp;
      twin::SquarePegHole d;
      core::Pose T_block = core::Pose::Identity();
      T_block.translation() = T_tcp.translation();
      T_block.translation().z() = description_.table.topHeight();
      fresh->addPart(twin::makeSquareHoleBlock("hole_block", d), T_block, true);
      names.push_back("hole_block");
    }
    Json extra = Json::object();
    std::optional<SceneAssembly> scene_assembly;
    if (scenario == "table") {
      // Both parts of an assembly dropped at seeded random stable poses on the table (the
      // placement error of `errors` on top), arms at home: the start of the whole assembly job.
      const std::string name = p.optionalString("assembly").value_or("manifold");
      const std::string dir = knownAssemblyDirectory(partsDir(), name, p.fieldPath("assembly"));
      auto it = planners_.find(name);
      if (it == planners_.end())
        it = planners_.emplace(name, std::make_unique<planning::AssemblyPlanner>(description_, core::loadAssembly(dir)))
                 .first;
      const planning::AssemblyPlanner& planner = *it->second;
      planning::TablePoses poses;
      try {
        poses = planning::sampleTablePoses(planner, description_, config.seed);
      } catch (const std::exception& ex) {
        throw ProtocolError(ErrorCode::Infeasible, std::string("table scene: ") + ex.what());
      }
      const core::AssemblyModel& a = planner.assembly();
      fresh->addPart(twin::partSpecFromModel(a.mating, false), poses.T_world_mating, true);
      fresh->addPart(twin::partSpecFromModel(a.assembly, false), poses.T_world_assembly, true);
      for (int i = 0; i < 25; ++i) fresh->waitForNextCycle();  // settle on the table
      names = {a.mating.name, a.assembly.name};
      extra = Json{{"assembly", name}};
      // What the insertion of these parts means (its frames, depth and fits), for the ground truth.
      auto task = tasks_.find(name);
      if (task == tasks_.end())
        task =
            tasks_
                .emplace(name,
                         std::make_shared<const twin::InsertionTask>(twin::taskFromAssembly(description_, a, "right")))
                .first;
      scene_assembly = sceneAssembly(task->second, false);
    }
    if (scenario == "insertion") {
      // The mating part held by `arm` at its pre-assembly pose over the assembly part, whose true
      // pose carries scene_errors: an `insert` job then starts where the planner would hand over.
      const std::string name = p.optionalString("assembly").value_or("square_peg");
      twin::InsertionTask task;
      if (name == "square_peg") {
        task = twin::squarePegTask(description_);
      } else {
        const std::string dir = knownAssemblyDirectory(partsDir(), name, p.fieldPath("assembly"));
        task = twin::taskFromAssembly(description_, core::loadAssembly(dir), arm);
      }
      task.arm = arm;
      twin::SceneErrors se;
      if (auto e = p.optionalObject("scene_errors")) {
        e->allowOnly({"hole_offset_m", "hole_yaw_rad", "hole_tilt_rad", "grasp_offset_m", "grasp_turn_rad"});
        auto pair = [&](const char* key, double limit) {
          if (!e->has(key)) return Eigen::Vector2d::Zero().eval();
          const std::vector<double> v = e->numberArray(key, 2, -limit, limit);
          return Eigen::Vector2d(v[0], v[1]);
        };
        se.hole_offset_m = pair("hole_offset_m", 0.01);
        se.hole_tilt_rad = pair("hole_tilt_rad", 0.1);
        se.grasp_offset_m = pair("grasp_offset_m", 0.005);
        const Eigen::Vector2d turn = pair("grasp_turn_rad", 0.26);
        se.grasp_turn_approach_rad = turn.x();
        se.grasp_turn_closing_rad = turn.y();
        se.hole_yaw_rad = e->optionalNumber("hole_yaw_rad", -0.2, 0.2).value_or(0.0);
      }
      twin::InsertionScene scene;
      try {
        scene = twin::setUpInsertionScene(*fresh, task, se);
      } catch (const std::exception& ex) {
        throw ProtocolError(ErrorCode::Infeasible, std::string("insertion scene: ") + ex.what());
      }
      if (!scene.grasped)
        throw ProtocolError(ErrorCode::BackendFault, "insertion scene: the gripper did not close on the part");
      names = {task.assembly.name, task.mating.name};
      scene_assembly = sceneAssembly(std::make_shared<const twin::InsertionTask>(task), true);
      extra = Json{{"assembly", task.name},
                   {"arm", arm},
                   {"insertion_depth_m", task.insertion_depth_m},
                   {"approach_distance_m", task.approachDistance()}};
    }
    twin_ = std::move(fresh);
    config_ = config;
    part_names_ = names;
    scene_assembly_ = std::move(scene_assembly);
    Json result{{"seed", config.seed}, {"scenario", scenario}, {"parts", names}};
    if (!extra.empty()) result[scenario == "table" ? "table" : "insertion"] = extra;
    return result;
  }

 private:
  core::CellDescription description_;
  twin::TwinConfig config_;
  std::unique_ptr<twin::TwinCell> twin_;
  std::vector<std::string> part_names_;
  // The assembly of the scene (scenario table or insertion), for trueMating and insertionStartError.
  struct SceneAssembly {
    std::string assembly, mating_part, assembly_part;
    std::shared_ptr<const twin::InsertionTask> task;  // the insertion: frames, depth, fits
    core::Pose T_assembly_mating_preassembly;         // mating part in the assembly part's frame
    bool insertion_scenario;                          // the mating part was put in the hand at pre-assembly
  };
  static SceneAssembly sceneAssembly(std::shared_ptr<const twin::InsertionTask> task, bool insertion_scenario) {
    core::Pose T_pre = task->T_assembly_mating_assembled;
    T_pre.translation() -= task->insertion_direction_assembly.normalized() * task->pre_assembly_offset_m;
    return SceneAssembly{task->name, task->mating.name, task->assembly.name, std::move(task),
                         T_pre,      insertion_scenario};
  }
  std::optional<SceneAssembly> scene_assembly_;
  // Analysed assemblies for the table scenario's pose sampling (grasps, placements).
  std::map<std::string, std::unique_ptr<planning::AssemblyPlanner>> planners_;
  std::map<std::string, std::shared_ptr<const twin::InsertionTask>>
      tasks_;  // and their insertions, for the ground truth
};

}  // namespace

std::unique_ptr<Backend> makeTwinBackend(const core::CellDescription& cell, double control_period_s) {
  return std::make_unique<TwinBackend>(cell, control_period_s);
}

}  // namespace twinsert::server
