// The socket servers: one acceptor per listening socket, one session (reader) thread and one
// writer thread per connection. Sessions decode with the shared codecs and change the controller
// state under Impl::m; what they send goes through Connection's queue.
#include <algorithm>
#include <array>
#include <cstring>
#include <stdexcept>

#include "emulator_impl.hpp"
#include "twinsert/protocol/line_decoder.hpp"
#include "twinsert/ur/dashboard.hpp"
#include "twinsert/ur/realtime.hpp"
#include "twinsert/ur/robotiq.hpp"

namespace twinsert::ursim {

std::string_view socketKindName(SocketKind kind) {
  switch (kind) {
    case SocketKind::Rtde:
      return "rtde";
    case SocketKind::Dashboard:
      return "dashboard";
    case SocketKind::Primary:
      return "primary";
    case SocketKind::Gripper:
      return "gripper";
    case SocketKind::Ft300:
      return "ft300";
    case SocketKind::Reverse:
      return "reverse";
    case SocketKind::Control:
      return "control";
  }
  return "unknown";
}

std::optional<SocketKind> socketKindFromName(std::string_view name) {
  for (SocketKind k : {SocketKind::Rtde, SocketKind::Dashboard, SocketKind::Primary, SocketKind::Gripper,
                       SocketKind::Ft300, SocketKind::Reverse})
    if (socketKindName(k) == name) return k;
  return std::nullopt;
}

// --- Connection

Connection::Connection(ur::TcpStream stream, SocketKind kind, int arm, std::uint64_t id, const std::atomic<bool>* split,
                       std::size_t max_queue)
    : stream_(std::move(stream)), kind_(kind), arm_(arm), id_(id), split_(split), max_queue_(max_queue) {}

Connection::~Connection() {
  close();
  if (writer_.joinable()) writer_.join();
}

void Connection::startWriter() {
  writer_ = std::thread([this] { writerLoop(); });
}

bool Connection::send(std::string bytes, Clock::time_point not_before) {
  bool overflow = false;
  {
    std::lock_guard l(m_);
    if (closed_) return false;
    if (queue_.empty() && !writing_ && not_before == Clock::time_point{} && !split_->load()) {
      // Nothing ahead of it: written from the caller's thread at once, without waking the writer
      // (a state package reaches the PC one thread hop sooner). What the socket does not take now
      // is queued for the writer.
      std::size_t sent = 0;
      const ur::TcpStatus st =
          stream_.writeSome(std::span(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size()), sent);
      if (!st.ok()) {
        closed_ = true;
        stream_.shutdown();
        cv_.notify_all();
        return false;
      }
      if (sent == bytes.size()) return true;
      bytes.erase(0, sent);
    }
    if (queue_.size() >= max_queue_) {
      overflow = true;
    } else {
      queue_.push_back({std::move(bytes), not_before});
    }
  }
  if (overflow) {
    close();  // a peer that does not read is dropped (fact 18)
    return false;
  }
  cv_.notify_all();
  return true;
}

void Connection::flushAndClose(double timeout_s) {
  {
    std::unique_lock l(m_);
    cv_.wait_for(l, std::chrono::duration<double>(timeout_s), [&] { return closed_ || (queue_.empty() && !writing_); });
  }
  close();
}

bool Connection::send(const std::vector<std::uint8_t>& bytes, Clock::time_point not_before) {
  return send(std::string(bytes.begin(), bytes.end()), not_before);
}

void Connection::close() {
  {
    std::lock_guard l(m_);
    if (closed_.exchange(true)) {
      return;
    }
  }
  stream_.shutdown();
  cv_.notify_all();
}

void Connection::writerLoop() {
  std::unique_lock l(m_);
  for (;;) {
    cv_.wait(l, [&] { return closed_ || !queue_.empty(); });
    if (closed_) return;
    const Clock::time_point due = queue_.front().not_before;
    if (due != Clock::time_point{} && Clock::now() < due) {
      cv_.wait_until(l, due, [&] { return closed_.load(); });
      continue;
    }
    std::string bytes = std::move(queue_.front().bytes);
    queue_.pop_front();
    writing_ = true;
    l.unlock();
    bool ok = true;
    if (split_->load()) {
      // Fault: every byte in its own write (TCP_NODELAY makes each its own segment).
      for (std::size_t i = 0; i < bytes.size() && ok; ++i)
        ok = stream_.writeAll(std::string_view(&bytes[i], 1), kWriteTimeoutS).ok();
    } else {
      ok = stream_.writeAll(bytes, kWriteTimeoutS).ok();
    }
    l.lock();
    writing_ = false;
    cv_.notify_all();
    if (!ok) {
      l.unlock();
      close();
      return;
    }
  }
}

// --- listeners

void UrEmulator::Impl::openListeners() {
  auto open = [&](const std::string& address, int port, SocketKind kind, int arm) -> int {
    auto lst = std::make_unique<ur::TcpListener>();
    const ur::TcpStatus st = ur::TcpListener::listen({address, port}, *lst);
    if (!st.ok())
      throw std::runtime_error("cannot listen on " + address + ":" + std::to_string(port) + " (" +
                               std::string(socketKindName(kind)) + "): " + st.message);
    const int bound = lst->endpoint().port;
    listeners.push_back(std::move(lst));
    ur::TcpListener* raw = listeners.back().get();
    acceptors.emplace_back([this, raw, kind, arm] { acceptLoop(raw, kind, arm); });
    return bound;
  };
  try {
    for (std::size_t i = 0; i < arms.size(); ++i) {
      ArmCtl& a = *arms[i];
      const int arm = static_cast<int>(i);
      const std::string& at = a.cfg.robot_address;
      ur::RobotPorts& p = a.cfg.ports;
      p.dashboard = open(at, p.dashboard, SocketKind::Dashboard, arm);
      p.primary = open(at, p.primary, SocketKind::Primary, arm);
      p.rtde = open(at, p.rtde, SocketKind::Rtde, arm);
      p.gripper = open(at, p.gripper, SocketKind::Gripper, arm);
      p.ft300 = open(at, p.ft300, SocketKind::Ft300, arm);
      if (opt.secondary_port)
        a.secondary_port = open(at, opt.free_ports ? 0 : ur::kSecondaryPort, SocketKind::Primary, arm);
    }
    if (opt.control_socket) {
      const int port = open("127.0.0.1", opt.control_port, SocketKind::Control, -1);
      std::lock_guard l(m);
      control_at = {"127.0.0.1", port};
    }
  } catch (...) {
    {
      std::lock_guard l(m);
      stopping = true;
    }
    for (auto& lst : listeners) lst->shutdown();
    for (auto& t : acceptors)
      if (t.joinable()) t.join();
    acceptors.clear();
    listeners.clear();
    throw;
  }
}

void UrEmulator::Impl::acceptLoop(ur::TcpListener* listener, SocketKind kind, int arm) {
  for (;;) {
    {
      std::lock_guard l(m);
      if (stopping) return;
    }
    ur::TcpStream s;
    const ur::TcpStatus st = listener->accept(0.5, s);
    reap();
    if (st.kind == ur::TcpStatus::Kind::Timeout) continue;
    std::lock_guard l(m);
    if (stopping) return;
    if (!st.ok()) {
      if (st.kind == ur::TcpStatus::Kind::Closed) return;
      continue;
    }
    Connection* c = adopt(std::move(s), kind, arm);
    if (kind == SocketKind::Rtde) arms[static_cast<std::size_t>(arm)]->rtde_out[c] = RtdeOut{};
  }
}

Connection* UrEmulator::Impl::adopt(ur::TcpStream stream, SocketKind kind, int arm) {
  const std::atomic<bool>* split = arm >= 0 ? &arms[static_cast<std::size_t>(arm)]->split : &never_split;
  // 10 s of states at the maximum rate for RTDE (fact 18); generous elsewhere.
  const std::size_t max_queue = kind == SocketKind::Rtde ? static_cast<std::size_t>(10.0 * max_rtde_hz) : 4096;
  connections.push_back(std::make_unique<Connection>(std::move(stream), kind, arm, next_conn_id++, split, max_queue));
  Connection* c = connections.back().get();
  c->startWriter();
  c->reader = std::thread([this, c] { runSession(*c); });
  return c;
}

void UrEmulator::Impl::reap() {
  std::vector<std::unique_ptr<Connection>> done;
  {
    std::lock_guard l(m);
    for (auto it = connections.begin(); it != connections.end();) {
      if ((*it)->reader_done.load()) {
        done.push_back(std::move(*it));
        it = connections.erase(it);
      } else {
        ++it;
      }
    }
  }
  for (auto& c : done)
    if (c->reader.joinable()) c->reader.join();
}

void UrEmulator::Impl::runSession(Connection& c) {
  try {
    switch (c.kind()) {
      case SocketKind::Rtde:
        rtdeSession(c);
        break;
      case SocketKind::Dashboard:
        dashboardSession(c);
        break;
      case SocketKind::Primary:
        primarySession(c);
        break;
      case SocketKind::Gripper:
        gripperSession(c);
        break;
      case SocketKind::Ft300:
        drainSession(c);
        break;
      case SocketKind::Reverse:
        reverseSession(c);
        break;
      case SocketKind::Control:
        controlSession(c);
        break;
    }
  } catch (const std::exception& e) {
    log(std::string(socketKindName(c.kind())) + " session ended by an error: " + e.what());
  }
  c.close();
  {
    std::lock_guard l(m);
    if (c.arm() >= 0) {
      ArmCtl& a = *arms[static_cast<std::size_t>(c.arm())];
      a.rtde_out.erase(&c);
      for (auto it = a.input_owner.begin(); it != a.input_owner.end();)
        it = it->second == &c ? a.input_owner.erase(it) : std::next(it);
      if (a.reverse == &c) {
        // The PC closed the reverse socket (or a fault dropped it): the script's read fails and the
        // program ends.
        a.reverse = nullptr;
        text(a, "External Control: the reverse socket was closed", 1);
        stopProgram(a, "reverse socket closed", true);
      }
    }
  }
  c.reader_done = true;
}

namespace {

// Reads into `buf`; false when the connection is over. Timeouts are not the end.
bool readChunk(Connection& c, std::array<std::uint8_t, 4096>& buf, std::size_t& n) {
  for (;;) {
    if (c.closed()) return false;
    const ur::TcpStatus st = c.stream().readSome(buf, 0.5, n);
    if (st.ok()) return n > 0 || !c.closed();
    if (st.kind != ur::TcpStatus::Kind::Timeout) return false;
  }
}

}  // namespace

// --- RTDE (facts 13-18)

void UrEmulator::Impl::rtdeSession(Connection& c) {
  using ur::RtdePackageType;
  ur::RtdeDecoder decoder;
  std::vector<ur::RtdeEvent> events;
  std::array<std::uint8_t, 4096> buf{};
  std::vector<ur::RtdeRecipe> input_recipes;
  std::uint8_t next_id = 1;
  ArmCtl& a = *arms[static_cast<std::size_t>(c.arm())];
  auto textToClient = [&](const std::string& msg) {
    log(a.cfg.arm + ": RTDE: " + msg);
    ur::RtdeTextMessage t;
    t.message = msg.substr(0, 255);
    t.source = "twinsert-ursim";
    t.warning_level = 1;
    c.send(ur::encodeRtde(t));
  };
  std::size_t n = 0;
  while (readChunk(c, buf, n)) {
    events.clear();
    decoder.feed(std::span<const std::uint8_t>(buf.data(), n), events);
    for (const ur::RtdeEvent& ev : events) {
      if (ev.kind == ur::RtdeEvent::Kind::FramingError) {
        textToClient("RTDE framing error, closing the connection: " + ev.error);
        c.flushAndClose(1.0);  // the text goes out before the socket does
        return;
      }
      if (ev.kind == ur::RtdeEvent::Kind::UnknownType) {
        textToClient("unknown RTDE package type " + std::to_string(static_cast<int>(ev.package.type)));
        continue;
      }
      const ur::RtdePackage& p = ev.package;
      std::lock_guard l(m);
      switch (p.type) {
        case RtdePackageType::RequestProtocolVersion: {
          const auto r = ur::parseRtdeProtocolVersionRequest(p);
          const bool ok = r.ok() && r.value->version == ur::kRtdeProtocolVersion;
          if (!r.ok()) textToClient(r.message);
          c.send(ur::encodeRtde(ur::RtdeProtocolVersionReply{ok}));
          break;
        }
        case RtdePackageType::GetUrControlVersion:
          if (const auto r = ur::parseRtdeUrControlVersionRequest(p); !r.ok()) textToClient(r.message);
          c.send(ur::encodeRtde(urcontrol_version));
          break;
        case RtdePackageType::SetupOutputs: {
          const auto r = ur::parseRtdeSetupOutputsRequest(p);
          if (!r.ok()) {
            textToClient(r.message);
            break;
          }
          const ur::RtdeStatus f = ur::validateRtdeFrequency(r.value->frequency_hz, urcontrol_version);
          if (!f.ok()) {
            // Refused: the text says why; the reply marks every variable so the client cannot use it.
            textToClient(f.message);
            ur::RtdeSetupReply reply;
            reply.setup = RtdePackageType::SetupOutputs;
            reply.recipe_id = 0;
            reply.types.assign(r.value->names.size(), std::string(ur::kRtdeNotFound));
            c.send(ur::encodeRtde(reply));
            break;
          }
          ur::RtdeSetupAnswer ans = ur::answerRtdeSetup(RtdePackageType::SetupOutputs, next_id, r.value->names);
          if (ans.recipe) {
            ++next_id;
            RtdeOut& out = a.rtde_out[&c];
            out.recipe = ans.recipe;
            out.every_n = std::max(1, static_cast<int>(std::lround(max_rtde_hz / r.value->frequency_hz)));
          } else {
            textToClient("setup outputs: a variable is not found");
          }
          c.send(ur::encodeRtde(ans.reply));
          break;
        }
        case RtdePackageType::SetupInputs: {
          const auto r = ur::parseRtdeSetupInputsRequest(p);
          if (!r.ok()) {
            textToClient(r.message);
            break;
          }
          ur::RtdeSetupAnswer ans = ur::answerRtdeSetup(RtdePackageType::SetupInputs, next_id, r.value->names);
          bool in_use = false;
          for (std::size_t i = 0; i < r.value->names.size(); ++i) {
            auto it = a.input_owner.find(r.value->names[i]);
            if (it != a.input_owner.end() && it->second != &c) {
              ans.reply.types[i] = std::string(ur::kRtdeInUse);
              in_use = true;
            }
          }
          if (in_use) {
            ans.recipe.reset();
            ans.reply.recipe_id = 0;
            textToClient("setup inputs: a variable is in use by another client");
          }
          if (ans.recipe) {
            ++next_id;
            for (const auto& name : r.value->names) a.input_owner[name] = &c;
            input_recipes.push_back(*ans.recipe);
          }
          c.send(ur::encodeRtde(ans.reply));
          break;
        }
        case RtdePackageType::Start: {
          if (const auto r = ur::parseRtdeStartRequest(p); !r.ok()) textToClient(r.message);
          RtdeOut& out = a.rtde_out[&c];
          const bool ok = out.recipe.has_value();
          if (!ok) textToClient("start: no output recipe was set up");
          out.started = ok;
          c.send(ur::encodeRtde(ur::RtdeStartReply{ok}));
          break;
        }
        case RtdePackageType::Pause: {
          if (const auto r = ur::parseRtdePauseRequest(p); !r.ok()) textToClient(r.message);
          a.rtde_out[&c].started = false;
          c.send(ur::encodeRtde(ur::RtdePauseReply{true}));
          break;
        }
        case RtdePackageType::Data: {
          const std::uint8_t id = p.payload.empty() ? 0 : p.payload[0];
          auto it = std::find_if(input_recipes.begin(), input_recipes.end(),
                                 [&](const ur::RtdeRecipe& rc) { return rc.id == id; });
          if (it == input_recipes.end()) {
            textToClient("data package for unknown input recipe " + std::to_string(id));
            break;
          }
          const auto values = ur::decodeRtdeData(p, *it);
          if (!values.ok()) {
            textToClient(values.message);
            break;
          }
          for (std::size_t i = 0; i < it->names.size(); ++i) a.inputs[it->names[i]] = (*values.value)[i];
          break;
        }
        case RtdePackageType::TextMessage:
          break;  // a client's text is not for the controller
      }
    }
  }
}

// --- dashboard (facts 19-20)

void UrEmulator::Impl::dashboardSession(Connection& c) {
  c.send(ur::formatDashboardBanner());
  protocol::LineDecoder lines = ur::makeDashboardLineDecoder();
  std::vector<protocol::DecodedLine> out;
  std::array<std::uint8_t, 4096> buf{};
  std::size_t n = 0;
  while (readChunk(c, buf, n)) {
    out.clear();
    lines.feed(std::string_view(reinterpret_cast<const char*>(buf.data()), n), out);
    for (const auto& line : out) {
      if (line.kind == protocol::DecodedLine::Kind::Oversize) {
        c.send(std::string("could not understand: '<line too long>'\n"));
        continue;
      }
      c.send(dashboardReply(c.arm(), line.text));
    }
  }
}

// --- primary / secondary: programs (facts 6, 8)

void UrEmulator::Impl::primarySession(Connection& c) {
  ur::ProgramReceiver receiver;
  std::vector<ur::PrimaryEvent> events;
  std::array<std::uint8_t, 4096> buf{};
  std::size_t n = 0;
  while (readChunk(c, buf, n)) {
    events.clear();
    receiver.feed(std::string_view(reinterpret_cast<const char*>(buf.data()), n), events);
    std::lock_guard l(m);
    ArmCtl& a = *arms[static_cast<std::size_t>(c.arm())];
    for (const auto& ev : events) {
      switch (ev.kind) {
        case ur::PrimaryEvent::Kind::Program:
          handleProgram(a, ev.text);
          break;
        case ur::PrimaryEvent::Kind::Command:
          if (!ev.text.empty()) log(a.cfg.arm + ": primary: ignored line '" + protocol::brief(ev.text) + "'");
          break;
        case ur::PrimaryEvent::Kind::Oversize:
          stopProgram(a, "another program was sent", true);
          text(a, "twinsert-ursim refused a program over " + std::to_string(ur::kMaxProgramBytes) + " bytes", 1);
          break;
      }
    }
  }
}

// --- Robotiq 2F-85 (facts 22-24)

void UrEmulator::Impl::gripperSession(Connection& c) {
  protocol::LineDecoder lines = ur::makeRobotiqLineDecoder();
  std::vector<protocol::DecodedLine> out;
  std::vector<std::string> replies;
  std::array<std::uint8_t, 4096> buf{};
  std::size_t n = 0;
  while (readChunk(c, buf, n)) {
    out.clear();
    replies.clear();
    lines.feed(std::string_view(reinterpret_cast<const char*>(buf.data()), n), out);
    {
      std::lock_guard l(m);
      ArmCtl& a = *arms[static_cast<std::size_t>(c.arm())];
      for (const auto& line : out) {
        if (line.kind == protocol::DecodedLine::Kind::Oversize) {
          log(a.cfg.arm + ": gripper: oversize request dropped");
          continue;
        }
        std::string r = gripperReply(a, line.text);
        if (!r.empty()) replies.push_back(std::move(r));
      }
    }
    if (!replies.empty()) c.send(ur::joinRobotiqReplies(replies));
  }
}

void UrEmulator::Impl::drainSession(Connection& c) {
  std::array<std::uint8_t, 4096> buf{};
  std::size_t n = 0;
  while (readChunk(c, buf, n)) {
  }
}

// --- the reverse interface (we are its client, as the robot is)

void UrEmulator::Impl::reverseSession(Connection& c) {
  if (opt.realtime_priority > 0)
    if (const std::string why = ur::setThreadRealtimePriority(opt.realtime_priority); !why.empty())
      log("reverse reader: " + why);
  ur::ReverseDecoder decoder;
  std::vector<ur::ReverseDecode> msgs;
  std::array<std::uint8_t, 4096> buf{};
  std::size_t n = 0;
  while (readChunk(c, buf, n)) {
    msgs.clear();
    decoder.feed(std::span<const std::uint8_t>(buf.data(), n), msgs);
    if (msgs.empty()) continue;
    const auto at = Clock::now();
    {
      std::lock_guard l(m);
      ArmCtl& a = *arms[static_cast<std::size_t>(c.arm())];
      if (a.reverse != &c) return;
      for (const auto& d : msgs) a.inbox.push_back({d, at, last_state_cycle});
      // Bounded: a PC that floods is not buffered without end (the newest messages are kept).
      while (a.inbox.size() > 1024) a.inbox.pop_front();
    }
    cv.notify_all();
  }
}

// --- control socket

void UrEmulator::Impl::controlSession(Connection& c) {
  protocol::LineDecoder lines(64 * 1024);
  std::vector<protocol::DecodedLine> out;
  std::array<std::uint8_t, 4096> buf{};
  std::size_t n = 0;
  while (readChunk(c, buf, n)) {
    out.clear();
    lines.feed(std::string_view(reinterpret_cast<const char*>(buf.data()), n), out);
    for (const auto& line : out) {
      protocol::Json reply;
      if (line.kind == protocol::DecodedLine::Kind::Oversize) {
        reply = protocol::Json{{"error", "request line over 65536 bytes"}};
      } else {
        const protocol::JsonParse p = protocol::parseJson(line.text);
        reply = p.value ? control(*p.value) : protocol::Json{{"error", "not JSON: " + p.error}};
      }
      c.send(protocol::serializeLine(reply));
    }
  }
}

}  // namespace twinsert::ursim
