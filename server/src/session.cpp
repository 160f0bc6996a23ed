#include "session.hpp"

#include <algorithm>
#include <chrono>

namespace twinsert::server {

namespace {

constexpr std::size_t kDroppableBacklogBytes = 1 << 20;  // state notifications drop beyond this

}  // namespace

Session::Session(Server::Impl& server, asio::any_io_executor strand, std::uint64_t id)
    : server_(server),
      strand_(std::move(strand)),
      id_(id),
      state_timer_(strand_),
      stall_timer_(strand_),
      write_timer_(strand_),
      partial_timer_(strand_) {
  limits_.max_depth = server.options.max_json_depth;
}

void Session::start() {
  identifyPeer();
  server_.log.info("client_connected", "session", id_, "peer", peer_);
  readMore();
}

void Session::startRejected(const std::string& why) {
  identifyPeer();
  server_.log.throttled(LogLevel::Warn, "connection_refused", "peer", peer_, "why", why);
  sendMessage(protocol::errorResponse(nullptr, ErrorCode::Busy, why,
                                      Json{{"max_connections", server_.options.max_connections}}));
  closeAfterWrites();
}

void Session::closeAfterWrites() {
  if (closed_ || closing_) return;
  closing_ = true;
  // Posted: a handler that calls this queues its own response first.
  post([self = shared_from_this()] {
    if (!self->writing_) self->close();
  });
}

void Session::close() {
  if (closed_) return;
  closed_ = true;
  if (listener_) server_.jobs->removeListener(listener_);
  state_timer_.cancel();
  stall_timer_.cancel();
  write_timer_.cancel();
  partial_timer_.cancel();
  // Free what was queued, except the buffer a write in flight still reads.
  if (writing_ && !outbox_.empty()) {
    outbox_.erase(outbox_.begin() + 1, outbox_.end());
    queued_bytes_ = outbox_.front().size();
  } else {
    outbox_.clear();
    queued_bytes_ = 0;
  }
  closeTransport();
  server_.log.info("client_disconnected", "session", id_, "peer", peer_, "dropped_notifications", dropped_);
  std::lock_guard lock(server_.sessions_mutex);
  server_.sessions.erase(id_);
}

void Session::subscribe(bool job_events, double state_rate_hz) {
  if (job_events && !listener_) {
    std::weak_ptr<Session> weak = weak_from_this();
    listener_ = server_.jobs->addListener([weak](const Json& event) {
      if (auto s = weak.lock()) {
        s->post([s, event] {
          if (!s->closed()) s->sendMessage(protocol::notification("job.event", event));
        });
      }
    });
  } else if (!job_events && listener_) {
    server_.jobs->removeListener(listener_);
    listener_ = 0;
  }
  state_rate_hz_ = state_rate_hz;
  state_timer_.cancel();
  if (state_rate_hz_ > 0.0) scheduleState();
}

void Session::scheduleState() {
  state_timer_.expires_after(std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(1.0 / state_rate_hz_)));
  state_timer_.async_wait([self = shared_from_this(), generation = ++state_generation_](error_code ec) {
    if (ec || self->closed_ || generation != self->state_generation_ || self->state_rate_hz_ <= 0.0) return;
    self->sendMessage(protocol::notification("cell.state", self->server_.cellState()), /*droppable=*/true);
    self->scheduleState();
  });
}

void Session::messageReceived(std::string_view text) {
  protocol::ParsedLine parsed = protocol::parseRequestLine(text, limits_);
  if (!parsed.request) {
    if (parsed.error_response) sendMessage(*parsed.error_response);
    return;
  }
  dispatch(*parsed.request);
}

void Session::watchPartialMessage(bool partial, std::uint64_t complete, std::size_t pending_bytes) {
  partial_bytes_ = pending_bytes;
  if (!partial) {
    if (partial_timer_armed_) partial_timer_.cancel();
    partial_timer_armed_ = false;
    return;
  }
  if (partial_timer_armed_ && partial_after_ == complete) return;  // the same message: keep its deadline
  partial_timer_armed_ = true;
  partial_after_ = complete;
  partial_timer_.expires_after(seconds(server_.options.line_timeout_s));
  partial_timer_.async_wait([self = shared_from_this(), complete](error_code ec) {
    if (ec || self->closed_ || !self->partial_timer_armed_ || self->partial_after_ != complete) return;
    self->server_.log.throttled(LogLevel::Warn, "connection_dropped", "session", self->id_, "peer", self->peer_, "why",
                                "line_timeout", "pending_bytes", self->partial_bytes_);
    self->close();
  });
}

void Session::readDone() {
  if (stopped()) return;
  if (queued_bytes_ > readPauseBytes()) return pauseReading();
  readMore();
}

void Session::dispatch(const Request& request) {
  auto self = shared_from_this();
  auto it = server_.methods.find(request.method);
  try {
    if (it == server_.methods.end())
      throw ProtocolError(ErrorCode::MethodNotFound, "unknown method '" + protocol::brief(request.method) + "'",
                          Json{{"method", protocol::brief(request.method)}});
    if (it->second.mutating && server_.options.token && !authenticated)
      throw ProtocolError(ErrorCode::Unauthorized,
                          "method '" + request.method + "' changes the cell: call 'auth' with the token first");
    server_.log.debug("request", "session", id_, "method", request.method);
    std::optional<Json> result = it->second.handler(self, request);
    if (result && !request.is_notification) respond(request.id, std::move(*result));
  } catch (const ProtocolError& e) {
    server_.log.debug("request_error", "session", id_, "method", protocol::brief(request.method), "error", e.what());
    if (!request.is_notification) respondError(request.id, e);
  } catch (const std::exception& e) {
    server_.log.error("request_failed", "session", id_, "method", protocol::brief(request.method), "error", e.what());
    if (!request.is_notification)
      respondError(request.id, ProtocolError(ErrorCode::InternalError, std::string("internal error: ") + e.what()));
  }
}

void Session::send(std::string line, bool droppable) {
  if (closed_) return;
  const std::size_t limit = server_.options.max_write_queue_bytes;
  if (droppable && queued_bytes_ > std::min(kDroppableBacklogBytes, limit / 2)) {
    ++dropped_;  // a client that does not read loses state samples, never responses
    return;
  }
  if (queued_bytes_ + line.size() > limit) {
    // Responses are never dropped one by one (a client would wait forever for its answer): the
    // connection goes, and what it queued is freed.
    server_.log.throttled(LogLevel::Warn, "connection_dropped", "session", id_, "peer", peer_, "why",
                          "write_queue_full", "queued_bytes", queued_bytes_, "limit", limit);
    close();
    return;
  }
  queued_bytes_ += line.size();
  outbox_.push_back(std::move(line));
  if (!writing_) writeFront();
}

void Session::writeFront() {
  writing_ = true;
  watchWrite();
  const std::string& line = outbox_.front();
  const std::size_t size = std::min(kWriteChunkBytes, line.size() - write_offset_);
  writeChunk(line.data() + write_offset_, size, write_offset_ + size == line.size());
}

void Session::chunkWritten(const error_code& ec) {
  if (outbox_.empty()) return;  // closed meanwhile: the queue was freed
  ++writes_done_;
  if (ec || closed_) {
    writing_ = false;
    close();
    return;
  }
  const std::string& line = outbox_.front();
  write_offset_ += std::min(kWriteChunkBytes, line.size() - write_offset_);
  if (write_offset_ < line.size()) return writeFront();
  write_offset_ = 0;
  queued_bytes_ -= line.size();
  outbox_.pop_front();
  if (reading_paused_ && queued_bytes_ <= readPauseBytes() / 2) resumeReading();
  if (outbox_.empty()) {
    writing_ = false;
    write_timer_.cancel();
    if (closing_) close();
  } else {
    writeFront();
  }
}

std::size_t Session::readPauseBytes() const {
  return std::min<std::size_t>(std::size_t{256} * 1024, server_.options.max_write_queue_bytes / 2);
}

void Session::pauseReading() {
  reading_paused_ = true;
  stall_timer_.expires_after(seconds(server_.options.line_timeout_s));
  stall_timer_.async_wait([self = shared_from_this()](error_code ec) {
    if (ec || self->closed_ || !self->reading_paused_) return;
    self->dropStalled("reading paused");
  });
}

void Session::resumeReading() {
  reading_paused_ = false;
  stall_timer_.cancel();
  if (!stopped()) readMore();
}

void Session::watchWrite() {
  // Re-armed by each chunk: one that does not complete within line_timeout_s means a peer that
  // reads nothing, even one that sends nothing either (a subscriber that went away silently). A
  // slow reader of a long answer is not dropped: each chunk it takes is progress.
  write_timer_.expires_after(seconds(server_.options.line_timeout_s));
  write_timer_.async_wait([self = shared_from_this(), done = writes_done_](error_code ec) {
    if (ec || self->closed_ || !self->writing_ || self->writes_done_ != done) return;
    self->dropStalled("write not completing");
  });
}

void Session::dropStalled(const char* what) {
  server_.log.throttled(LogLevel::Warn, "connection_dropped", "session", id_, "peer", peer_, "why", "write_stalled",
                        "stall", what, "queued_bytes", queued_bytes_);
  close();
}

LineSession::LineSession(Server::Impl& server, tcp::socket socket, std::uint64_t id)
    : Session(server, socket.get_executor(), id), socket_(std::move(socket)), decoder_(server.options.max_line_bytes) {}

void LineSession::identifyPeer() {
  error_code ec;
  const auto peer = socket_.remote_endpoint(ec);
  peer_address_ = ec ? std::string("?") : peer.address().to_string();
  peer_ = ec ? std::string("?") : peer_address_ + ":" + std::to_string(peer.port());
  socket_.set_option(tcp::no_delay(true), ec);  // small request/response lines: latency matters
}

void LineSession::readMore() {
  auto self = std::static_pointer_cast<LineSession>(shared_from_this());
  socket_.async_read_some(asio::buffer(buffer_), [self](error_code ec, std::size_t n) {
    if (ec) {
      self->close();
      return;
    }
    if (self->stopped()) return;
    self->events_.clear();
    self->decoder_.feed(std::string_view(self->buffer_.data(), n), self->events_);
    for (auto& e : self->events_) {
      if (self->stopped()) return;  // e.g. an HTTP request line: nothing after it runs
      ++self->lines_seen_;
      self->handleLine(e);
    }
    if (self->stopped()) return;
    self->watchPartialMessage(self->decoder_.midLine(), self->lines_seen_, self->decoder_.pending());
    self->readDone();
  });
}

void LineSession::writeChunk(const char* data, std::size_t size, bool /*last*/) {
  auto self = std::static_pointer_cast<LineSession>(shared_from_this());
  asio::async_write(socket_, asio::buffer(data, size), [self](error_code ec, std::size_t) { self->chunkWritten(ec); });
}

void LineSession::closeTransport() {
  error_code ec;
  socket_.shutdown(tcp::socket::shutdown_both, ec);
  socket_.close(ec);
}

void LineSession::handleLine(protocol::DecodedLine& line) {
  if (line.kind == protocol::DecodedLine::Kind::Oversize) {
    server_.log.warn("line_too_long", "session", id_, "limit", decoder_.maxLineBytes());
    sendMessage(protocol::errorResponse(
        nullptr, ErrorCode::LineTooLong,
        "request line longer than " + std::to_string(decoder_.maxLineBytes()) + " bytes was discarded",
        Json{{"max_line_bytes", decoder_.maxLineBytes()}}));
    return;
  }
  if (line.text.empty()) return;  // blank lines are keep-alives
  if (protocol::looksLikeHttp(line.text)) {
    server_.log.throttled(LogLevel::Warn, "connection_dropped", "session", id_, "peer", peer_, "why", "http_request");
    sendMessage(
        protocol::errorResponse(nullptr, ErrorCode::InvalidRequest,
                                "this port speaks JSON-RPC 2.0 over JSON lines, not HTTP: the connection is closed"));
    closeAfterWrites();
    return;
  }
  messageReceived(line.text);
}

}  // namespace twinsert::server
