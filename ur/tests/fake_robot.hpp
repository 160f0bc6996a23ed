// A one-connection fake robot socket for the client tests: it listens on a free loopback port and
// runs `serve` on the first connection, in its own thread. Tests synchronise on what the client
// receives (the clients' own waits), never on sleeps.
#pragma once

#include <functional>
#include <string>
#include <thread>

#include "twinsert/ur/tcp.hpp"

namespace twinsert::ur::testing {

class FakeRobot {
 public:
  explicit FakeRobot(std::function<void(TcpStream&)> serve) {
    if (!TcpListener::listen({"127.0.0.1", 0}, listener_).ok()) throw std::runtime_error("cannot listen");
    thread_ = std::thread([this, serve = std::move(serve)] {
      TcpStream s;
      if (listener_.accept(10.0, s).ok()) serve(s);
    });
  }
  ~FakeRobot() {
    listener_.shutdown();
    if (thread_.joinable()) thread_.join();
  }
  TcpEndpoint endpoint() const { return listener_.endpoint(); }

 private:
  TcpListener listener_;
  std::thread thread_;
};

// Reads until `bytes` bytes have arrived or the peer goes away.
inline std::string readExactly(TcpStream& s, std::size_t bytes, double timeout_s = 5.0) {
  std::string got;
  std::array<std::uint8_t, 4096> buf{};
  while (got.size() < bytes) {
    std::size_t n = 0;
    if (!s.readSome(std::span(buf.data(), std::min(buf.size(), bytes - got.size())), timeout_s, n).ok()) break;
    got.append(reinterpret_cast<const char*>(buf.data()), n);
  }
  return got;
}

// Reads one '\n'-terminated line (without it).
inline std::string readLine(TcpStream& s, double timeout_s = 5.0) {
  std::string got;
  std::array<std::uint8_t, 1> c{};
  for (;;) {
    std::size_t n = 0;
    if (!s.readSome(c, timeout_s, n).ok()) return got;
    if (c[0] == '\n') return got;
    got.push_back(static_cast<char>(c[0]));
  }
}

}  // namespace twinsert::ur::testing
