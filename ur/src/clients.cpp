#include "twinsert/ur/clients.hpp"

#include <array>
#include <chrono>
#include <thread>
#include <vector>

namespace twinsert::ur {

namespace {
using Clock = std::chrono::steady_clock;
double secondsLeft(Clock::time_point deadline) {
  return std::chrono::duration<double>(deadline - Clock::now()).count();
}
Clock::time_point after(double s) {
  return Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s));
}
}  // namespace

// --- ReverseServer ------------------------------------------------------------------------------

ReverseServer::~ReverseServer() { close(); }

std::string ReverseServer::listen(const TcpEndpoint& at) {
  close();
  if (const TcpStatus s = TcpListener::listen(at, listener_, 1); !s.ok()) return "reverse interface: " + s.message;
  {
    std::lock_guard lock(mutex_);
    stopping_ = false;
  }
  acceptor_ = std::thread([this] { acceptLoop(); });
  return {};
}

void ReverseServer::acceptLoop() {
  for (;;) {
    TcpStream s;
    const TcpStatus st = listener_.accept(0.5, s);
    std::lock_guard lock(mutex_);
    if (stopping_) return;
    if (st.kind == TcpStatus::Kind::Closed) return;
    if (!st.ok()) continue;
    robot_ = std::move(s);  // the newest program run wins, as on the robot (one client)
    ++connections_;
    changed_.notify_all();
  }
}

void ReverseServer::close() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
    robot_.close();
  }
  listener_.shutdown();
  if (acceptor_.joinable()) acceptor_.join();
  listener_.close();
}

std::uint64_t ReverseServer::connections() const {
  std::lock_guard lock(mutex_);
  return connections_;
}

bool ReverseServer::robotConnected() const {
  std::lock_guard lock(mutex_);
  return robot_.isOpen();
}

bool ReverseServer::waitForConnection(std::uint64_t after_count, double timeout_s) const {
  std::unique_lock lock(mutex_);
  return changed_.wait_for(lock, std::chrono::duration<double>(timeout_s), [&] {
    return connections_ > after_count || stopping_;
  }) && connections_ > after_count;
}

bool ReverseServer::send(const ReverseMessage& message, double timeout_s) {
  std::lock_guard lock(mutex_);
  if (!robot_.isOpen()) return false;
  // The program never writes; readable means it closed (or sent garbage, which no program does).
  std::array<std::uint8_t, 64> scratch{};
  std::size_t n = 0;
  const TcpStatus r = robot_.readSome(scratch, 0.0, n);
  if (r.kind == TcpStatus::Kind::Closed || r.kind == TcpStatus::Kind::Error) {
    robot_.close();
    return false;
  }
  const ReverseBytes bytes = encodeReverseMessage(message);
  if (!robot_.writeAll(bytes, timeout_s).ok()) {
    robot_.close();
    return false;
  }
  return true;
}

void ReverseServer::dropRobot() {
  std::lock_guard lock(mutex_);
  robot_.close();
}

// --- program delivery ---------------------------------------------------------------------------

std::string sendProgram(const TcpEndpoint& primary, const std::string& program, double timeout_s) {
  TcpStream s;
  if (const TcpStatus c = TcpStream::connect(primary, timeout_s, s); !c.ok())
    return "primary interface " + primary.text() + ": " + c.message;
  if (const TcpStatus w = s.writeAll(program, timeout_s); !w.ok())
    return "primary interface " + primary.text() + ": " + w.message;
  return {};
}

// --- DashboardClient ----------------------------------------------------------------------------

std::string DashboardClient::connect(const TcpEndpoint& robot, double timeout_s) {
  std::lock_guard lock(mutex_);
  stream_.close();
  lines_ = makeDashboardLineDecoder();
  if (const TcpStatus c = TcpStream::connect(robot, timeout_s, stream_); !c.ok())
    return "dashboard " + robot.text() + ": " + c.message;
  // The banner, then requests.
  const auto deadline = after(timeout_s);
  std::vector<protocol::DecodedLine> got;
  std::array<std::uint8_t, 1024> buf{};
  while (got.empty()) {
    std::size_t n = 0;
    const TcpStatus r = stream_.readSome(buf, secondsLeft(deadline), n);
    if (!r.ok()) {
      stream_.close();
      return "dashboard " + robot.text() + ": no banner (" + r.message + ")";
    }
    lines_.feed(std::string_view(reinterpret_cast<const char*>(buf.data()), n), got);
  }
  if (got.front().kind != protocol::DecodedLine::Kind::Line || got.front().text != kDashboardBanner) {
    stream_.close();
    return "dashboard " + robot.text() + ": unexpected banner '" + got.front().text.substr(0, 64) + "'";
  }
  return {};
}

void DashboardClient::disconnect() {
  std::lock_guard lock(mutex_);
  stream_.close();
}

// Without the request lock: a request in flight must not block the control thread's check.
bool DashboardClient::connected() const { return stream_.isOpen(); }

DashboardReply DashboardClient::request(DashboardCommand command, double timeout_s, std::string_view program) {
  std::lock_guard lock(mutex_);
  DashboardReply fail;
  fail.error = DashboardError::UnexpectedReply;
  if (!stream_.isOpen()) {
    fail.why = "the dashboard is not connected";
    return fail;
  }
  const auto deadline = after(timeout_s);
  if (const TcpStatus w = stream_.writeAll(formatDashboardCommand(command, program), timeout_s); !w.ok()) {
    stream_.close();
    fail.why = "dashboard: " + w.message;
    return fail;
  }
  std::vector<protocol::DecodedLine> got;
  std::array<std::uint8_t, 1024> buf{};
  for (;;) {
    for (const auto& l : got)
      if (l.kind == protocol::DecodedLine::Kind::Line) return checkDashboardReply(command, l.text, program);
    got.clear();
    std::size_t n = 0;
    const TcpStatus r = stream_.readSome(buf, secondsLeft(deadline), n);
    if (!r.ok()) {
      stream_.close();
      fail.why = "dashboard: no reply to '" + std::string(dashboardCommandText(command)) + "' (" + r.message + ")";
      return fail;
    }
    lines_.feed(std::string_view(reinterpret_cast<const char*>(buf.data()), n), got);
  }
}

// --- RobotiqClient ------------------------------------------------------------------------------

std::string RobotiqClient::connect(const TcpEndpoint& robot, double timeout_s) {
  std::lock_guard lock(mutex_);
  stream_.close();
  lines_ = makeRobotiqLineDecoder();
  if (const TcpStatus c = TcpStream::connect(robot, timeout_s, stream_); !c.ok())
    return "gripper " + robot.text() + ": " + c.message;
  return {};
}

void RobotiqClient::disconnect() {
  std::lock_guard lock(mutex_);
  stream_.close();
}

// Without the request lock: the gripper worker's poll must not block the control thread's check
// (a priority inversion at 500 Hz).
bool RobotiqClient::connected() const { return stream_.isOpen(); }

std::optional<std::string> RobotiqClient::readReply(double timeout_s, std::string& why) {
  // The URCap ends replies without a newline. A pending reply is taken once it parses and no more
  // bytes come for a moment: 2 ms, far above loopback and LAN latency between the bytes of one write.
  constexpr double kQuiet_s = 0.002;
  const auto deadline = after(timeout_s);
  std::vector<protocol::DecodedLine> got;
  std::array<std::uint8_t, 512> buf{};
  for (;;) {
    for (auto& l : got)
      if (l.kind == protocol::DecodedLine::Kind::Line) return std::move(l.text);
    got.clear();
    const bool whole =
        !lines_.pendingText().empty() && parseRobotiqReply(lines_.pendingText()).kind != RobotiqReply::Kind::Invalid;
    const double wait = whole ? std::min(kQuiet_s, secondsLeft(deadline)) : secondsLeft(deadline);
    std::size_t n = 0;
    const TcpStatus r = stream_.readSome(buf, std::max(0.0, wait), n);
    if (r.kind == TcpStatus::Kind::Timeout && whole) return lines_.flush();
    if (!r.ok()) {
      stream_.close();
      why = "gripper: " + r.message;
      return std::nullopt;
    }
    lines_.feed(std::string_view(reinterpret_cast<const char*>(buf.data()), n), got);
  }
}

std::optional<std::string> RobotiqClient::request(const std::string& line, double timeout_s, std::string& why) {
  if (!stream_.isOpen()) {
    why = "the gripper is not connected";
    return std::nullopt;
  }
  if (const TcpStatus w = stream_.writeAll(line, timeout_s); !w.ok()) {
    stream_.close();
    why = "gripper: " + w.message;
    return std::nullopt;
  }
  return readReply(timeout_s, why);
}

RobotiqCheck RobotiqClient::set(std::span<const RobotiqAssignment> assignments, double timeout_s) {
  std::lock_guard lock(mutex_);
  RobotiqCheck fail;
  fail.error = RobotiqError::UnexpectedReply;
  const auto reply = request(formatRobotiqSet(assignments), timeout_s, fail.why);
  return reply ? checkRobotiqSetReply(*reply) : fail;
}

RobotiqCheck RobotiqClient::get(RobotiqVar var, double timeout_s) {
  std::lock_guard lock(mutex_);
  RobotiqCheck fail;
  fail.error = RobotiqError::UnexpectedReply;
  const auto reply = request(formatRobotiqGet(var), timeout_s, fail.why);
  return reply ? checkRobotiqGetReply(var, *reply) : fail;
}

RobotiqCheck RobotiqClient::run(const std::vector<RobotiqStep>& steps, double timeout_s) {
  const auto deadline = after(timeout_s);
  RobotiqCheck last;
  auto allHold = [&](const std::vector<RobotiqCondition>& conditions, bool& holds) {
    holds = true;
    for (const RobotiqCondition& c : conditions) {
      const RobotiqCheck g = get(c.var, std::max(0.01, secondsLeft(deadline)));
      if (!g.ok()) return g;
      last.value = g.value;
      holds = holds && c.holds(g.value);
    }
    return RobotiqCheck{};
  };
  for (const RobotiqStep& step : steps) {
    switch (step.kind) {
      case RobotiqStep::Kind::DoneIf: {
        bool holds = false;
        if (RobotiqCheck r = allHold(step.conditions, holds); !r.ok()) return r;
        if (holds) return last;
        break;
      }
      case RobotiqStep::Kind::Set: {
        if (RobotiqCheck r = set(step.assignments, std::max(0.01, secondsLeft(deadline))); !r.ok()) return r;
        break;
      }
      case RobotiqStep::Kind::Wait:
        // The activation's fixed wait (fact 23); a bounded sleep is the protocol here, not a sync.
        std::this_thread::sleep_for(std::chrono::duration<double>(std::min(step.wait_s, secondsLeft(deadline))));
        break;
      case RobotiqStep::Kind::PollUntil:
        for (;;) {
          bool holds = false;
          if (RobotiqCheck r = allHold(step.conditions, holds); !r.ok()) return r;
          if (holds) break;
          if (secondsLeft(deadline) <= 0.0) {
            RobotiqCheck t;
            t.error = RobotiqError::UnexpectedReply;
            t.why = "gripper: timed out waiting for " + std::string(robotiqVarName(step.conditions.front().var));
            return t;
          }
          std::this_thread::sleep_for(std::chrono::milliseconds(2));  // poll period of the URCap socket
        }
        break;
    }
  }
  return last;
}

// --- Ft300Client --------------------------------------------------------------------------------

Ft300Client::~Ft300Client() { disconnect(); }

std::string Ft300Client::connect(const TcpEndpoint& robot, double timeout_s) {
  disconnect();
  if (const TcpStatus c = TcpStream::connect(robot, timeout_s, stream_); !c.ok())
    return "FT300 " + robot.text() + ": " + c.message;
  {
    std::lock_guard lock(mutex_);
    latest_ = {};
    lost_.clear();
    running_ = true;
  }
  reader_ = std::thread([this] { readLoop(); });
  return {};
}

void Ft300Client::readLoop() {
  Ft300Decoder decoder;
  std::vector<Ft300Event> events;
  std::array<std::uint8_t, 4096> buf{};
  for (;;) {
    std::size_t n = 0;
    const TcpStatus s = stream_.readSome(buf, 1.0, n);
    std::lock_guard lock(mutex_);
    if (!running_) return;
    if (s.kind == TcpStatus::Kind::Timeout) continue;
    if (!s.ok()) {
      lost_ = "FT300 stream lost: " + s.message;
      running_ = false;
      return;
    }
    events.clear();
    decoder.feed(std::string_view(reinterpret_cast<const char*>(buf.data()), n), events);
    for (const Ft300Event& e : events) {
      if (e.kind == Ft300Event::Kind::Wrench) {
        latest_.wrench = e.wrench;
        ++latest_.frames;
      } else {
        ++latest_.malformed;
      }
    }
  }
}

void Ft300Client::disconnect() {
  {
    std::lock_guard lock(mutex_);
    running_ = false;
  }
  stream_.shutdown();
  if (reader_.joinable()) reader_.join();
  stream_.close();
}

bool Ft300Client::connected() const {
  std::lock_guard lock(mutex_);
  return running_;
}

Ft300Client::Reading Ft300Client::latest() const {
  std::lock_guard lock(mutex_);
  return latest_;
}

std::string Ft300Client::lostReason() const {
  std::lock_guard lock(mutex_);
  return lost_;
}

}  // namespace twinsert::ur
