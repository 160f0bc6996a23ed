// Private to the server's sources: Server::Impl, the Method table it dispatches on, and what the
// session, the method files (*_methods.cpp) and the JSON views share. Not public API.
#pragma once

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>
#include "net.hpp"

#include "net.hpp"
#include "twinsert/protocol/jsonrpc.hpp"
#include "twinsert/server/auth_limiter.hpp"
#include "twinsert/server/backend.hpp"
#include "twinsert/server/control_loop.hpp"
#include "twinsert/server/jobs.hpp"
#include "twinsert/server/planning_service.hpp"
#include "twinsert/server/server.hpp"

namespace twinsert::server {

using protocol::ErrorCode;
using protocol::ParamReader;
using protocol::ProtocolError;
using protocol::Request;

using SteadyClock = std::chrono::steady_clock;

inline SteadyClock::duration seconds(double s) {
  return std::chrono::duration_cast<SteadyClock::duration>(std::chrono::duration<double>(s));
}

// Out of descriptors (EMFILE) fails every accept at once: retrying at once would spin a core and
// flood the log. The wait after a failed accept doubles from 10 ms up to 1 s; the pending
// connection waits in the backlog.
inline SteadyClock::duration nextAcceptBackoff(SteadyClock::duration previous) {
  return std::clamp(previous * 2, SteadyClock::duration(std::chrono::milliseconds(10)),
                    SteadyClock::duration(std::chrono::seconds(1)));
}

class Session;
class HttpServer;

struct Method {
  bool mutating = false;
  // Returns the result, or nullopt when the handler replies later by itself.
  std::function<std::optional<Json>(const std::shared_ptr<Session>&, const Request&)> handler;
};

// A method that answers at once: fn(Session&, const ParamReader&) returns the result.
template <class Fn>
Method sync(bool mutating, Fn fn) {
  return Method{mutating, [fn](const std::shared_ptr<Session>& s, const Request& r) -> std::optional<Json> {
                  return fn(*s, ParamReader(r.params));
                }};
}

struct Server::Impl {
  Impl(ServerOptions o, Logger& l);
  ~Impl();

  ServerOptions options;
  Logger& log;
  core::CellDescription cell;
  std::unique_ptr<Backend> backend;
  std::vector<core::ArmLimits> limits;  // read once: the loop thread owns the backend afterwards
  std::unique_ptr<JobStore> jobs;
  std::unique_ptr<ControlLoop> loop;
  std::unique_ptr<PlanningService> planning;
  asio::io_context io;
  std::optional<tcp::acceptor> acceptor;
  std::map<std::string, Method> methods;

  std::mutex sessions_mutex;
  std::map<std::uint64_t, std::weak_ptr<Session>> sessions;
  std::uint64_t next_session = 1;
  std::optional<asio::strand<asio::io_context::executor_type>> accept_strand;
  std::optional<asio::steady_timer> accept_retry;  // backs off after a failed accept (out of descriptors)
  SteadyClock::duration accept_backoff{};
  std::unique_ptr<AuthLimiter> auth_limiter;
  std::unique_ptr<HttpServer> http;  // the viewer's port (--http), when asked for

  std::mutex stop_mutex;
  std::condition_variable stop_cv;
  bool stop_requested = false;
  std::string stop_reason;

  // A new connection's session, made by make(id), joins `sessions` unless the server is at its
  // connection limit (both ports count); `why` then says so, for Session::startRejected.
  template <class Make>
  auto admitSession(Make make) {
    struct Admitted {
      decltype(make(std::uint64_t{})) session;
      std::optional<std::string> why;
    } out;
    std::lock_guard lock(sessions_mutex);
    const std::uint64_t id = next_session++;
    out.session = make(id);
    if (sessions.size() < options.max_connections)
      sessions[id] = out.session;
    else
      out.why = "the server is at its connection limit (" + std::to_string(options.max_connections) + "); retry later";
    return out;
  }

  void accept();
  void registerMethods();
  Json cellState() const;
  Json describe() const;
};

// Method registration, one function a domain; Impl::registerMethods() calls them all.
void registerServerMethods(Server::Impl& server);    // server.info, auth, subscribe, unsubscribe, server.shutdown
void registerCellMethods(Server::Impl& server);      // cell.describe, cell.state, scene.reset
void registerJobMethods(Server::Impl& server);       // insert, execute, job.*
void registerPlanningMethods(Server::Impl& server);  // plan, plan.get, assemble

// The kept plan `params.plan_id` names; throws ProtocolError NotFound naming the field.
StoredPlan findPlan(const Server::Impl& server, const protocol::ParamReader& p);

}  // namespace twinsert::server
