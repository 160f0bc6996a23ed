// Private to the server's sources: the viewer's port (docs/viewer.md). It serves the page, its
// pinned libraries and the robot and part assets over HTTP, and carries the same JSON-RPC as the
// TCP port over a WebSocket at /rpc, one message per text frame, through the same Session
// (methods, token rule, limits, subscriptions). Runs on the server's io_context.
#pragma once

#include <cstdint>
#include <memory>

#include "http_routes.hpp"
#include "net.hpp"
#include "server_impl.hpp"

namespace twinsert::server {

class HttpServer {
 public:
  // Binds `address`. Throws std::runtime_error naming the address when it cannot.
  HttpServer(Server::Impl& server, const ListenAddress& address, ViewerFiles files);
  ~HttpServer();
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  std::uint16_t port() const;
  void start();  // begins accepting
  void stop();   // closes the acceptor; thread-safe, returns at once

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace twinsert::server
