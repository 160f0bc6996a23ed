// Methods that queue and inspect jobs: insert, execute (a stored plan), job.status, job.list,
// job.cancel, job.trace, job.wait.
#include <chrono>
#include <cstdint>

#include "net.hpp"
#include "server_impl.hpp"
#include "session.hpp"
#include "twinsert/server/insert_request.hpp"

namespace twinsert::server {

void registerJobMethods(Server::Impl& server) {
  auto findJob = [&server](const ParamReader& p) {
    const std::string id = p.string("id");
    auto job = server.jobs->find(id);
    if (!job)
      throw ProtocolError(ErrorCode::NotFound, "no job '" + protocol::brief(id) + "'",
                          Json{{"field", p.fieldPath("id")}});
    return job;
  };

  server.methods["insert"] = sync(true, [&server](Session&, const ParamReader& p) {
    InsertSpec spec = parseInsertRequest(p, server.cell, server.options.parts_dir);
    Json request = p.json();
    request["effective_parameters"] = insertionParametersToJson(spec.parameters);
    request["effective_goal"] = insertionGoalToJson(spec.goal);
    auto job = server.jobs->submit(std::move(request), std::move(spec));
    return Json{{"id", job->id()}, {"state", jobStateName(job->state())}};
  });

  server.methods["execute"] = sync(true, [&server](Session&, const ParamReader& p) {
    p.allowOnly({"plan_id"});
    const std::string id = p.string("plan_id");
    const StoredPlan stored = findPlan(server, p);
    auto job = server.jobs->submitPlan(p.json(), "execute", stored.plan, std::nullopt);
    return Json{{"id", job->id()}, {"state", jobStateName(job->state())}, {"plan_id", id}};
  });

  server.methods["job.status"] = sync(false, [findJob](Session&, const ParamReader& p) {
    p.allowOnly({"id"});
    return findJob(p)->record().toJson();
  });

  server.methods["job.list"] = sync(false, [&server](Session&, const ParamReader& p) {
    p.allowOnly({"state", "limit"});
    const auto state =
        p.optionalChoice("state", {"queued", "running", "succeeded", "failed", "cancelled", "interrupted"});
    const auto limit = p.optionalInteger("limit", 1, 100000).value_or(1000);
    Json list = Json::array();
    const auto all = server.jobs->all();
    // Newest last; with a limit, the newest `limit` of them.
    for (const auto& job : all) {
      JobRecord r = job->record();
      if (state && *state != jobStateName(r.state)) continue;
      Json j = r.toJson();
      j.erase("request");
      list.push_back(std::move(j));
    }
    if (static_cast<std::int64_t>(list.size()) > limit)
      list.erase(list.begin(),
                 list.begin() + static_cast<std::ptrdiff_t>(list.size() - static_cast<std::size_t>(limit)));
    return Json{{"jobs", list}, {"queued", server.jobs->queued()}};
  });

  server.methods["job.cancel"] = sync(true, [&server, findJob](Session&, const ParamReader& p) {
    p.allowOnly({"id"});
    auto job = findJob(p);
    const JobState before = job->state();
    const JobState after = server.jobs->cancel(job);
    server.log.info("job_cancel_requested", "job", job->id(), "state", jobStateName(after));
    return Json{{"id", job->id()},
                {"state", jobStateName(after)},
                {"cancel_requested", !isTerminal(before)},
                {"message", isTerminal(before)
                                ? std::string("job already ") + jobStateName(before)
                                : std::string(after == JobState::Running ? "the arm stops within one control cycle"
                                                                         : "removed from the queue")}};
  });

  server.methods["job.trace"] = sync(false, [&server, findJob](Session&, const ParamReader& p) {
    p.allowOnly({"id", "offset", "limit"});
    auto job = findJob(p);
    const auto offset = static_cast<std::size_t>(p.optionalInteger("offset", 0, INT64_MAX).value_or(0));
    const auto limit = static_cast<std::size_t>(p.optionalInteger("limit", 1, 10000).value_or(1000));
    server.jobs->ensureTrace(job);
    Json samples = Json::array();
    for (const auto& s : job->traceSlice(offset, limit)) samples.push_back(compliance::traceSampleToJson(s));
    const std::size_t total = job->traceSize();
    return Json{{"id", job->id()},
                {"offset", offset},
                {"total", total},
                {"state", jobStateName(job->state())},
                {"samples", samples}};
  });

  server.methods["job.wait"] = Method{
      false, [&server, findJob](const std::shared_ptr<Session>& s, const Request& r) -> std::optional<Json> {
        ParamReader p(r.params);
        p.allowOnly({"id", "timeout_s"});
        auto job = findJob(p);
        const double timeout_s = p.optionalNumber("timeout_s", 0.0, 3600.0).value_or(30.0);
        // Whichever comes first (job done, timer) answers; the other finds `answered` set.
        struct Wait {
          explicit Wait(asio::any_io_executor ex) : timer(ex) {}
          asio::steady_timer timer;
          bool answered = false;  // strand only
        };
        auto wait = std::make_shared<Wait>(asio::make_strand(server.io));
        auto answer = [s, r, job, wait](bool timed_out) {
          if (wait->answered) return;
          wait->answered = true;
          wait->timer.cancel();
          if (r.is_notification) return;
          Json j = job->record().toJson();
          j["timed_out"] = timed_out;
          s->respond(r.id, std::move(j));
        };
        wait->timer.expires_after(
            std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(timeout_s)));
        wait->timer.async_wait([s, answer](error_code ec) {
          if (!ec) s->post([answer] { answer(true); });
        });
        server.jobs->whenDone(job, [s, answer] { s->post([answer] { answer(false); }); });
        return std::nullopt;
      }};
}

}  // namespace twinsert::server
