// Methods about the server and the connection itself: server.info, auth, subscribe, unsubscribe,
// server.shutdown.
#include <cmath>
#include <mutex>

#include "server_impl.hpp"
#include "session.hpp"

#ifndef TWINSERT_VERSION
#define TWINSERT_VERSION "0.0.0"
#endif

namespace twinsert::server {

namespace {

// Constant-time comparison: the token check must not leak a prefix through timing.
bool tokensEqual(const std::string& a, const std::string& b) {
  unsigned char diff = a.size() == b.size() ? 0 : 1;
  for (std::size_t i = 0; i < a.size(); ++i)
    diff |= static_cast<unsigned char>(a[i] ^ b[i % (b.size() ? b.size() : 1)]);
  return diff == 0 && !b.empty();
}

}  // namespace

void registerServerMethods(Server::Impl& server) {
  server.methods["server.info"] = sync(false, [&server](Session& s, const ParamReader& p) {
    p.allowOnly({});
    Json names = Json::array();
    for (const auto& [name, m] : server.methods) names.push_back(name);
    return Json{{"name", "twinsert-server"},
                {"version", TWINSERT_VERSION},
                {"protocol_version", protocol::kProtocolVersion},
                {"backend", server.backend->kind()},
                {"backends_available", availableBackends()},
                {"connections", server.backend->connections()},
                {"realtime", server.options.realtime},
                {"control_period_s", server.loop->controlPeriod()},
                {"auth_required", server.options.token.has_value()},
                {"authenticated", s.authenticated || !server.options.token},
                {"journal", server.options.journal_dir ? Json(*server.options.journal_dir) : Json(nullptr)},
                {"max_line_bytes", server.options.max_line_bytes},
                {"max_queue", server.options.max_queue},
                {"limits",
                 {{"max_connections", server.options.max_connections},
                  {"max_write_queue_bytes", server.options.max_write_queue_bytes},
                  {"line_timeout_s", server.options.line_timeout_s},
                  {"max_json_depth", server.options.max_json_depth},
                  {"job_watchdog_s", server.options.job_watchdog_s},
                  {"auth_failures_per_connection", server.options.auth_failures_per_connection},
                  {"auth_failures_per_peer", server.options.auth_failures_per_peer},
                  {"auth_window_s", server.options.auth_window_s}}},
                {"methods", names}};
  });

  server.methods["auth"] = sync(false, [&server](Session& s, const ParamReader& p) {
    p.allowOnly({"token"});
    const std::string token = p.string("token");
    if (!server.options.token) return Json{{"authenticated", true}, {"required", false}};
    // Any auth call that does not succeed leaves the connection unauthenticated.
    s.authenticated = false;
    const auto now = SteadyClock::now();
    if (const auto wait = server.auth_limiter->retryAfter(s.peerAddress(), now)) {
      server.log.throttled(LogLevel::Warn, "auth_refused", "session", s.id(), "peer", s.peer(), "retry_after_s", *wait);
      throw ProtocolError(ErrorCode::Unauthorized,
                          "too many failed auth attempts from " + s.peerAddress() + "; retry in " +
                              std::to_string(static_cast<int>(std::ceil(*wait))) + " s",
                          Json{{"retry_after_s", *wait}});
    }
    if (!tokensEqual(token, *server.options.token)) {
      server.auth_limiter->recordFailure(s.peerAddress(), now);
      server.log.throttled(LogLevel::Warn, "auth_failed", "session", s.id(), "peer", s.peer());
      const bool last = ++s.auth_failures >= server.options.auth_failures_per_connection;
      if (last) s.closeAfterWrites();
      throw ProtocolError(ErrorCode::Unauthorized, last ? "wrong token; " + std::to_string(s.auth_failures) +
                                                              " failed attempts on this connection: it is closed"
                                                        : std::string("wrong token"));
    }
    s.auth_failures = 0;
    s.authenticated = true;
    return Json{{"authenticated", true}, {"required", true}};
  });

  server.methods["subscribe"] = sync(false, [](Session& s, const ParamReader& p) {
    p.allowOnly({"events", "state_rate_hz"});
    bool job_events = s.jobEvents();
    double rate = s.stateRate();
    if (p.has("events")) {
      const Json& e = p.raw("events");
      if (!e.is_array()) p.fail("events", "must be an array of \"job\" and/or \"state\"");
      bool state = false;
      for (const auto& x : e) {
        if (x == "job")
          job_events = true;
        else if (x == "state")
          state = true;
        else
          p.fail("events", "unknown event stream " + protocol::briefJson(x) + " (known: \"job\", \"state\")");
      }
      if (state && rate <= 0.0) rate = 10.0;
    }
    if (auto r = p.optionalNumber("state_rate_hz", 0.1, 125.0)) rate = *r;
    s.subscribe(job_events, rate);
    return Json{{"job_events", job_events}, {"state_rate_hz", rate}};
  });

  server.methods["unsubscribe"] = sync(false, [](Session& s, const ParamReader& p) {
    p.allowOnly({"events"});
    bool job_events = false;
    double rate = 0.0;
    if (p.has("events")) {
      const Json& e = p.raw("events");
      if (!e.is_array()) p.fail("events", "must be an array of \"job\" and/or \"state\"");
      job_events = s.jobEvents();
      rate = s.stateRate();
      for (const auto& x : e) {
        if (x == "job")
          job_events = false;
        else if (x == "state")
          rate = 0.0;
        else
          p.fail("events", "unknown event stream " + protocol::briefJson(x) + " (known: \"job\", \"state\")");
      }
    }
    s.subscribe(job_events, rate);
    return Json{{"job_events", job_events}, {"state_rate_hz", rate}};
  });

  server.methods["server.shutdown"] = sync(true, [&server](Session&, const ParamReader& p) {
    p.allowOnly({});
    // After this response is queued: the stop sequence lets writes drain before closing.
    asio::post(server.io, [&server] {
      std::lock_guard lock(server.stop_mutex);
      if (!server.stop_requested) {
        server.stop_requested = true;
        server.stop_reason = "server.shutdown request";
      }
      server.stop_cv.notify_all();
    });
    return Json{{"stopping", true}};
  });
}

}  // namespace twinsert::server
