// Private to the server's sources: one client connection, whatever carries its messages. A Session
// dispatches each request message on Server::Impl's method table and writes the answers through a
// bounded queue (backpressure), with the timers that bound what a peer can hold. Its transports:
// LineSession (JSON lines on the TCP port, below) and WebSocketSession (one message per text frame
// on the viewer's port, http_server.cpp). Everything runs on the connection's strand unless marked
// otherwise.
#pragma once

#include <array>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "net.hpp"
#include "server_impl.hpp"
#include "twinsert/protocol/line_decoder.hpp"

namespace twinsert::server {

class Session : public std::enable_shared_from_this<Session> {
 public:
  static constexpr std::size_t kWriteChunkBytes = std::size_t{64} * 1024;

  virtual ~Session() = default;
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;

  // Identifies the peer, logs the connection and starts reading. Strand only.
  void start();

  // Over the connection limit: one error message, then the connection is closed (no request is
  // read). Strand only.
  void startRejected(const std::string& why);

  const std::string& peerAddress() const { return peer_address_; }
  std::uint64_t id() const { return id_; }
  const std::string& peer() const { return peer_; }

  // Thread-safe: posts onto this session's strand.
  void post(std::function<void()> f) { asio::post(strand_, std::move(f)); }
  void sendMessage(const Json& message, bool droppable = false) { send(protocol::serializeLine(message), droppable); }
  void respond(const Json& id, Json result) { sendMessage(protocol::resultResponse(id, std::move(result))); }
  void respondError(const Json& id, const ProtocolError& e) { sendMessage(protocol::errorResponse(id, e)); }

  // Stops reading; what is queued is still written, then the connection closes. Strand only.
  void closeAfterWrites();

  void close();

  bool authenticated = false;
  int auth_failures = 0;  // strand only
  bool closed() const { return closed_; }

  // Subscriptions (strand only).
  void subscribe(bool job_events, double state_rate_hz);
  bool jobEvents() const { return listener_ != 0; }
  double stateRate() const { return state_rate_hz_; }

 protected:
  // `strand`: the executor every handler of this connection runs on (its socket's).
  Session(Server::Impl& server, asio::any_io_executor strand, std::uint64_t id);

  // The transport. Each is called on the strand; the asynchronous ones report back through
  // messageReceived()/readDone() and writeDone().
  virtual void identifyPeer() = 0;  // sets peer_ and peer_address_
  virtual void readMore() = 0;      // one asynchronous read; its messages go to messageReceived()
  // Writes `size` bytes of a serialized message ('\n'-terminated; `last`: the chunk that ends it)
  // asynchronously, then calls chunkWritten(ec). A message goes out in chunks of at most
  // kWriteChunkBytes, so that a slow reader of a long answer shows progress (watchWrite()).
  virtual void writeChunk(const char* data, std::size_t size, bool last) = 0;
  virtual void closeTransport() = 0;  // closes the connection at once (called once, from close())

  // One request message (a line without its '\n', a WebSocket text frame).
  void messageReceived(std::string_view text);
  // A read's messages were handled: read again, or pause while the client does not read its answers.
  void readDone();
  void chunkWritten(const error_code& ec);
  bool stopped() const { return closed_ || closing_; }
  // After each read: `partial` when a message is begun and not ended (`pending_bytes` of it),
  // `complete` the count of messages ended so far. A message left partial for line_timeout_s (a
  // slowloris holding a buffer and a connection) drops the connection (`why=line_timeout`);
  // complete messages, however slow between them, never do.
  void watchPartialMessage(bool partial, std::uint64_t complete, std::size_t pending_bytes);

  Server::Impl& server_;
  protocol::JsonLimits limits_;
  asio::any_io_executor strand_;
  std::string peer_;          // address:port, for logs
  std::string peer_address_;  // address alone, for the auth limiter
  std::uint64_t id_;

 private:
  void scheduleState();
  void dispatch(const Request& request);
  void send(std::string line, bool droppable);
  void writeFront();  // the next chunk of outbox_.front()

  // Backpressure: while this much of the answers is still unwritten, the connection's requests
  // are not read, so a client that pipelines without reading costs neither CPU nor memory. A
  // client that stays unread for line_timeout_s is dropped (`why=write_stalled`): reading paused
  // that long, or one chunk of a write not completing that long (a client that sends nothing and
  // reads nothing of a stream it subscribed to).
  std::size_t readPauseBytes() const;
  void pauseReading();
  void resumeReading();
  void watchWrite();
  void dropStalled(const char* what);

  std::deque<std::string> outbox_;
  std::size_t queued_bytes_ = 0;
  std::size_t write_offset_ = 0;  // bytes of outbox_.front() written
  bool writing_ = false;
  bool closed_ = false;
  bool closing_ = false;  // no more reads; close once the queue is written
  std::uint64_t dropped_ = 0;
  std::uint64_t writes_done_ = 0;
  asio::steady_timer state_timer_;
  asio::steady_timer stall_timer_;
  asio::steady_timer write_timer_;
  asio::steady_timer partial_timer_;
  bool partial_timer_armed_ = false;
  std::uint64_t partial_after_ = 0;  // messages complete when the partial one began
  std::size_t partial_bytes_ = 0;
  bool reading_paused_ = false;  // backpressure: the client is not reading its answers
  std::uint64_t state_generation_ = 0;
  double state_rate_hz_ = 0.0;
  std::uint64_t listener_ = 0;
};

// JSON-RPC over JSON lines on the TCP port (docs/protocol.md).
class LineSession final : public Session {
 public:
  LineSession(Server::Impl& server, tcp::socket socket, std::uint64_t id);

 private:
  void identifyPeer() override;
  void readMore() override;
  void writeChunk(const char* data, std::size_t size, bool last) override;
  void closeTransport() override;

  void handleLine(protocol::DecodedLine& line);

  tcp::socket socket_;
  protocol::LineDecoder decoder_;
  std::vector<protocol::DecodedLine> events_;
  // 16 KiB, left uninitialised: an idle connection costs a few KB of RSS, not the whole buffer,
  // and one read's worth of pipelined requests ties up an I/O thread for less.
  std::array<char, 16 * 1024> buffer_;
  std::uint64_t lines_seen_ = 0;
};

}  // namespace twinsert::server
