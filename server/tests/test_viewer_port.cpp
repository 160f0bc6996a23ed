// The viewer's port (--http): the same JSON-RPC over a WebSocket, with the TCP port's limits, and
// the page's files with nothing else. Real loopback sockets against an in-process server; the
// WebSocket client is Boost.Beast's.
#include <gtest/gtest.h>
#include <sys/socket.h>

#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <thread>

#include "../src/http_routes.hpp"
#include "line_client.hpp"
#include "twinsert/server/server.hpp"

namespace twinsert::server {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;
using protocol::Json;
using testing::LineClient;
using testing::ServerThread;

// A viewer folder of our own: the tests do not depend on npm having run.
class ViewerDir {
 public:
  ViewerDir() : root_(std::filesystem::temp_directory_path() / ("twinsert-viewer-" + std::to_string(::getpid()))) {
    std::filesystem::remove_all(root_);
    write("page/index.html", "<!doctype html><title>twinsert</title>");
    write("page/viewer.js", "export {};");
    write("page/.hidden.js", "secret");
    write("node_modules/three/build/three.module.js", "export const REVISION = 'test';");
    write("node_modules/three/examples/page.html", "<script>a package's page</script>");
    write("node_modules/left-pad/index.js", "not served");
    write("secret.txt", "outside the page folder");
    std::filesystem::create_symlink(root_ / "secret.txt", root_ / "page" / "link.js");
  }
  ~ViewerDir() { std::filesystem::remove_all(root_); }
  std::string str() const { return root_.string(); }

 private:
  void write(const std::string& rel, const std::string& text) {
    std::filesystem::create_directories((root_ / rel).parent_path());
    std::ofstream(root_ / rel) << text;
  }
  std::filesystem::path root_;
};

ServerOptions viewerOptions(const ViewerDir& dir) {
  ServerOptions o;
  o.backend = "mock";
  o.realtime = true;
  o.listen = ListenAddress{"127.0.0.1", 0};
  o.http = ListenAddress{"127.0.0.1", 0};
  o.viewer_dir = dir.str();
  return o;
}

// The server under test, serving on its threads for the test's lifetime.
struct ViewerServer {
  explicit ViewerServer(const ServerOptions& o) : server(o, log), running(server) {}
  std::uint16_t httpPort() const { return *server.httpPort(); }
  std::uint16_t port() const { return server.port(); }
  Logger log{LogLevel::Off};
  Server server;
  ServerThread running;
};

std::string authority(std::uint16_t port) { return "127.0.0.1:" + std::to_string(port); }

// A WebSocket client whose every wait is bounded (a server bug fails the test, never hangs it).
class WsClient {
 public:
  explicit WsClient(std::uint16_t port, const std::optional<std::string>& origin = std::nullopt) : ws_(io_) {
    ws_.next_layer().connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port));
    ws_.set_option(websocket::stream_base::decorator([origin](websocket::request_type& r) {
      if (origin) r.set(http::field::origin, *origin);
    }));
    ws_.handshake(handshake_response_, authority(port), "/rpc");
  }

  void sendText(const std::string& text) {
    ws_.text(true);
    ws_.write(asio::buffer(text));
  }
  // The first fragment of a text message whose end never follows.
  void sendFragment(const std::string& text) {
    ws_.text(true);
    ws_.write_some(false, asio::buffer(text));
  }
  void sendBinary(const std::string& bytes) {
    ws_.binary(true);
    ws_.write(asio::buffer(bytes));
  }

  // The next message; throws beast::system_error when the connection ends, runtime_error on timeout.
  std::string nextText(std::chrono::milliseconds timeout = std::chrono::seconds(10)) {
    beast::flat_buffer buffer;
    std::optional<beast::error_code> result;
    ws_.async_read(buffer, [&result](beast::error_code ec, std::size_t) { result = ec; });
    io_.restart();
    io_.run_for(timeout);
    if (!result) {
      ws_.next_layer().cancel();
      io_.restart();
      io_.run();
      throw std::runtime_error("no message within the timeout");
    }
    if (*result) throw beast::system_error(*result);
    return beast::buffers_to_string(buffer.data());
  }
  Json next() { return Json::parse(nextText()); }

  Json call(const std::string& method, Json params = Json::object()) {
    const int id = next_id_++;
    sendText(Json{{"jsonrpc", "2.0"}, {"id", id}, {"method", method}, {"params", std::move(params)}}.dump());
    for (;;) {
      Json m = next();
      if (m.contains("id") && m["id"] == id) return m;
    }
  }

  // True when the server ends the connection within `timeout`, whatever it sent before.
  bool closedByServer(std::chrono::seconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
      try {
        nextText(std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now()));
      } catch (const beast::system_error&) {
        return true;
      } catch (const std::runtime_error&) {
        return false;
      }
    }
    return false;
  }

  websocket::close_reason closeReason() const { return ws_.reason(); }
  int fd() { return ws_.next_layer().native_handle(); }

 private:
  asio::io_context io_;
  websocket::stream<tcp::socket> ws_;
  websocket::response_type handshake_response_;
  int next_id_ = 1;
};

// After a peer was dropped: the server still answers a new one.
bool servesANewClient(const ViewerServer& server) {
  WsClient other(server.httpPort());
  return other.call("server.info").contains("result");
}

struct HttpReply {
  unsigned status = 0;
  std::string content_type;
  std::string body;
};

// One request with a raw target (no client-side normalisation of "..").
HttpReply httpGet(std::uint16_t port, const std::string& target, const std::string& host = "",
                  http::verb verb = http::verb::get, std::size_t extra_header_bytes = 0) {
  asio::io_context io;
  tcp::socket socket(io);
  socket.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port));
  http::request<http::empty_body> request{verb, target, 11};
  request.set(http::field::host, host.empty() ? authority(port) : host);
  if (extra_header_bytes) request.set("X-Padding", std::string(extra_header_bytes, 'a'));
  request.keep_alive(false);
  http::write(socket, request);
  beast::flat_buffer buffer;
  http::response_parser<http::string_body> parser;
  parser.skip(verb == http::verb::head);  // a HEAD answer has a length and no body
  beast::error_code ec;
  http::read(socket, buffer, parser, ec);
  if (ec && ec != http::error::end_of_stream) throw beast::system_error(ec);
  const auto& response = parser.get();
  return HttpReply{response.result_int(), std::string(response[http::field::content_type]), response.body()};
}

TEST(ViewerPort, CarriesTheSameJsonRpcAsTheLinePortBadInputIncluded) {
  ViewerDir dir;
  ViewerServer server(viewerOptions(dir));
  WsClient ws(server.httpPort());
  LineClient line(server.port());
  EXPECT_EQ(ws.call("cell.describe")["result"], line.call("cell.describe")["result"]);
  EXPECT_EQ(ws.call("server.info")["result"]["methods"], line.call("server.info")["result"]["methods"]);
  // Bad messages get the very errors a JSON line gets.
  for (const std::string& bad : {std::string("{bad"), std::string("[1,2]"), std::string("\"x\""),
                                 std::string(R"({"jsonrpc":"2.0","id":1,"method":"no.such"})"),
                                 std::string(R"({"jsonrpc":"2.0","id":2,"method":"job.status","params":{"id":7}})"),
                                 std::string(200, '[') + std::string(200, ']')}) {
    ws.sendText(bad);
    line.sendRaw(bad + "\n");
    EXPECT_EQ(ws.next(), line.next()) << bad.substr(0, 40);
  }
  ws.sendBinary(R"({"jsonrpc":"2.0","id":3,"method":"server.info"})");
  const Json refused = ws.next();
  EXPECT_EQ(refused["error"]["data"]["kind"], "invalid_request");
  EXPECT_NE(refused["error"]["message"].get<std::string>().find("text frame"), std::string::npos);
  EXPECT_TRUE(ws.call("cell.state")["result"].contains("arms")) << "the connection survives bad input";
}

TEST(ViewerPort, AFrameOverTheSizeLimitIsRefusedAndTheServerServesOn) {
  ViewerDir dir;
  ViewerServer server(viewerOptions(dir));  // --max-line 1 MiB
  WsClient ws(server.httpPort());
  ws.sendText(std::string(2 << 20, ' '));
  EXPECT_TRUE(ws.closedByServer(std::chrono::seconds(10)));
  EXPECT_EQ(ws.closeReason().code, websocket::close_code::too_big);
  EXPECT_TRUE(servesANewClient(server));
}

TEST(ViewerPort, AClientThatNeverReadsIsDroppedNotBufferedWithoutBound) {
  ViewerDir dir;
  ServerOptions o = viewerOptions(dir);
  o.line_timeout_s = 0.5;
  o.max_write_queue_bytes = std::size_t{256} * 1024;
  ViewerServer server(o);
  WsClient hog(server.httpPort());
  int small = 4096;
  ::setsockopt(hog.fd(), SOL_SOCKET, SO_RCVBUF, &small, sizeof small);
  hog.sendText(R"({"jsonrpc":"2.0","id":0,"method":"subscribe","params":{"events":["state"],"state_rate_hz":125}})");
  // Answers it will never read: about 4 KB each.
  bool dropped = false;
  for (int i = 1; i <= 4000 && !dropped; ++i) {
    try {
      hog.sendText(Json{{"jsonrpc", "2.0"}, {"id", i}, {"method", "cell.describe"}}.dump());
    } catch (const beast::system_error&) {
      dropped = true;  // the server closed: our sends fail
    }
  }
  std::this_thread::sleep_for(std::chrono::seconds(2));  // longer than line_timeout_s, unread
  EXPECT_TRUE(dropped || hog.closedByServer(std::chrono::seconds(20)));
  EXPECT_TRUE(servesANewClient(server));
}

TEST(ViewerPort, AHalfSentMessageTimesOutButAnIdleConnectionDoesNot) {
  ViewerDir dir;
  ServerOptions o = viewerOptions(dir);
  o.line_timeout_s = 0.3;
  ViewerServer server(o);
  WsClient slow(server.httpPort()), idle(server.httpPort());
  ASSERT_TRUE(idle.call("server.info").contains("result"));
  slow.sendFragment(R"({"jsonrpc":"2.0","id":1,)");
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_TRUE(slow.closedByServer(std::chrono::seconds(5)));
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(3));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  EXPECT_TRUE(idle.call("server.info").contains("result")) << "no message begun: no timeout";
}

TEST(ViewerPort, ConnectionsShareTheLimitAndTokenRuleOfTheLinePort) {
  ViewerDir dir;
  ServerOptions o = viewerOptions(dir);
  o.max_connections = 1;
  o.token = "s3cret";
  ViewerServer server(o);
  {
    LineClient line(server.port());
    ASSERT_TRUE(line.call("server.info").contains("result"));
    WsClient over(server.httpPort());
    EXPECT_EQ(over.next()["error"]["data"]["kind"], "busy");
    EXPECT_TRUE(over.closedByServer(std::chrono::seconds(5)));
  }
  // The line client is gone: its slot frees once the server has seen it close.
  std::optional<WsClient> ws;
  for (int i = 0; i < 200; ++i) {
    ws.emplace(server.httpPort());
    try {
      if (ws->call("server.info").contains("result")) break;
    } catch (const beast::system_error&) {
      // still busy: its error (id null) and then the close
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(ws->call("job.cancel", {{"id", "job-1"}})["error"]["data"]["kind"], "unauthorized");
  EXPECT_EQ(ws->call("auth", {{"token", "s3cret"}})["result"]["authenticated"], true);
  EXPECT_EQ(ws->call("job.cancel", {{"id", "job-1"}})["error"]["data"]["kind"], "not_found");
}

TEST(ViewerPort, ANonLoopbackViewerNeedsAToken) {
  ViewerDir dir;
  ServerOptions o = viewerOptions(dir);
  o.http = ListenAddress{"0.0.0.0", 0};
  Logger log(LogLevel::Off);
  EXPECT_THROW(Server(o, log), std::invalid_argument);
}

TEST(ViewerPort, ServesThePageAndItsLibrariesAndNothingElse) {
  ViewerDir dir;
  ViewerServer server(viewerOptions(dir));
  const std::uint16_t port = server.httpPort();
  const HttpReply page = httpGet(port, "/");
  EXPECT_EQ(page.status, 200u);
  EXPECT_EQ(page.content_type, "text/html; charset=utf-8");
  EXPECT_NE(page.body.find("<title>twinsert</title>"), std::string::npos);
  EXPECT_EQ(httpGet(port, "/viewer.js?v=1").status, 200u);
  EXPECT_EQ(httpGet(port, "/vendor/three/build/three.module.js").status, 200u);
  EXPECT_EQ(httpGet(port, "/vendor/three/build/three.module.js", "", http::verb::head).status, 200u);
  EXPECT_EQ(httpGet(port, "/assets/robots/ur3_2f85.urdf").status, 200u);
  EXPECT_EQ(httpGet(port, "/assets/parts/manifold/manifold_mating.stl").status, 200u);
  for (const std::string& target : std::initializer_list<std::string>{
           "/../secret.txt", "/page/../../secret.txt", "/%2e%2e/secret.txt", "/.hidden.js", "/link.js",
           "/vendor/left-pad/index.js", "/vendor/three/../../secret.txt", "/assets/cells/dual_ur3.json",
           "/assets/parts/../robots/ur3_2f85.urdf", "/assets/parts/manifold/assembly.py", "/nothing.html", "x",
           "//etc/passwd", "/vendor/three", "/vendor/three/examples/page.html"}) {
    const HttpReply r = httpGet(port, target);
    EXPECT_EQ(r.status, 404u) << target;
    EXPECT_EQ(r.body.find("outside the page folder"), std::string::npos) << target;
  }
  EXPECT_EQ(httpGet(port, "/", "evil.example:" + std::to_string(port)).status, 403u) << "DNS rebinding";
  EXPECT_EQ(httpGet(port, "/", "localhost:" + std::to_string(port)).status, 200u);
  EXPECT_EQ(httpGet(port, "/", "", http::verb::post).status, 405u);
  EXPECT_EQ(httpGet(port, "/rpc").status, 426u) << "a plain GET of the WebSocket";
  EXPECT_EQ(httpGet(port, "/", "", http::verb::get, 20000).status, 431u);
}

TEST(ViewerPort, BytesBeforeTheHandshakesAnswerRefuseTheUpgrade) {
  ViewerDir dir;
  ViewerServer server(viewerOptions(dir));
  const std::uint16_t port = server.httpPort();
  asio::io_context io;
  tcp::socket socket(io);
  socket.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port));
  const std::string upgrade = "GET /rpc HTTP/1.1\r\nHost: " + authority(port) +
                              "\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Version: 13\r\n"
                              "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n";
  asio::write(socket, asio::buffer(upgrade + "a frame sent too early"));
  beast::flat_buffer buffer;
  http::response<http::string_body> response;
  beast::error_code ec;
  http::read(socket, buffer, response, ec);
  EXPECT_EQ(response.result_int(), 400u) << ec.message();
  EXPECT_TRUE(servesANewClient(server));
}

TEST(ViewerPort, AnotherSitesPageCannotOpenTheWebSocket) {
  ViewerDir dir;
  ViewerServer server(viewerOptions(dir));
  const std::uint16_t port = server.httpPort();
  EXPECT_THROW(WsClient(port, std::string("http://evil.example")), beast::system_error);
  EXPECT_THROW(WsClient(port, std::string("http://127.0.0.1:1")), beast::system_error);
  WsClient own(port, "http://" + authority(port));
  EXPECT_TRUE(own.call("server.info").contains("result"));
}

TEST(ViewerRoutes, TheHostMustNameThisServer) {
  const ListenAddress loopback{"127.0.0.1", 7421};
  EXPECT_TRUE(hostIsThisServer("127.0.0.1:7421", loopback, 7421));
  EXPECT_TRUE(hostIsThisServer("localhost:7421", loopback, 7421));
  EXPECT_TRUE(hostIsThisServer("[::1]:7421", loopback, 7421));
  EXPECT_FALSE(hostIsThisServer("127.0.0.1:7420", loopback, 7421));
  EXPECT_FALSE(hostIsThisServer("attacker.example:7421", loopback, 7421));
  EXPECT_FALSE(hostIsThisServer(":7421", loopback, 7421));
  EXPECT_FALSE(hostIsThisServer("", loopback, 7421));
  const ListenAddress lan{"192.168.1.20", 7421};
  EXPECT_TRUE(hostIsThisServer("192.168.1.20:7421", lan, 7421));
  EXPECT_FALSE(hostIsThisServer("localhost:7421", lan, 7421));
  EXPECT_TRUE(hostIsThisServer("[fe80::1]:7421", ListenAddress{"fe80::1", 7421}, 7421));
  EXPECT_TRUE(hostIsThisServer("192.168.1.20:7421", ListenAddress{"0.0.0.0", 7421}, 7421));
  EXPECT_TRUE(hostIsThisServer("[fe80::1]:7421", ListenAddress{"::", 7421}, 7421));
  EXPECT_FALSE(hostIsThisServer("cell-3.factory:7421", ListenAddress{"0.0.0.0", 7421}, 7421)) << "a name: rebinding";
}

TEST(ViewerRoutes, TheOriginMustBeThePageOfThisHost) {
  EXPECT_TRUE(originAllowed(std::nullopt, "127.0.0.1:7421")) << "not a browser";
  EXPECT_TRUE(originAllowed("http://127.0.0.1:7421", "127.0.0.1:7421"));
  EXPECT_FALSE(originAllowed("http://127.0.0.1:7421.evil.example", "127.0.0.1:7421"));
  EXPECT_FALSE(originAllowed("https://127.0.0.1:7421", "127.0.0.1:7421"));
  EXPECT_FALSE(originAllowed("null", "127.0.0.1:7421"));
  EXPECT_FALSE(originAllowed("", "127.0.0.1:7421"));
}

}  // namespace
}  // namespace twinsert::server
