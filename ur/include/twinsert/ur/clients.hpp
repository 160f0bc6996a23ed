// The PC's small clients for the robot's other sockets, each over tcp.hpp with a deadline on
// every call: the reverse-interface listener (PC port 50001), program delivery to the primary
// port (30001), the dashboard (29999), the Robotiq gripper (63352) and the FT300 stream (63351).
// RTDE is in rtde_client.hpp. None throws on what the robot sends; I/O failures are returned.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <thread>

#include "twinsert/core/cell_interface.hpp"
#include "twinsert/ur/dashboard.hpp"
#include "twinsert/ur/ft300.hpp"
#include "twinsert/ur/reverse_interface.hpp"
#include "twinsert/ur/robotiq.hpp"
#include "twinsert/ur/tcp.hpp"

namespace twinsert::ur {

// The PC side of the reverse interface: it listens, the robot's program connects (one client; a
// new connection replaces the old one, as the program is re-sent after a stop). An accept thread
// takes connections; send() is for the control thread.
class ReverseServer {
 public:
  ReverseServer() = default;
  ~ReverseServer();
  ReverseServer(const ReverseServer&) = delete;
  ReverseServer& operator=(const ReverseServer&) = delete;

  // Listens at `at` (port 0: any free port). Empty string on success, else why not.
  std::string listen(const TcpEndpoint& at);
  TcpEndpoint endpoint() const { return listener_.endpoint(); }
  void close();

  // Counts connections accepted so far; a new value means a new program run.
  std::uint64_t connections() const;
  bool robotConnected() const;
  // Blocks until the connection count exceeds `after`, or timeout_s passes.
  bool waitForConnection(std::uint64_t after, double timeout_s) const;
  // Sends one message to the connected program. False (and the connection is dropped) when it is
  // gone or does not take the 32 bytes within timeout_s; the program then is not running.
  bool send(const ReverseMessage& message, double timeout_s);
  void dropRobot();

 private:
  void acceptLoop();
  TcpListener listener_;
  std::thread acceptor_;
  mutable std::mutex mutex_;
  mutable std::condition_variable changed_;
  TcpStream robot_;
  std::uint64_t connections_ = 0;
  bool stopping_ = false;
};

// Sends a program to the primary port and closes the connection. Empty string on success.
std::string sendProgram(const TcpEndpoint& primary, const std::string& program, double timeout_s);

// Dashboard: one request, one reply line. Thread-safe (one request at a time).
class DashboardClient {
 public:
  // Connects and reads the banner. Empty string on success.
  std::string connect(const TcpEndpoint& robot, double timeout_s);
  void disconnect();
  // Wakes a request in flight (it fails at once); safe from any thread. disconnect() after.
  void shutdown() { stream_.shutdown(); }
  bool connected() const;
  // Sends the command and checks its reply. A lost connection or a timeout is UnexpectedReply
  // with `why` saying so (and the client disconnects).
  DashboardReply request(DashboardCommand command, double timeout_s, std::string_view program = {});

 private:
  mutable std::mutex mutex_;
  TcpStream stream_;
  protocol::LineDecoder lines_ = makeDashboardLineDecoder();
};

// Robotiq URCap socket: SET and GET with a deadline. Thread-safe (one request at a time).
class RobotiqClient {
 public:
  std::string connect(const TcpEndpoint& robot, double timeout_s);
  void disconnect();
  // Wakes a request in flight (it fails at once); safe from any thread. disconnect() after.
  void shutdown() { stream_.shutdown(); }
  bool connected() const;
  RobotiqCheck set(std::span<const RobotiqAssignment> assignments, double timeout_s);
  RobotiqCheck get(RobotiqVar var, double timeout_s);
  // Runs a sequence of robotiq.hpp (activation, move) within timeout_s in total; the last
  // PollUntil's first condition value is in the result's `value`.
  RobotiqCheck run(const std::vector<RobotiqStep>& steps, double timeout_s);

 private:
  // One reply: a whole line, or a complete-looking unterminated reply once the socket is quiet.
  std::optional<std::string> readReply(double timeout_s, std::string& why);
  // Sends one request line and reads its reply; nullopt with `why` on an I/O failure. Caller locks.
  std::optional<std::string> request(const std::string& line, double timeout_s, std::string& why);
  mutable std::mutex mutex_;
  TcpStream stream_;
  protocol::LineDecoder lines_ = makeRobotiqLineDecoder();
};

// FT300 stream: a reader thread keeps the latest wrench and counts frames.
class Ft300Client {
 public:
  Ft300Client() = default;
  ~Ft300Client();
  Ft300Client(const Ft300Client&) = delete;
  Ft300Client& operator=(const Ft300Client&) = delete;

  std::string connect(const TcpEndpoint& robot, double timeout_s);
  void disconnect();
  bool connected() const;
  struct Reading {
    core::Vector6d wrench = core::Vector6d::Zero();  // raw, sensor frame, N and N·m
    std::uint64_t frames = 0;                        // good frames since connect
    std::uint64_t malformed = 0;                     // malformed frames since connect
  };
  Reading latest() const;
  std::string lostReason() const;

 private:
  void readLoop();
  TcpStream stream_;
  std::thread reader_;
  mutable std::mutex mutex_;
  Reading latest_;
  bool running_ = false;
  std::string lost_;
};

}  // namespace twinsert::ur
