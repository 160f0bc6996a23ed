// Boost.Beast lives in this file alone: it is slow to compile, and nothing else needs it.
#include "http_server.hpp"

#include <atomic>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <optional>
#include <string>

#include "session.hpp"

namespace twinsert::server {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;

namespace {

constexpr std::size_t kMaxHeaderBytes = std::size_t{16} * 1024;
constexpr std::size_t kMaxBodyBytes = std::size_t{16} * 1024;  // the port serves GET and HEAD: no request has a body
constexpr const char* kServerName = "twinsert";

std::string_view view(beast::string_view s) { return {s.data(), s.size()}; }

// One message per text frame, through the same Session as a JSON-lines connection.
class WebSocketSession final : public Session {
 public:
  WebSocketSession(Server::Impl& server, beast::tcp_stream stream, std::uint64_t id)
      : Session(server, stream.get_executor(), id), ws_(std::move(stream)) {}

  // Completes the handshake of `request`, then serves the session, or with `reject_why` sends one
  // error and closes it (over the connection limit).
  void accept(const http::request<http::string_body>& request, std::optional<std::string> reject_why);

 private:
  std::shared_ptr<WebSocketSession> self() { return std::static_pointer_cast<WebSocketSession>(shared_from_this()); }
  void identifyPeer() override;
  void readMore() override;
  void writeChunk(const char* data, std::size_t size, bool last) override;
  void closeTransport() override;
  void handleMessage();

  websocket::stream<beast::tcp_stream> ws_;
  beast::flat_buffer buffer_;
  std::uint64_t messages_seen_ = 0;
};

void WebSocketSession::accept(const http::request<http::string_body>& request, std::optional<std::string> reject_why) {
  identifyPeer();
  beast::get_lowest_layer(ws_).expires_never();  // the WebSocket's own timeouts take over
  websocket::stream_base::timeout timeout{};
  timeout.handshake_timeout = seconds(server_.options.line_timeout_s);
  timeout.idle_timeout = websocket::stream_base::none();  // an idle client is fine, as on the TCP port
  timeout.keep_alive_pings = false;
  ws_.set_option(timeout);
  ws_.set_option(websocket::stream_base::decorator(
      [](websocket::response_type& response) { response.set(http::field::server, kServerName); }));
  ws_.read_message_max(server_.options.max_line_bytes);
  ws_.text(true);  // every message this server sends is JSON text
  ws_.async_accept(request, [self = self(), why = std::move(reject_why)](error_code ec) {
    if (ec) {
      self->server_.log.throttled(LogLevel::Warn, "websocket_handshake_failed", "peer", self->peer_, "error",
                                  ec.message());
      self->close();
    } else if (why) {
      self->startRejected(*why);
    } else {
      self->start();
    }
  });
}

void WebSocketSession::identifyPeer() {
  error_code ec;
  auto& socket = beast::get_lowest_layer(ws_).socket();
  const auto peer = socket.remote_endpoint(ec);
  peer_address_ = ec ? std::string("?") : peer.address().to_string();
  peer_ = ec ? std::string("?") : peer_address_ + ":" + std::to_string(peer.port());
  socket.set_option(tcp::no_delay(true), ec);
}

void WebSocketSession::readMore() {
  // Some of a message at a time (read_some), so that a message left half sent can be timed out.
  ws_.async_read_some(buffer_, 0, [self = self()](error_code ec, std::size_t) {
    if (ec) {
      if (ec == websocket::error::message_too_big)
        self->server_.log.throttled(LogLevel::Warn, "connection_dropped", "session", self->id_, "peer", self->peer_,
                                    "why", "frame_too_long", "limit", self->server_.options.max_line_bytes);
      self->close();
      return;
    }
    if (self->stopped()) return;
    const bool partial = !self->ws_.is_message_done();
    if (!partial) ++self->messages_seen_;
    self->watchPartialMessage(partial, self->messages_seen_, self->buffer_.size());
    if (partial) return self->readMore();
    self->handleMessage();
    self->readDone();
  });
}

void WebSocketSession::handleMessage() {
  const std::string_view text(static_cast<const char*>(buffer_.data().data()), buffer_.size());
  if (!ws_.got_text()) {
    sendMessage(protocol::errorResponse(nullptr, ErrorCode::InvalidRequest,
                                        "binary frames are not read: send each JSON-RPC message as one text frame"));
  } else if (!text.empty()) {  // an empty frame is a keep-alive, as a blank line is
    messageReceived(text);
  }
  buffer_.consume(buffer_.size());
  if (buffer_.capacity() > kWriteChunkBytes) buffer_.shrink_to_fit();  // one long message: not kept
}

void WebSocketSession::writeChunk(const char* data, std::size_t size, bool last) {
  // The session queues '\n'-terminated lines; a message carries its text without the newline.
  if (last && size > 0 && data[size - 1] == '\n') --size;
  ws_.async_write_some(last, asio::buffer(data, size),
                       [self = self()](error_code ec, std::size_t) { self->chunkWritten(ec); });
}

void WebSocketSession::closeTransport() {
  auto& stream = beast::get_lowest_layer(ws_);
  error_code ec;
  stream.socket().shutdown(tcp::socket::shutdown_both, ec);
  stream.close();
}

}  // namespace

struct HttpServer::Impl {
  Impl(Server::Impl& s, ListenAddress a, ViewerFiles f)
      : server(s),
        listen(std::move(a)),
        files(std::move(f)),
        strand(asio::make_strand(s.io)),
        acceptor(strand),
        retry(strand) {}

  void accept();

  Server::Impl& server;
  ListenAddress listen;
  ViewerFiles files;
  asio::strand<asio::io_context::executor_type> strand;
  tcp::acceptor acceptor;
  asio::steady_timer retry;
  SteadyClock::duration backoff{};
  std::uint16_t port = 0;
  // HTTP connections, WebSocket sessions apart. Shared: a connection whose handler was still
  // queued when the server stopped is destroyed with the io_context, after this Impl.
  std::shared_ptr<std::atomic<std::size_t>> connections = std::make_shared<std::atomic<std::size_t>>(0);
};

namespace {

// One HTTP/1.1 connection: GET and HEAD of the viewer's files, keep-alive, until it asks for the
// WebSocket, which then becomes a WebSocketSession.
class HttpConnection : public std::enable_shared_from_this<HttpConnection> {
 public:
  HttpConnection(HttpServer::Impl& http, tcp::socket socket)
      : http_(http), open_(http.connections), stream_(std::move(socket)) {
    ++*open_;
  }
  ~HttpConnection() { --*open_; }
  HttpConnection(const HttpConnection&) = delete;
  HttpConnection& operator=(const HttpConnection&) = delete;

  void read();
  void refuse(http::status status, std::string why);  // one answer, then the connection closes

 private:
  void handle(const http::request<http::string_body>& request);
  void serveFile(const http::request<http::string_body>& request);
  void upgrade(const http::request<http::string_body>& request);
  void answer(const http::request<http::string_body>& request, http::status status, std::string why);
  void answerText(http::status status, std::string why, unsigned version, bool keep_alive);
  template <class Body>
  void send(http::response<Body> response);
  void shutdown();

  HttpServer::Impl& http_;  // used by handlers only, which run while the server does
  std::shared_ptr<std::atomic<std::size_t>> open_;
  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
};

void HttpConnection::read() {
  parser_.emplace();
  parser_->header_limit(kMaxHeaderBytes);
  parser_->body_limit(kMaxBodyBytes);
  // A request must arrive whole within line_timeout_s (slowloris), as a line on the TCP port.
  stream_.expires_after(seconds(http_.server.options.line_timeout_s));
  http::async_read(stream_, buffer_, *parser_, [self = shared_from_this()](error_code ec, std::size_t) {
    if (ec == http::error::header_limit)
      return self->refuse(http::status::request_header_fields_too_large, "headers over 16 KiB");
    if (ec == http::error::body_limit) return self->refuse(http::status::payload_too_large, "body over 16 KiB");
    if (ec) return self->shutdown();  // closed, timed out, or not HTTP
    self->handle(self->parser_->release());
  });
}

void HttpConnection::handle(const http::request<http::string_body>& request) {
  const std::string_view host = view(request[http::field::host]);
  if (!hostIsThisServer(host, http_.listen, http_.port))
    return answer(request, http::status::forbidden,
                  "Host '" + std::string(host.substr(0, 100)) + "' does not name this server");
  const std::string_view target = view(request.target());
  if (target.substr(0, target.find('?')) == "/rpc") {
    if (!websocket::is_upgrade(request))
      return answer(request, http::status::upgrade_required, "/rpc is the WebSocket of the JSON-RPC API");
    const auto origin_field = request.find(http::field::origin);
    const std::optional<std::string_view> origin =
        origin_field == request.end() ? std::nullopt : std::optional(view(origin_field->value()));
    if (!originAllowed(origin, host)) {
      http_.server.log.throttled(LogLevel::Warn, "websocket_refused", "origin", std::string(origin->substr(0, 100)));
      return answer(request, http::status::forbidden,
                    "Origin '" + std::string(origin->substr(0, 100)) + "' is not this server's page");
    }
    // A client speaks after the handshake's answer; bytes already here would be lost in the
    // hand-over to the WebSocket.
    if (buffer_.size() != 0)
      return answer(request, http::status::bad_request, "data sent before the WebSocket handshake was answered");
    return upgrade(request);
  }
  if (request.method() != http::verb::get && request.method() != http::verb::head)
    return answer(request, http::status::method_not_allowed, "only GET and HEAD");
  serveFile(request);
}

void HttpConnection::serveFile(const http::request<http::string_body>& request) {
  std::string why;
  const auto resolved = resolveHttpTarget(view(request.target()), http_.files, why);
  if (!resolved) return answer(request, http::status::not_found, why);
  http::file_body::value_type body;
  error_code ec;
  body.open(resolved->file.c_str(), beast::file_mode::scan, ec);
  if (ec) return answer(request, http::status::not_found, "cannot be read");
  const auto fill = [&](auto& response) {
    response.set(http::field::server, kServerName);
    response.set(http::field::content_type, resolved->content_type);
    response.set(http::field::cache_control, resolved->immutable ? "max-age=3600" : "no-cache");
    response.set("X-Content-Type-Options", "nosniff");
    response.keep_alive(request.keep_alive());
  };
  if (request.method() == http::verb::head) {
    http::response<http::empty_body> response{http::status::ok, request.version()};
    fill(response);
    response.content_length(body.size());
    return send(std::move(response));
  }
  http::response<http::file_body> response{std::piecewise_construct, std::make_tuple(std::move(body)),
                                           std::make_tuple(http::status::ok, request.version())};
  fill(response);
  response.prepare_payload();
  send(std::move(response));
}

void HttpConnection::upgrade(const http::request<http::string_body>& request) {
  Server::Impl& server = http_.server;
  auto admitted = server.admitSession(
      [&](std::uint64_t id) { return std::make_shared<WebSocketSession>(server, std::move(stream_), id); });
  admitted.session->accept(request, std::move(admitted.why));
}

void HttpConnection::answer(const http::request<http::string_body>& request, http::status status, std::string why) {
  // A 404 keeps the connection (a page asks for many files); every other refusal closes it.
  answerText(status, std::move(why), request.version(), request.keep_alive() && status == http::status::not_found);
}

void HttpConnection::refuse(http::status status, std::string why) { answerText(status, std::move(why), 11, false); }

void HttpConnection::answerText(http::status status, std::string why, unsigned version, bool keep_alive) {
  http::response<http::string_body> response{status, version};
  response.set(http::field::server, kServerName);
  response.set(http::field::content_type, "text/plain; charset=utf-8");
  if (status == http::status::method_not_allowed) response.set(http::field::allow, "GET, HEAD");
  response.body() = std::move(why) + "\n";
  response.keep_alive(keep_alive);
  response.prepare_payload();
  send(std::move(response));
}

template <class Body>
void HttpConnection::send(http::response<Body> response) {
  auto kept = std::make_shared<http::response<Body>>(std::move(response));
  stream_.expires_after(seconds(http_.server.options.line_timeout_s));  // a reader that stalls is dropped
  http::async_write(stream_, *kept, [self = shared_from_this(), kept](error_code ec, std::size_t) {
    if (ec || kept->need_eof()) return self->shutdown();
    self->read();
  });
}

void HttpConnection::shutdown() {
  error_code ec;
  stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
  stream_.close();
}

}  // namespace

void HttpServer::Impl::accept() {
  if (!acceptor.is_open()) return;
  acceptor.async_accept(asio::make_strand(server.io), [this](error_code ec, tcp::socket socket) {
    if (ec) {
      if (ec == asio::error::operation_aborted || !acceptor.is_open()) return;
      backoff = nextAcceptBackoff(backoff);
      server.log.throttled(LogLevel::Warn, "accept_failed", "port", port, "error", ec.message());
      retry.expires_after(backoff);
      retry.async_wait([this](error_code wait_ec) {
        if (!wait_ec) accept();
      });
      return;
    }
    backoff = SteadyClock::duration::zero();
    const auto connection_strand = socket.get_executor();
    auto connection = std::make_shared<HttpConnection>(*this, std::move(socket));
    if (*connections > server.options.max_connections) {
      asio::post(connection_strand, [connection] {
        connection->refuse(http::status::service_unavailable, "the viewer port is at its connection limit");
      });
    } else {
      asio::post(connection_strand, [connection] { connection->read(); });
    }
    accept();
  });
}

HttpServer::HttpServer(Server::Impl& server, const ListenAddress& address, ViewerFiles files)
    : impl_(std::make_unique<Impl>(server, address, std::move(files))) {
  const tcp::endpoint endpoint(asio::ip::make_address(address.host), address.port);
  impl_->acceptor.open(endpoint.protocol());
  impl_->acceptor.set_option(tcp::acceptor::reuse_address(true));
  error_code ec;
  impl_->acceptor.bind(endpoint, ec);
  if (ec)
    throw std::runtime_error("cannot listen on " + address.host + ":" + std::to_string(address.port) +
                             " (--http): " + ec.message());
  impl_->acceptor.listen();
  impl_->port = impl_->acceptor.local_endpoint().port();
}

HttpServer::~HttpServer() = default;

std::uint16_t HttpServer::port() const { return impl_->port; }

void HttpServer::start() {
  asio::post(impl_->strand, [impl = impl_.get()] { impl->accept(); });
}

void HttpServer::stop() {
  asio::post(impl_->strand, [impl = impl_.get()] {
    error_code ec;
    impl->acceptor.close(ec);
    impl->retry.cancel();
  });
}

}  // namespace twinsert::server
