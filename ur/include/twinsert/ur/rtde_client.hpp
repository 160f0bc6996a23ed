// The PC's RTDE client (robot port 30004): the handshake, then the state stream. The controller's
// clock drives the backend: waitForState() blocks until a package newer than the one the caller
// has, so UrCell's cycle is the controller's cycle.
//
// There is no reader thread: the thread that waits reads the socket itself (one at a time; others
// that wait meanwhile take what it publishes), so a package wakes the control thread directly,
// without a hop through another thread. That is one wake-up less between a state and its servo
// message at 500 Hz. A client that nobody waits on does not read: the backend's loop waits every
// cycle.
//
// Handshake (UR_PROTOCOLS.md facts 13-18, rtde.hpp): protocol version 2 must be accepted; the
// URControl version gives the generation and the frequency limit; the state recipe
// (kRtdeStateFields) is set up at `frequency_hz`; start must be accepted. Each step waits at most
// the handshake timeout. NOT_FOUND, IN_USE, a refused version or start, a text message during the
// handshake and a framing error are errors that name what happened; the client then holds no
// connection.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "twinsert/ur/rtde.hpp"
#include "twinsert/ur/tcp.hpp"

namespace twinsert::ur {

struct RtdeClientOptions {
  double frequency_hz = 0.0;         // 0: the controller's maximum (125 Hz CB3, 500 Hz e-Series)
  double handshake_timeout_s = 2.0;  // per handshake step
};

class RtdeClient {
 public:
  RtdeClient() = default;
  ~RtdeClient();  // disconnects
  RtdeClient(const RtdeClient&) = delete;
  RtdeClient& operator=(const RtdeClient&) = delete;

  // Connects and handshakes, then starts the reader thread. Returns an empty string on success,
  // otherwise why not (the connection is closed).
  std::string connect(const TcpEndpoint& robot, const RtdeClientOptions& options = {});
  void disconnect();

  bool connected() const;
  // Counts successful connects; packages' sequence numbers restart at 1 with each.
  std::uint64_t connectionCount() const;
  RtdeUrControlVersion controllerVersion() const;  // valid after connect()
  double frequencyHz() const;                      // the frequency the recipe runs at

  struct Sample {
    RtdeState state;
    std::uint64_t sequence = 0;  // 1 for the first package, +1 per package
  };
  // The latest package, if any since connect().
  std::optional<Sample> latest() const;
  // Blocks until a package with sequence > after_sequence arrives (returns the newest), the stream
  // ends, or timeout_s passes (nullopt in both cases: see lostReason()). Thread-safe.
  std::optional<Sample> waitForState(std::uint64_t after_sequence, double timeout_s);
  // Why the stream ended (socket closed, framing error, wrong package), empty while it runs.
  std::string lostReason() const;
  // The last text message the controller sent ("source: message"), empty if none.
  std::string lastTextMessage() const;

 private:
  // One read of at most timeout_s and the packages it completes; by the thread that holds reading_.
  void pump(double timeout_s);
  void handle(const RtdeEvent& e);    // under mutex_
  void lose(const std::string& why);  // under mutex_

  TcpStream stream_;
  RtdeRecipe recipe_;
  RtdeUrControlVersion version_;
  double frequency_hz_ = 0.0;
  RtdeDecoder decoder_{4096};      // the reading thread's
  std::vector<RtdeEvent> events_;  // the reading thread's scratch; the handshake's leftovers first
  std::uint64_t sequence_ = 0;     // packages decoded on this connection

  mutable std::mutex mutex_;
  mutable std::condition_variable changed_;
  std::optional<Sample> latest_;
  bool running_ = false;
  bool reading_ = false;  // a thread is in pump()
  std::uint64_t connections_ = 0;
  std::string lost_;
  std::string text_;
};

}  // namespace twinsert::ur
