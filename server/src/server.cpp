#include "twinsert/server/server.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <thread>
#include "net.hpp"

#include "http_server.hpp"
#include "server_impl.hpp"
#include "session.hpp"
#include "twinsert/server/mirror_backend.hpp"

#ifndef TWINSERT_ASSETS_DIR
#define TWINSERT_ASSETS_DIR "assets"
#endif
#ifndef TWINSERT_VIEWER_DIR
#define TWINSERT_VIEWER_DIR "viewer"
#endif

namespace twinsert::server {

std::string readTokenFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("token file " + path + " cannot be read");
  std::string token;
  std::getline(in, token);
  const auto first = token.find_first_not_of(" \t\r\n");
  const auto last = token.find_last_not_of(" \t\r\n");
  if (first == std::string::npos) throw std::runtime_error("token file " + path + " holds no token on its first line");
  return token.substr(first, last - first + 1);
}

Server::Impl::Impl(ServerOptions o, Logger& l) : options(std::move(o)), log(l) {}
Server::Impl::~Impl() = default;

void Server::Impl::accept() {
  if (!acceptor || !acceptor->is_open()) return;
  acceptor->async_accept(asio::make_strand(io), [this](error_code ec, tcp::socket socket) {
    if (ec) {
      if (ec == asio::error::operation_aborted || !acceptor->is_open()) return;
      accept_backoff = nextAcceptBackoff(accept_backoff);
      log.throttled(LogLevel::Warn, "accept_failed", "error", ec.message(), "retry_in_ms",
                    std::chrono::duration_cast<std::chrono::milliseconds>(accept_backoff).count());
      accept_retry->expires_after(accept_backoff);
      accept_retry->async_wait([this](error_code wait_ec) {
        if (!wait_ec) accept();
      });
      return;
    }
    accept_backoff = SteadyClock::duration::zero();
    auto admitted =
        admitSession([&](std::uint64_t id) { return std::make_shared<LineSession>(*this, std::move(socket), id); });
    // start() touches the socket: run it on the session's strand.
    std::shared_ptr<Session> session = admitted.session;
    if (admitted.why)
      session->post([session, why = *admitted.why] { session->startRejected(why); });
    else
      session->post([session] { session->start(); });
    accept();
  });
}

void Server::Impl::registerMethods() {
  registerServerMethods(*this);
  registerCellMethods(*this);
  registerJobMethods(*this);
  registerPlanningMethods(*this);
}

Server::Server(ServerOptions options, Logger& log) : impl_(std::make_unique<Impl>(std::move(options), log)) {
  Impl& s = *impl_;
  ServerOptions& o = s.options;
  if (o.cell_file.empty()) o.cell_file = std::string(TWINSERT_ASSETS_DIR) + "/cells/dual_ur3.json";
  if (o.parts_dir.empty()) o.parts_dir = std::string(TWINSERT_ASSETS_DIR) + "/parts";
  if (o.backend.empty()) o.backend = availableBackends().front();
  if (o.max_queue < 1) throw std::invalid_argument("--queue must be at least 1");
  if (o.max_line_bytes < 64) throw std::invalid_argument("--max-line must be at least 64 bytes");
  if (o.max_connections < 1) throw std::invalid_argument("--max-connections must be at least 1");
  if (o.max_write_queue_bytes < 4096) throw std::invalid_argument("--max-write-queue must be at least 4096 bytes");
  if (!(o.line_timeout_s > 0.0) || !std::isfinite(o.line_timeout_s) || o.line_timeout_s > 86400.0)
    throw std::invalid_argument("--line-timeout must be in (0, 86400] seconds");
  if (o.max_json_depth < 3 || o.max_json_depth > protocol::JsonLimits::kLargestMaxDepth)
    throw std::invalid_argument("--max-depth must be in [3, " + std::to_string(protocol::JsonLimits::kLargestMaxDepth) +
                                "] (a request with params is 2 levels deep)");
  if (o.auth_failures_per_connection < 1 || o.auth_failures_per_peer < 1 || !(o.auth_window_s > 0.0))
    throw std::invalid_argument("auth limits must be positive");
  if (!isLoopbackAddress(o.listen.host) && !o.token)
    throw std::invalid_argument("listening on non-loopback address " + o.listen.host +
                                " requires --token-file (mutating methods then need 'auth')");
  if (o.http && !isLoopbackAddress(o.http->host) && !o.token)
    throw std::invalid_argument("the viewer on non-loopback address " + o.http->host +
                                " requires --token-file (mutating methods then need 'auth')");
  if (o.viewer_dir.empty()) o.viewer_dir = TWINSERT_VIEWER_DIR;
  s.cell = core::loadCell(o.cell_file);
  s.backend = makeBackend(o.backend, s.cell);
  if (!o.mirror.empty()) {
    if (o.mirror != "twin") throw std::invalid_argument("--mirror takes 'twin', got '" + o.mirror + "'");
    if (s.backend->kind() != "ur") throw std::invalid_argument("--mirror twin needs --backend ur");
    MirrorOptions m;
    m.max_tcp_divergence_m = o.mirror_max_tcp_divergence_m;
    m.max_force_divergence_n = o.mirror_max_force_divergence_n;
    s.backend = makeMirror(std::move(s.backend), s.cell, o.parts_dir, m);
  }
  for (int i = 0; i < static_cast<int>(s.cell.arms.size()); ++i) s.limits.push_back(s.backend->cell().limits(i));
  s.jobs = std::make_unique<JobStore>(log, o.journal_dir, o.max_queue);
  s.loop = std::make_unique<ControlLoop>(*s.backend, *s.jobs, log, o.realtime, o.job_watchdog_s);
  s.loop->setRealtimePriority(o.realtime_priority);
  s.planning = std::make_unique<PlanningService>(s.cell, o.parts_dir, log);
  s.auth_limiter = std::make_unique<AuthLimiter>(o.auth_failures_per_peer, seconds(o.auth_window_s));
  s.registerMethods();

  const tcp::endpoint endpoint(asio::ip::make_address(o.listen.host), o.listen.port);
  // The acceptor, its retry timer and the shutdown's close share one strand: with several I/O
  // threads, a close posted from run() must not race an accept being re-armed.
  s.accept_strand.emplace(asio::make_strand(s.io));
  s.acceptor.emplace(*s.accept_strand);
  s.accept_retry.emplace(*s.accept_strand);
  s.acceptor->open(endpoint.protocol());
  s.acceptor->set_option(tcp::acceptor::reuse_address(true));
  error_code ec;
  s.acceptor->bind(endpoint, ec);
  if (ec)
    throw std::runtime_error("cannot listen on " + o.listen.host + ":" + std::to_string(o.listen.port) + ": " +
                             ec.message());
  s.acceptor->listen();
  if (o.http) {
    const std::filesystem::path viewer(o.viewer_dir);
    s.http = std::make_unique<HttpServer>(
        s, *o.http, ViewerFiles{viewer / "page", viewer / "node_modules", std::filesystem::path(TWINSERT_ASSETS_DIR)});
    log.info("viewer_listening", "address", o.http->host, "port", s.http->port(), "page",
             "http://" + formatHostPort(o.http->host, s.http->port()) + "/");
  }
  log.info("server_listening", "address", o.listen.host, "port", port(), "backend", s.backend->kind(), "realtime",
           o.realtime ? "true" : "false", "auth", o.token ? "required" : "off");
}

Server::~Server() {
  // run() normally did this; a Server destroyed without running must still stop its threads.
  // stop(), not reset(): a planning task still running uses the service through this pointer.
  impl_->planning->stop();
  impl_->loop->stop("server destroyed");
}

std::uint16_t Server::port() const { return impl_->acceptor->local_endpoint().port(); }
std::optional<std::uint16_t> Server::httpPort() const {
  return impl_->http ? std::optional(impl_->http->port()) : std::nullopt;
}
ControlLoop& Server::controlLoop() { return *impl_->loop; }
JobStore& Server::jobs() { return *impl_->jobs; }

void Server::requestStop(const std::string& why) {
  std::lock_guard lock(impl_->stop_mutex);
  if (!impl_->stop_requested) {
    impl_->stop_requested = true;
    impl_->stop_reason = why;
  }
  impl_->stop_cv.notify_all();
}

void Server::run() {
  Impl& s = *impl_;
  std::optional<asio::signal_set> signals;
  if (s.options.handle_signals) {
    signals.emplace(s.io, SIGINT, SIGTERM);
    signals->async_wait([this](error_code ec, int signo) {
      if (!ec) requestStop(signo == SIGTERM ? "SIGTERM" : "SIGINT");
    });
  }
  s.loop->start();
  s.accept();
  if (s.http) s.http->start();
  auto work = asio::make_work_guard(s.io);
  std::vector<std::thread> threads;
  for (int i = 0; i < std::max(1, s.options.io_threads); ++i) threads.emplace_back([&s] { s.io.run(); });

  std::string why;
  {
    std::unique_lock lock(s.stop_mutex);
    s.stop_cv.wait(lock, [&s] { return s.stop_requested; });
    why = s.stop_reason;
  }
  s.log.info("server_stopping", "reason", why);
  asio::post(*s.accept_strand, [&s] {
    error_code ec;
    s.acceptor->close(ec);
    s.accept_retry->cancel();
  });
  if (s.http) s.http->stop();
  // Motion first, whatever planning is doing: a plan in progress is told to stop (cooperatively,
  // at its next check), the loop stops a running job's arm within a cycle and the job ends
  // interrupted ("stopped safely", trace kept). Then planning is joined, and jobs that a finishing
  // plan queued meanwhile are interrupted too.
  s.planning->cancel();
  s.loop->stop(why);
  s.planning->stop();
  s.jobs->interruptQueued("server stopped before the job started (" + why + ")");
  s.jobs->flushJournal();
  // Give queued responses (the shutdown reply, job.wait answers) a moment to reach their clients.
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  {
    std::lock_guard lock(s.sessions_mutex);
    for (auto& [id, weak] : s.sessions)
      if (auto session = weak.lock()) session->post([session] { session->close(); });
  }
  if (signals) signals->cancel();
  work.reset();
  // Bounded: whatever is still pending after this is abandoned.
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  s.io.stop();
  for (auto& t : threads) t.join();
  s.log.info("server_stopped", "reason", why);
}

}  // namespace twinsert::server
