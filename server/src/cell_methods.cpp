// Methods about the cell and its scene: cell.describe, cell.state, scene.reset, cell.startup,
// cell.unlock_protective_stop.
#include "net.hpp"
#include "server_impl.hpp"
#include "session.hpp"

namespace twinsert::server {

namespace {

// Answers a request from the control loop's task outcome, on the session's strand.
ControlLoop::TaskDone answerFromLoop(const std::shared_ptr<Session>& s, const Request& r, std::string what) {
  return [s, r, what = std::move(what)](Json result, std::exception_ptr error) {
    s->post([s, r, what, result = std::move(result), error] {
      if (r.is_notification) return;
      if (!error) return s->respond(r.id, result);
      try {
        std::rethrow_exception(error);
      } catch (const ProtocolError& e) {
        s->respondError(r.id, e);
      } catch (const std::exception& e) {
        s->respondError(r.id, ProtocolError(ErrorCode::BackendFault, what + " failed: " + e.what()));
      }
    });
  };
}

// The index of the arm params.<key> names; the error lists the cell's arms.
int armIndexOf(const Server::Impl& server, const ParamReader& p, const std::string& key) {
  const std::string name = p.string(key);
  const int index = server.cell.armIndex(name);
  if (index >= 0) return index;
  std::string names;
  for (const auto& a : server.cell.arms) names += (names.empty() ? "" : ", ") + a.name;
  std::string why = "must be one of " + names + ", got '";
  why += protocol::brief(name);
  why += "'";
  p.fail(key, why);
}

// The arms a request names: params.arm, or every arm.
std::vector<int> armsOf(const Server::Impl& server, const ParamReader& p) {
  if (p.has("arm")) return {armIndexOf(server, p, "arm")};
  std::vector<int> all;
  for (int i = 0; i < static_cast<int>(server.cell.arms.size()); ++i) all.push_back(i);
  return all;
}

// Polls the backend's start-up until every arm in `arms` has finished, or the deadline; answers once.
struct StartupWait : std::enable_shared_from_this<StartupWait> {
  StartupWait(Server::Impl& sv, std::shared_ptr<Session> ss, Request rq, std::vector<int> a, double timeout_s)
      : server(sv),
        session(std::move(ss)),
        request(std::move(rq)),
        arms(std::move(a)),
        timer(asio::make_strand(server.io)),
        deadline(SteadyClock::now() + seconds(timeout_s)) {}
  void poll() {
    bool finished = true, ready = true;
    std::string reasons;
    const bool timed_out = SteadyClock::now() > deadline;
    for (int arm : arms) {
      const Backend::StartupProgress p = server.backend->startupProgress(arm);
      finished = finished && p.finished;
      ready = ready && p.ready;
      if (!p.ready && (p.finished || timed_out))
        reasons +=
            (reasons.empty() ? "" : "; ") + server.cell.arms[static_cast<std::size_t>(arm)].name + ": " + p.reason;
    }
    if (!finished && !timed_out) {
      timer.expires_after(std::chrono::milliseconds(50));
      timer.async_wait([self = shared_from_this()](error_code ec) {
        if (!ec) self->poll();
      });
      return;
    }
    const Json connections = server.backend->connections();
    auto s = session;
    const Request r = request;
    s->post([s, r, ready, reasons, timed_out, connections] {
      if (r.is_notification) return;
      if (ready) return s->respond(r.id, Json{{"ready", true}, {"connections", connections}});
      s->respondError(r.id, ProtocolError(ErrorCode::BackendFault,
                                          timed_out ? "cell.startup timed out" + (reasons.empty() ? "" : ": " + reasons)
                                                    : "cell.startup failed: " + reasons,
                                          Json{{"connections", connections}}));
    });
  }
  Server::Impl& server;
  std::shared_ptr<Session> session;
  Request request;
  std::vector<int> arms;
  asio::steady_timer timer;
  SteadyClock::time_point deadline;
};

}  // namespace

void registerCellMethods(Server::Impl& server) {
  server.methods["cell.describe"] = sync(false, [&server](Session&, const ParamReader& p) {
    p.allowOnly({});
    return server.describe();
  });

  server.methods["cell.state"] = sync(false, [&server](Session&, const ParamReader& p) {
    p.allowOnly({});
    return server.cellState();
  });

  server.methods["scene.reset"] = Method{
      true, [&server](const std::shared_ptr<Session>& s, const Request& r) -> std::optional<Json> {
        if (!server.backend->supportsReset())
          throw ProtocolError(ErrorCode::NotSupported,
                              "scene.reset is not supported on the " + server.backend->kind() + " backend (twin only)");
        Json params = r.params;
        server.loop->runOnLoop(
            [&server, params](Backend& b) -> Json {
              // Nothing may move the scene under a running job; checked here, on the loop thread.
              if (server.loop->jobActive())
                throw ProtocolError(ErrorCode::Busy,
                                    "a job is running: scene.reset would pull the scene from under it (cancel it "
                                    "or wait for it)");
              return b.reset(ParamReader(params));
            },
            answerFromLoop(s, r, "scene.reset"));
        return std::nullopt;
      }};

  server.methods["cell.startup"] = Method{
      true, [&server](const std::shared_ptr<Session>& s, const Request& r) -> std::optional<Json> {
        ParamReader p(r.params);
        p.allowOnly({"arm", "timeout_s"});
        std::vector<int> arms = armsOf(server, p);
        const double timeout_s = p.optionalNumber("timeout_s", 0.1, 600.0).value_or(120.0);
        if (server.backend->connections().is_null())
          throw ProtocolError(ErrorCode::NotSupported, "cell.startup is not supported on the " +
                                                           server.backend->kind() + " backend (physical cell only)");
        const int which = arms.size() == 1 ? arms.front() : -1;
        auto wait = std::make_shared<StartupWait>(server, s, r, std::move(arms), timeout_s);
        server.loop->runOnLoop(
            [&server, which](Backend& b) -> Json {
              if (server.loop->jobActive())
                throw ProtocolError(ErrorCode::Busy, "a job is running: start-up waits until it ends");
              b.requestStartup(which);
              return nullptr;
            },
            [s, r, wait](Json, std::exception_ptr error) {
              if (!error) return asio::post(wait->timer.get_executor(), [wait] { wait->poll(); });
              answerFromLoop(s, r, "cell.startup")(nullptr, error);
            });
        return std::nullopt;
      }};

  server.methods["cell.unlock_protective_stop"] =
      Method{true, [&server](const std::shared_ptr<Session>& s, const Request& r) -> std::optional<Json> {
               ParamReader p(r.params);
               p.allowOnly({"arm"});
               const int index = armIndexOf(server, p, "arm");
               const std::string arm = server.cell.arms[static_cast<std::size_t>(index)].name;
               server.loop->runOnLoop(
                   [index, arm](Backend& b) -> Json {
                     const core::WriteResult w = b.cell().unlockProtectiveStop(index);
                     if (!w.ok()) throw ProtocolError(ErrorCode::BackendFault, w.message, Json{{"arm", arm}});
                     // The physical cell restarts its program after the unlock; cell.startup waits for it.
                     return Json{{"unlocked", true}, {"arm", arm}, {"restarting", !b.connections().is_null()}};
                   },
                   answerFromLoop(s, r, "cell.unlock_protective_stop"));
               return std::nullopt;
             }};
}

}  // namespace twinsert::server
