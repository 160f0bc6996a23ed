#include "twinsert/server/planning_service.hpp"

#include <filesystem>

#include "twinsert/core/part_model.hpp"

namespace twinsert::server {

using protocol::ErrorCode;
using protocol::Json;
using protocol::ParamReader;
using protocol::ProtocolError;

PlanningService::PlanningService(const core::CellDescription& cell, std::string parts_dir, Logger& log,
                                 std::size_t max_plans)
    : cell_(cell), parts_dir_(std::move(parts_dir)), log_(log), max_plans_(max_plans) {
  worker_ = std::thread([this] { run(); });
}

PlanningService::~PlanningService() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  cv_.notify_all();
  if (worker_.joinable()) worker_.join();
  for (auto& [task, cancelled] : tasks_)
    if (cancelled) cancelled();
}

void PlanningService::post(std::function<void()> task, std::function<void()> cancelled) {
  {
    std::lock_guard lock(mutex_);
    if (!stopping_) {
      tasks_.emplace_back(std::move(task), std::move(cancelled));
      cv_.notify_one();
      return;
    }
  }
  if (cancelled) cancelled();
}

std::size_t PlanningService::queued() const {
  std::lock_guard lock(mutex_);
  return tasks_.size();
}

void PlanningService::run() {
  for (;;) {
    std::function<void()> task;
    {
      std::unique_lock lock(mutex_);
      cv_.wait(lock, [&] { return stopping_ || !tasks_.empty(); });
      if (stopping_) return;
      task = std::move(tasks_.front().first);
      tasks_.pop_front();
    }
    try {
      task();
    } catch (const std::exception& e) {
      log_.error("planning_task_failed", "error", e.what());
    }
  }
}

void PlanningService::requireAssembly(const std::string& assembly) const {
  const std::string dir = parts_dir_ + "/" + assembly;
  std::error_code ec;
  if (assembly.find('/') != std::string::npos || !std::filesystem::exists(dir + "/assembly.json", ec)) {
    std::string list;
    if (std::filesystem::is_directory(parts_dir_, ec))
      for (const auto& n : core::listAssemblies(parts_dir_)) list += (list.empty() ? "" : ", ") + n;
    throw ProtocolError(ErrorCode::NotFound, "unknown assembly '" + assembly + "' (available: " + list + ")",
                        Json{{"field", "params.assembly"}});
  }
}

std::shared_ptr<const planning::AssemblyPlanner> PlanningService::planner(const std::string& assembly) {
  {
    std::lock_guard lock(mutex_);
    auto it = planners_.find(assembly);
    if (it != planners_.end()) return it->second;
  }
  requireAssembly(assembly);
  const std::string dir = parts_dir_ + "/" + assembly;
  auto p = std::make_shared<const planning::AssemblyPlanner>(cell_, core::loadAssembly(dir));
  std::lock_guard lock(mutex_);
  planners_[assembly] = p;
  return p;
}

StoredPlan PlanningService::store(std::shared_ptr<const planning::Plan> plan, Json summary) {
  std::lock_guard lock(mutex_);
  StoredPlan s{"plan-" + std::to_string(next_plan_++), std::move(plan), std::move(summary)};
  plans_[s.id] = s;
  plan_order_.push_back(s.id);
  while (plan_order_.size() > max_plans_) {
    plans_.erase(plan_order_.front());
    plan_order_.pop_front();
  }
  return s;
}

std::optional<StoredPlan> PlanningService::find(const std::string& id) const {
  std::lock_guard lock(mutex_);
  auto it = plans_.find(id);
  if (it == plans_.end()) return std::nullopt;
  return it->second;
}

core::Pose poseFromParams(const ParamReader& params, const std::string& key) {
  const ParamReader p = params.object(key);
  p.allowOnly({"position", "quaternion_xyzw"});
  auto numbers = [&](const char* k, size_t n) {
    const Json& a = p.raw(k);
    if (!a.is_array() || a.size() != n) p.fail(k, "must be an array of " + std::to_string(n) + " numbers");
    Eigen::VectorXd v(static_cast<Eigen::Index>(n));
    for (size_t i = 0; i < n; ++i) {
      if (!a[i].is_number()) p.fail(k, "must be an array of " + std::to_string(n) + " numbers");
      v[static_cast<Eigen::Index>(i)] = a[i].get<double>();
    }
    if (!v.allFinite()) p.fail(k, "must be finite");
    return v;
  };
  const Eigen::VectorXd x = numbers("position", 3);
  const Eigen::VectorXd q = numbers("quaternion_xyzw", 4);
  if (std::abs(q.norm() - 1.0) > 1e-3)
    p.fail("quaternion_xyzw", "must be a unit quaternion (norm " + std::to_string(q.norm()) + ")");
  core::Pose T = core::Pose::Identity();
  T.linear() = Eigen::Quaterniond(q[3], q[0], q[1], q[2]).normalized().toRotationMatrix();
  T.translation() = x.head<3>();
  return T;
}

PlanRequest parsePlanRequest(const ParamReader& params, const core::CellDescription& cell,
                             const std::vector<std::pair<std::string, core::Pose>>& scene_parts,
                             const std::vector<core::Joint6>& arm_q) {
  (void)cell;
  PlanRequest r;
  r.assembly = params.string("assembly");
  const std::string mating = r.assembly + "_mating", assembly = r.assembly + "_assembly";
  if (auto init = params.optionalObject("initial")) {
    init->allowOnly({"mating", "assembly"});
    r.request.T_world_mating_initial = poseFromParams(*init, "mating");
    r.request.T_world_assembly_initial = poseFromParams(*init, "assembly");
    r.initial_source = "request";
  } else {
    auto find = [&](const std::string& name) -> std::optional<core::Pose> {
      for (const auto& [n, T] : scene_parts)
        if (n == name) return T;
      return std::nullopt;
    };
    auto m = find(mating), a = find(assembly);
    if (!m || !a)
      throw ProtocolError(ErrorCode::InvalidParams,
                          params.fieldPath("initial") + " is required: the scene holds no parts '" + mating +
                              "' and '" + assembly +
                              "' (give their poses, or scene.reset with scenario 'table' and assembly '" + r.assembly +
                              "' on the twin)",
                          Json{{"field", params.fieldPath("initial")}});
    r.request.T_world_mating_initial = *m;
    r.request.T_world_assembly_initial = *a;
    r.initial_source = "scene";
  }
  if (params.has("goal")) r.request.T_world_assembly_goal = poseFromParams(params, "goal");
  if (arm_q.size() >= 2) {
    r.request.q_left_start = arm_q[static_cast<size_t>(cell.armIndex("left"))];
    r.request.q_right_start = arm_q[static_cast<size_t>(cell.armIndex("right"))];
  }
  auto& o = r.options;
  if (auto opt = params.optionalObject("options")) {
    opt->allowOnly({"seed", "time_budget_s", "perpendicular_handover", "mating_arm", "handover_poses", "graph_grasps",
                    "placement_positions", "velocity_scale", "rrt_time_budget_s"});
    if (auto v = opt->optionalInteger("seed", 0, INT64_MAX)) o.seed = static_cast<std::uint64_t>(*v);
    if (auto v = opt->optionalNumber("time_budget_s", 0.01, 600.0)) o.time_budget_s = *v;
    if (auto v = opt->optionalChoice("perpendicular_handover", {"required", "preferred", "off"})) {
      using P = planning::AssemblyPlannerOptions::Perpendicular;
      o.perpendicular_handover = *v == "required" ? P::Required : *v == "off" ? P::Off : P::Preferred;
    }
    if (auto v = opt->optionalChoice("mating_arm", {"left", "right"})) o.mating_arm = *v;
    if (auto v = opt->optionalInteger("handover_poses", 0, 64)) o.handover_poses = static_cast<int>(*v);
    if (auto v = opt->optionalInteger("graph_grasps", 1, 600)) o.graph_grasps = static_cast<int>(*v);
    if (auto v = opt->optionalInteger("placement_positions", 0, 32)) o.placement_positions = static_cast<int>(*v);
    if (auto v = opt->optionalNumber("velocity_scale", 0.01, 1.0)) o.velocity_scale = *v;
    if (auto v = opt->optionalNumber("rrt_time_budget_s", 0.01, 60.0)) o.rrt.time_budget_s = *v;
  }
  if (auto v = params.optionalBoolean("include_steps")) r.include_steps = *v;
  return r;
}

Json planResultToJson(const planning::AssemblyPlanResult& r, bool include_steps) {
  const auto& s = r.stats;
  Json stats{{"total_time_s", s.total_time_s},   {"grasp_analysis_time_s", s.grasp_analysis_time_s},
             {"graph_time_s", s.graph_time_s},   {"search_time_s", s.search_time_s},
             {"motion_time_s", s.motion_time_s}, {"searches", s.searches},
             {"rebuilds", s.rebuilds},           {"motions_planned", s.motions_planned},
             {"edges_deleted", s.edges_deleted}, {"graph_nodes", s.graph_nodes}};
  Json out{{"success", r.success}, {"planning", stats}};
  if (!r.success) {
    out["reason"] = r.failure_reason;
    return out;
  }
  Json plan = planning::toJson(r.plan);
  if (!include_steps) {
    plan["step_count"] = plan["steps"].size();
    plan.erase("steps");
  }
  out["plan"] = std::move(plan);
  return out;
}

}  // namespace twinsert::server
