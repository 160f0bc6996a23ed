// Blocking TCP with deadlines, for the UR clients and the emulator's servers. Written by hand over
// POSIX sockets: every UR client runs on its own thread and needs "read what arrives within this
// many ms" and "connect within this many ms", which asio's synchronous API does not offer (its
// async API would need an io_context per client thread for the same thing).
//
// Every call takes a timeout in seconds and reports failure as a TcpStatus, never by throwing:
// a peer that vanishes or sends nothing is normal input here. SIGPIPE is never raised (MSG_NOSIGNAL).
// Threads: one reader and one writer may use a stream at once (recv and send on one socket are
// independent), and shutdown() from any thread wakes both (that is how a client thread is
// stopped). close() is for the owner, once no other thread uses the stream.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>

namespace twinsert::ur {

struct TcpStatus {
  enum class Kind {
    Ok,
    Timeout,  // nothing arrived, or the connection was not made, within the deadline
    Closed,   // the peer closed the connection (orderly), or it was shut down locally
    Error,    // refused, reset, unreachable, bad address: `message` says which
  };
  Kind kind = Kind::Ok;
  std::string message;
  bool ok() const { return kind == Kind::Ok; }
  static TcpStatus timeout(std::string why) { return {Kind::Timeout, std::move(why)}; }
  static TcpStatus closed(std::string why) { return {Kind::Closed, std::move(why)}; }
  static TcpStatus error(std::string why) { return {Kind::Error, std::move(why)}; }
};

// An IPv4 address and port, "127.0.0.2:30004". Port 0 asks a listener for a free port.
struct TcpEndpoint {
  std::string address = "127.0.0.1";  // dotted IPv4
  int port = 0;
  std::string text() const { return address + ":" + std::to_string(port); }
};

class TcpStream {
 public:
  TcpStream() = default;
  explicit TcpStream(int fd);  // adopts a connected socket
  ~TcpStream();
  TcpStream(TcpStream&& other) noexcept;
  TcpStream& operator=(TcpStream&& other) noexcept;
  TcpStream(const TcpStream&) = delete;
  TcpStream& operator=(const TcpStream&) = delete;

  // Connects to `to`, optionally from a local address (the emulator binds 127.0.0.2 when it calls
  // back, so the PC sees the robot's address). TCP_NODELAY is set: these are small real-time messages.
  static TcpStatus connect(const TcpEndpoint& to, double timeout_s, TcpStream& out,
                           const std::string& from_address = {});

  bool isOpen() const { return fd_.load() >= 0; }
  // Reads what is available, up to buffer.size() bytes, waiting at most timeout_s for the first
  // byte (0 polls). `received` is set to the count (0 unless Ok).
  TcpStatus readSome(std::span<std::uint8_t> buffer, double timeout_s, std::size_t& received);
  // Writes what the socket takes now without waiting; `sent` is the count (0 when its buffer is
  // full). Ok unless the connection is gone.
  TcpStatus writeSome(std::span<const std::uint8_t> bytes, std::size_t& sent);
  // Writes all of `bytes`, waiting at most timeout_s in total for the socket to take them.
  TcpStatus writeAll(std::span<const std::uint8_t> bytes, double timeout_s);
  TcpStatus writeAll(std::string_view bytes, double timeout_s);
  // Shuts both directions down and wakes a blocked reader; safe from another thread.
  void shutdown();
  void close();
  TcpEndpoint peer() const;
  TcpEndpoint local() const;

 private:
  std::atomic<int> fd_{-1};
};

class TcpListener {
 public:
  TcpListener() = default;
  ~TcpListener();
  TcpListener(TcpListener&& other) noexcept;
  TcpListener& operator=(TcpListener&& other) noexcept;
  TcpListener(const TcpListener&) = delete;
  TcpListener& operator=(const TcpListener&) = delete;

  // Binds and listens (SO_REUSEADDR). Port 0 picks a free port: see endpoint().
  static TcpStatus listen(const TcpEndpoint& at, TcpListener& out, int backlog = 8);
  bool isOpen() const { return fd_.load() >= 0; }
  TcpEndpoint endpoint() const { return at_; }  // with the port actually bound
  // Waits at most timeout_s for a connection.
  TcpStatus accept(double timeout_s, TcpStream& out);
  void shutdown();  // wakes a blocked accept(); safe from another thread
  void close();

 private:
  std::atomic<int> fd_{-1};
  TcpEndpoint at_;
};

}  // namespace twinsert::ur
