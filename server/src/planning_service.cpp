#include "twinsert/server/planning_service.hpp"

#include "twinsert/core/part_model.hpp"
#include "twinsert/server/insert_request.hpp"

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

PlanningService::~PlanningService() { stop(); }

void PlanningService::cancel() {
  cancel_ = true;
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  cv_.notify_all();
}

void PlanningService::stop() {
  cancel();
  if (worker_.joinable()) worker_.join();
  std::deque<std::pair<std::function<void()>, std::function<void()>>> left;
  {
    std::lock_guard lock(mutex_);
    left.swap(tasks_);
  }
  for (auto& [task, cancelled] : left)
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
  (void)knownAssemblyDirectory(parts_dir_, assembly, "params.assembly");
}

std::shared_ptr<const planning::AssemblyPlanner> PlanningService::planner(const std::string& assembly) {
  {
    std::lock_guard lock(mutex_);
    auto it = planners_.find(assembly);
    if (it != planners_.end()) return it->second;
  }
  const std::string dir = knownAssemblyDirectory(parts_dir_, assembly, "params.assembly");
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
    out["failure_kind"] = std::string(planning::planFailureName(r.failure));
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
