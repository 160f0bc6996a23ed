// Planning off the request threads and off the control loop: one worker thread runs plan
// requests in order (a plan takes from a tenth of a second to its time budget), the analysed
// planners are kept per assembly (grasps and placements are computed once), and finished plans
// are kept by id for `execute`.
#pragma once

#include <condition_variable>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "twinsert/core/cell.hpp"
#include "twinsert/planning/assembly_planner.hpp"
#include "twinsert/protocol/jsonrpc.hpp"
#include "twinsert/server/log.hpp"

namespace twinsert::server {

// A validated plan request.
struct PlanRequest {
  std::string assembly;
  planning::AssemblyPlanRequest request;  // initial poses filled in (from the request or the scene)
  planning::AssemblyPlannerOptions options;
  bool include_steps = true;
  std::string initial_source;  // "request" or "scene"
};

struct StoredPlan {
  std::string id;
  std::shared_ptr<const planning::Plan> plan;
  protocol::Json summary;  // what `plan` answered, without the steps
};

class PlanningService {
 public:
  PlanningService(const core::CellDescription& cell, std::string parts_dir, Logger& log, std::size_t max_plans = 64);
  ~PlanningService();  // finishes the running task, drops queued ones (their callbacks run with an error)
  PlanningService(const PlanningService&) = delete;
  PlanningService& operator=(const PlanningService&) = delete;

  // Queues `task` for the worker thread. `cancelled` runs instead when the service stops first.
  void post(std::function<void()> task, std::function<void()> cancelled);
  // The analysed planner of an assembly (built on first use; throws ProtocolError NotFound for an
  // unknown assembly). Safe from any thread; call it on the worker (the first build takes time).
  std::shared_ptr<const planning::AssemblyPlanner> planner(const std::string& assembly);
  // Throws ProtocolError NotFound naming the assemblies there are, without analysing anything.
  void requireAssembly(const std::string& assembly) const;
  // Keeps the newest max_plans plans.
  StoredPlan store(std::shared_ptr<const planning::Plan> plan, protocol::Json summary);
  std::optional<StoredPlan> find(const std::string& id) const;
  std::size_t queued() const;

 private:
  void run();

  core::CellDescription cell_;
  std::string parts_dir_;
  Logger& log_;
  std::size_t max_plans_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<std::pair<std::function<void()>, std::function<void()>>> tasks_;
  bool stopping_ = false;
  std::map<std::string, std::shared_ptr<const planning::AssemblyPlanner>> planners_;
  std::map<std::string, StoredPlan> plans_;
  std::deque<std::string> plan_order_;
  std::uint64_t next_plan_ = 1;
  std::thread worker_;
};

// Parses plan / assemble parameters (keys: assembly, initial, goal, options, include_steps).
// Initial part poses come from the request or, when absent, from `scene_parts` (the twin's true
// poses); start configurations from `arm_q`. Throws ProtocolError InvalidParams naming the field.
PlanRequest parsePlanRequest(const protocol::ParamReader& params, const core::CellDescription& cell,
                             const std::vector<std::pair<std::string, core::Pose>>& scene_parts,
                             const std::vector<core::Joint6>& arm_q);

// {"position": [x, y, z], "quaternion_xyzw": [x, y, z, w]}; throws ProtocolError InvalidParams.
core::Pose poseFromParams(const protocol::ParamReader& params, const std::string& key);

// What `plan` answers for a result: success, stats, the summary and (optionally) the steps.
protocol::Json planResultToJson(const planning::AssemblyPlanResult& r, bool include_steps);

}  // namespace twinsert::server
