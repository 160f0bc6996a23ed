#include <gtest/gtest.h>

#include <array>
#include <chrono>
#include <string>
#include <thread>

#include "twinsert/ur/tcp.hpp"

namespace twinsert::ur {
namespace {

std::string asText(const std::array<std::uint8_t, 64>& b, std::size_t n) {
  return std::string(reinterpret_cast<const char*>(b.data()), n);
}

TEST(Tcp, ConnectsSendsAndReadsWithDeadlines) {
  TcpListener l;
  ASSERT_TRUE(TcpListener::listen({"127.0.0.1", 0}, l).ok());
  ASSERT_GT(l.endpoint().port, 0);
  TcpStream client, server;
  ASSERT_TRUE(TcpStream::connect(l.endpoint(), 1.0, client).ok());
  ASSERT_TRUE(l.accept(1.0, server).ok());
  ASSERT_TRUE(client.writeAll(std::string_view("hello"), 1.0).ok());
  std::array<std::uint8_t, 64> buf{};
  std::size_t n = 0;
  std::string got;
  while (got.size() < 5) {
    ASSERT_TRUE(server.readSome(buf, 1.0, n).ok());
    got += asText(buf, n);
  }
  EXPECT_EQ(got, "hello");
  // Nothing more: a timeout, not an error, and the stream stays usable.
  EXPECT_EQ(server.readSome(buf, 0.01, n).kind, TcpStatus::Kind::Timeout);
  EXPECT_EQ(n, 0u);
  client.close();
  EXPECT_EQ(server.readSome(buf, 1.0, n).kind, TcpStatus::Kind::Closed);
  // Writing to a closed peer never raises SIGPIPE; it reports, eventually, Closed or Error.
  TcpStatus w;
  for (int i = 0; i < 100 && w.ok(); ++i) w = server.writeAll(std::string_view("x"), 0.1);
  EXPECT_FALSE(w.ok());
}

TEST(Tcp, RefusedAndBadAddressesAreErrors) {
  TcpListener l;
  ASSERT_TRUE(TcpListener::listen({"127.0.0.1", 0}, l).ok());
  const int port = l.endpoint().port;
  l.close();
  TcpStream s;
  EXPECT_EQ(TcpStream::connect({"127.0.0.1", port}, 1.0, s).kind, TcpStatus::Kind::Error);
  EXPECT_EQ(TcpStream::connect({"not-an-ip", 1}, 1.0, s).kind, TcpStatus::Kind::Error);
  EXPECT_EQ(TcpStream::connect({"127.0.0.1", 70000}, 1.0, s).kind, TcpStatus::Kind::Error);
  EXPECT_FALSE(s.isOpen());
}

TEST(Tcp, ConnectFromALocalAddressShowsAsThePeer) {
  TcpListener l;
  ASSERT_TRUE(TcpListener::listen({"127.0.0.1", 0}, l).ok());
  TcpStream client, server;
  ASSERT_TRUE(TcpStream::connect(l.endpoint(), 1.0, client, "127.0.0.2").ok());
  ASSERT_TRUE(l.accept(1.0, server).ok());
  EXPECT_EQ(server.peer().address, "127.0.0.2");
}

TEST(Tcp, ShutdownWakesABlockedReaderAndAcceptor) {
  TcpListener l;
  ASSERT_TRUE(TcpListener::listen({"127.0.0.1", 0}, l).ok());
  TcpStream client, server;
  ASSERT_TRUE(TcpStream::connect(l.endpoint(), 1.0, client).ok());
  ASSERT_TRUE(l.accept(1.0, server).ok());
  TcpStatus read_status, accept_status;
  std::thread reader([&] {
    std::array<std::uint8_t, 64> buf{};
    std::size_t n = 0;
    read_status = server.readSome(buf, 30.0, n);
  });
  std::thread acceptor([&] {
    TcpStream other;
    accept_status = l.accept(30.0, other);
  });
  const auto start = std::chrono::steady_clock::now();
  // Shutting down from this thread must end both 30-s waits; poll until they are blocked is not
  // needed: a shutdown before the wait starts is seen by it as well.
  server.shutdown();
  l.shutdown();
  reader.join();
  acceptor.join();
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(5));
  EXPECT_EQ(read_status.kind, TcpStatus::Kind::Closed);
  EXPECT_FALSE(accept_status.ok());
}

}  // namespace
}  // namespace twinsert::ur
