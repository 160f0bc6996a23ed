// The twinsert TCP server: JSON-RPC 2.0 over JSON lines (docs/protocol.md), many clients at once,
// one backend run by the control-loop thread, jobs queued and journaled.
//
// Threads: `io_threads` asio threads serve the sockets (each connection on its own strand, so its
// requests are handled in order while other connections proceed); the control-loop thread owns
// the backend; the journal thread writes and fsyncs. Queries read the control loop's snapshot and
// the job store, never the backend.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "twinsert/server/address.hpp"
#include "twinsert/server/log.hpp"

namespace twinsert::server {

class ControlLoop;
class JobStore;

struct ServerOptions {
  ListenAddress listen;
  // The viewer's port (docs/viewer.md): the page over HTTP and the same JSON-RPC over a WebSocket
  // at /rpc. Off when unset; the token rule of `listen` applies to it too.
  std::optional<ListenAddress> http;
  std::string viewer_dir;  // empty: the source tree's viewer/ (page/ and node_modules/ inside)
  std::string backend;     // empty: the first of availableBackends()
  // "twin": mirror mode on the ur backend (mirror_backend.hpp); empty: none.
  std::string mirror;
  double mirror_max_tcp_divergence_m = 0.01;
  double mirror_max_force_divergence_n = 40.0;
  std::string cell_file;  // empty: assets/cells/dual_ur3.json
  std::string parts_dir;  // empty: assets/parts
  bool realtime = false;
  // SCHED_FIFO priority (1-99) of the control-loop thread; 0 leaves it normal. For a physical cell
  // at 500 Hz (docs/ur.md); refusal is logged, not fatal.
  int realtime_priority = 0;
  std::optional<std::string> token;  // required of mutating methods when set
  std::optional<std::string> journal_dir;
  std::size_t max_line_bytes = 1 << 20;
  std::size_t max_queue = 8;
  int io_threads = 2;
  bool handle_signals = false;  // SIGINT/SIGTERM stop the server (the executable sets this)

  // Bounds on what one peer can make the server hold (docs/protocol.md, "Limits").
  std::size_t max_connections = 64;             // beyond it a new connection gets one error and is closed
  std::size_t max_write_queue_bytes = 8 << 20;  // responses queued for a client that does not read
  double line_timeout_s = 10.0;                 // a line begun but not ended within this drops the connection
  int max_json_depth = 64;                      // nesting of arrays and objects in a request line
  double job_watchdog_s = 900.0;                // controller time after which a running job is stopped
  // Failed `auth`: the connection is closed after this many; its peer address is refused `auth`
  // for auth_window_s after auth_failures_per_peer failures inside that window.
  int auth_failures_per_connection = 3;
  int auth_failures_per_peer = 10;
  double auth_window_s = 60.0;
};

// Reads a token file: its first line, trimmed. Throws std::runtime_error naming the file when it
// cannot be read or holds no token.
std::string readTokenFile(const std::string& path);

class Server {
 public:
  // Loads the cell, creates the backend and the job store (restoring the journal), binds the
  // listening socket. Throws std::runtime_error / std::invalid_argument with a clear message, e.g.
  // for a non-loopback address without a token.
  Server(ServerOptions options, Logger& log);
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  std::uint16_t port() const;                     // the bound port (useful with port 0)
  std::optional<std::uint16_t> httpPort() const;  // the viewer's bound port, when --http was given

  // Serves until requestStop(): stops motion safely, flushes the journal, closes connections.
  void run();
  // Thread-safe; returns at once.
  void requestStop(const std::string& why);

  ControlLoop& controlLoop();
  JobStore& jobs();

  struct Impl;  // defined in server/src/server_impl.hpp; public only so that its sessions can name it

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace twinsert::server
