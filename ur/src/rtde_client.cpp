#include "twinsert/ur/rtde_client.hpp"

#include <array>
#include <chrono>
#include <deque>
#include <vector>

namespace twinsert::ur {

namespace {

using Clock = std::chrono::steady_clock;

// Reads until the decoder yields one known package (or fails); the handshake's one-reply-at-a-time
// reader. Unknown types are skipped, as the codec allows.
struct HandshakeReader {
  TcpStream& stream;
  RtdeDecoder& decoder;
  std::deque<RtdeEvent> pending;

  std::string next(double timeout_s, RtdePackage& out) {
    const auto deadline = Clock::now() + std::chrono::duration<double>(timeout_s);
    std::vector<RtdeEvent> events;
    std::array<std::uint8_t, 4096> buf{};
    for (;;) {
      while (!pending.empty()) {
        RtdeEvent e = std::move(pending.front());
        pending.pop_front();
        if (e.kind == RtdeEvent::Kind::FramingError) return "RTDE framing error: " + e.error;
        if (e.kind == RtdeEvent::Kind::Package) {
          out = std::move(e.package);
          return {};
        }
      }
      const double left = std::chrono::duration<double>(deadline - Clock::now()).count();
      if (left <= 0.0) return "no reply within " + std::to_string(timeout_s) + " s";
      std::size_t n = 0;
      const TcpStatus s = stream.readSome(buf, left, n);
      if (!s.ok())
        return s.kind == TcpStatus::Kind::Timeout ? "no reply within " + std::to_string(timeout_s) + " s"
                                                  : "connection lost: " + s.message;
      events.clear();
      decoder.feed(std::span<const std::uint8_t>(buf.data(), n), events);
      for (auto& e : events) pending.push_back(std::move(e));
    }
  }

  // The reply of `type`; a text message instead is the controller's refusal.
  std::string expect(RtdePackageType type, double timeout_s, RtdePackage& out) {
    for (;;) {
      if (std::string why = next(timeout_s, out); !why.empty()) return why;
      if (out.type == type) return {};
      if (out.type == RtdePackageType::TextMessage) {
        const auto t = parseRtdeTextMessage(out);
        return "the controller refused " + std::string(rtdePackageTypeName(type)) + ": " +
               (t.ok() ? t.value->source + ": " + t.value->message : t.message);
      }
      // A data package of an earlier session, or a reply we did not ask for: skip it.
    }
  }
};

}  // namespace

RtdeClient::~RtdeClient() { disconnect(); }

std::string RtdeClient::connect(const TcpEndpoint& robot, const RtdeClientOptions& options) {
  disconnect();
  TcpStream s;
  if (const TcpStatus c = TcpStream::connect(robot, options.handshake_timeout_s, s); !c.ok())
    return "RTDE " + robot.text() + ": " + c.message;
  RtdeDecoder decoder(4096);
  HandshakeReader reader{s, decoder, {}};
  const double t = options.handshake_timeout_s;
  auto send = [&](const std::vector<std::uint8_t>& bytes) { return s.writeAll(bytes, t); };
  auto fail = [&](const std::string& step, const std::string& why) {
    return "RTDE " + robot.text() + " " + step + ": " + why;
  };

  RtdePackage p;
  if (!send(encodeRtde(RtdeProtocolVersionRequest{})).ok()) return fail("version", "cannot send");
  if (auto why = reader.expect(RtdePackageType::RequestProtocolVersion, t, p); !why.empty())
    return fail("version", why);
  const auto v = parseRtdeProtocolVersionReply(p);
  if (!v.ok()) return fail("version", v.message);
  if (!v.value->accepted) return fail("version", "the controller does not speak protocol version 2");

  if (!send(encodeRtde(RtdeUrControlVersionRequest{})).ok()) return fail("controller version", "cannot send");
  if (auto why = reader.expect(RtdePackageType::GetUrControlVersion, t, p); !why.empty())
    return fail("controller version", why);
  const auto cv = parseRtdeUrControlVersion(p);
  if (!cv.ok()) return fail("controller version", cv.message);

  const double hz = options.frequency_hz > 0.0 ? options.frequency_hz : rtdeMaxFrequencyHz(*cv.value);
  if (const RtdeStatus fs = validateRtdeFrequency(hz, *cv.value); !fs.ok()) return fail("setup", fs.message);
  const std::vector<std::string> names = rtdeStateFieldNames();
  if (!send(encodeRtde(RtdeSetupOutputsRequest{hz, names})).ok()) return fail("setup", "cannot send");
  if (auto why = reader.expect(RtdePackageType::SetupOutputs, t, p); !why.empty()) return fail("setup", why);
  const auto recipe = parseRtdeSetupReply(p, RtdePackageType::SetupOutputs, names);
  if (!recipe.ok()) return fail("setup", std::string(rtdeErrorKind(recipe.error)) + ": " + recipe.message);

  if (!send(encodeRtde(RtdeStartRequest{})).ok()) return fail("start", "cannot send");
  if (auto why = reader.expect(RtdePackageType::Start, t, p); !why.empty()) return fail("start", why);
  const auto st = parseRtdeStartReply(p);
  if (!st.ok()) return fail("start", st.message);
  if (!st.value->accepted) return fail("start", "the controller refused to start the stream");

  stream_ = std::move(s);
  recipe_ = *recipe.value;
  version_ = *cv.value;
  frequency_hz_ = hz;
  std::lock_guard lock(mutex_);
  latest_.reset();
  lost_.clear();
  text_.clear();
  running_ = true;
  ++connections_;
  sequence_ = 0;
  // Packages that came with the start reply are not lost: the first pump() takes them.
  decoder_ = std::move(decoder);
  events_.assign(reader.pending.begin(), reader.pending.end());
  return {};
}

void RtdeClient::handle(const RtdeEvent& e) {
  if (e.kind == RtdeEvent::Kind::FramingError) return lose("framing error: " + e.error);
  if (e.kind != RtdeEvent::Kind::Package) return;
  if (e.package.type == RtdePackageType::TextMessage) {
    const auto t = parseRtdeTextMessage(e.package);
    text_ = t.ok() ? t.value->source + ": " + t.value->message : "unreadable text message";
    return;
  }
  if (e.package.type != RtdePackageType::Data) return;  // late replies
  const auto state = decodeRtdeState(e.package, recipe_);
  if (!state.ok()) return lose("bad data package: " + state.message);
  latest_ = Sample{*state.value, ++sequence_};
}

void RtdeClient::pump(double timeout_s) {
  std::array<std::uint8_t, 16384> buf{};
  std::size_t n = 0;
  TcpStatus s;
  if (events_.empty()) s = stream_.readSome(buf, timeout_s, n);
  if (!s.ok() && s.kind != TcpStatus::Kind::Timeout) {
    std::lock_guard lock(mutex_);
    if (running_) lose("connection lost: " + s.message);
    return;
  }
  decoder_.feed(std::span<const std::uint8_t>(buf.data(), n), events_);
  std::lock_guard lock(mutex_);
  for (const RtdeEvent& e : events_) {
    if (!running_) break;
    handle(e);
  }
  events_.clear();
}

void RtdeClient::lose(const std::string& why) {
  if (lost_.empty()) lost_ = why;
  running_ = false;
  changed_.notify_all();
}

void RtdeClient::disconnect() {
  {
    std::unique_lock lock(mutex_);
    if (running_ && lost_.empty()) lost_ = "disconnected";
    running_ = false;
    changed_.notify_all();
    stream_.shutdown();  // wakes a thread blocked in pump()
    changed_.wait(lock, [&] { return !reading_; });
  }
  stream_.close();
}

std::uint64_t RtdeClient::connectionCount() const {
  std::lock_guard lock(mutex_);
  return connections_;
}

bool RtdeClient::connected() const {
  std::lock_guard lock(mutex_);
  return running_;
}

RtdeUrControlVersion RtdeClient::controllerVersion() const { return version_; }
double RtdeClient::frequencyHz() const { return frequency_hz_; }

std::optional<RtdeClient::Sample> RtdeClient::latest() const {
  std::lock_guard lock(mutex_);
  return latest_;
}

std::optional<RtdeClient::Sample> RtdeClient::waitForState(std::uint64_t after_sequence, double timeout_s) {
  const auto deadline =
      Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(timeout_s));
  std::unique_lock lock(mutex_);
  for (;;) {
    if (latest_ && latest_->sequence > after_sequence) return latest_;
    if (!running_) return std::nullopt;
    const double left = std::chrono::duration<double>(deadline - Clock::now()).count();
    if (left <= 0.0) return std::nullopt;
    if (reading_) {
      // Another thread reads; it publishes what it gets.
      changed_.wait_until(lock, deadline,
                          [&] { return !reading_ || !running_ || (latest_ && latest_->sequence > after_sequence); });
      continue;
    }
    reading_ = true;
    lock.unlock();
    pump(left);
    lock.lock();
    reading_ = false;
    changed_.notify_all();
  }
}

std::string RtdeClient::lostReason() const {
  std::lock_guard lock(mutex_);
  return lost_;
}

std::string RtdeClient::lastTextMessage() const {
  std::lock_guard lock(mutex_);
  return text_;
}

}  // namespace twinsert::ur
