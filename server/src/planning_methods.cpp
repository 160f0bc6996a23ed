// Task and motion planning: plan, plan.get, assemble. Planning runs on the planning worker thread;
// the answer comes when the plan is done (or found infeasible).
#include "server_impl.hpp"
#include "session.hpp"
#include "twinsert/server/insert_request.hpp"
#include "twinsert/server/plan_request.hpp"

namespace twinsert::server {

StoredPlan findPlan(const Server::Impl& server, const ParamReader& p) {
  const std::string id = p.string("plan_id");
  auto stored = server.planning->find(id);
  if (!stored)
    throw ProtocolError(ErrorCode::NotFound,
                        "no plan '" + protocol::brief(id) + "' (plans are kept in memory, newest 64)",
                        Json{{"field", p.fieldPath("plan_id")}});
  return *stored;
}

void registerPlanningMethods(Server::Impl& server) {
  auto planJob = [&server](const std::shared_ptr<Session>& s, const Request& r, const std::string& method) {
    const ParamReader p(r.params);
    if (method == "plan")
      p.allowOnly({"assembly", "initial", "goal", "options", "include_steps"});
    else
      p.allowOnly({"assembly", "initial", "goal", "options", "include_steps", "strategy", "parameters"});
    server.planning->requireAssembly(p.string("assembly"));  // unknown assemblies fail first, with NotFound
    const CellSnapshot snap = server.loop->snapshot();
    std::vector<std::pair<std::string, core::Pose>> scene;
    for (const auto& part : snap.parts) scene.emplace_back(part.name, part.T_world_part);
    std::vector<core::Joint6> q;
    for (const auto& a : snap.arms) q.push_back(a.q);
    auto req = std::make_shared<PlanRequest>(parsePlanRequest(p, server.cell, scene, q));
    // assemble: the insertion request is validated now, against the assembly's goal; the arm and
    // the direction come from the plan.
    std::optional<InsertSpec> insertion;
    Json insert_params = Json::object();
    if (method == "assemble") {
      insert_params = Json{{"arm", "left"}, {"assembly", req->assembly}};
      if (p.has("strategy")) insert_params["strategy"] = p.raw("strategy");
      if (p.has("parameters")) insert_params["parameters"] = p.raw("parameters");
      insertion = parseInsertRequest(ParamReader(insert_params), server.cell, server.options.parts_dir);
    }
    Json request = r.params;
    server.planning->post(
        [&server, s, r, req, method, insertion, request]() mutable {
          Json answer;
          std::optional<ProtocolError> error;
          try {
            auto planner = server.planning->planner(req->assembly);
            req->options.cancel = server.planning->cancelFlag();
            const planning::AssemblyPlanResult result = planner->plan(req->request, req->options);
            server.log.info("plan_done", "assembly", req->assembly, "success", result.success ? "true" : "false",
                            "planning_s", result.stats.total_time_s);
            if (!result.success) {
              Json data = planResultToJson(result, false);
              error = ProtocolError(ErrorCode::Infeasible,
                                    "no plan for " + req->assembly + ": " + result.failure_reason, data);
            } else {
              auto plan = std::make_shared<const planning::Plan>(result.plan);
              Json summary = planResultToJson(result, false);
              summary["initial_poses_from"] = req->initial_source;
              const StoredPlan stored = server.planning->store(plan, summary);
              answer = req->include_steps ? planResultToJson(result, true) : summary;
              answer["plan_id"] = stored.id;
              answer["initial_poses_from"] = req->initial_source;
              if (method == "assemble") {
                InsertSpec spec = *insertion;
                spec.arm = plan->mating_arm;
                spec.arm_index = server.cell.armIndex(plan->mating_arm);
                spec.goal.insertion_direction_world = plan->insertion_direction_world;
                spec.goal.approach_distance_m = plan->approach_distance_m;
                spec.goal.insertion_depth_m = plan->insertion_depth_m;
                spec.goal.depth_tolerance_m = plan->depth_tolerance_m;
                request["plan_id"] = stored.id;
                request["effective_goal"] = insertionGoalToJson(spec.goal);
                auto job = server.jobs->submitPlan(request, "assemble", plan, std::move(spec));
                answer["id"] = job->id();
                answer["state"] = jobStateName(job->state());
              }
            }
          } catch (const ProtocolError& e) {
            error = e;
          } catch (const std::exception& e) {
            error = ProtocolError(ErrorCode::InternalError, std::string("planning failed: ") + e.what());
          }
          s->post([s, r, answer = std::move(answer), error] {
            if (r.is_notification) return;
            if (error) return s->respondError(r.id, *error);
            s->respond(r.id, answer);
          });
        },
        [s, r] {
          s->post([s, r] {
            if (!r.is_notification)
              s->respondError(r.id, ProtocolError(ErrorCode::BackendFault, "the server is stopping"));
          });
        });
    return std::optional<Json>();
  };
  server.methods["plan"] =
      Method{false, [planJob](const std::shared_ptr<Session>& s, const Request& r) { return planJob(s, r, "plan"); }};
  server.methods["assemble"] = Method{
      true, [planJob](const std::shared_ptr<Session>& s, const Request& r) { return planJob(s, r, "assemble"); }};

  server.methods["plan.get"] = sync(false, [&server](Session&, const ParamReader& p) {
    p.allowOnly({"plan_id", "include_steps"});
    const std::string id = p.string("plan_id");
    const StoredPlan stored = findPlan(server, p);
    Json out = stored.summary;
    if (p.optionalBoolean("include_steps").value_or(true)) out["plan"] = planning::toJson(*stored.plan);
    out["plan_id"] = id;
    return out;
  });
}

}  // namespace twinsert::server
