#include "twinsert/ur/tcp.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>

namespace twinsert::ur {

namespace {

using Clock = std::chrono::steady_clock;

std::string errnoText(const char* what) { return std::string(what) + ": " + std::strerror(errno); }

int timeoutMs(double timeout_s) {
  if (!(timeout_s > 0.0)) return 0;
  if (timeout_s > 3600.0) return 3600 * 1000;
  return static_cast<int>(std::ceil(timeout_s * 1000.0));
}

bool toSockaddr(const TcpEndpoint& e, sockaddr_in& out) {
  std::memset(&out, 0, sizeof(out));
  out.sin_family = AF_INET;
  if (e.port < 0 || e.port > 65535) return false;
  out.sin_port = htons(static_cast<std::uint16_t>(e.port));
  return inet_pton(AF_INET, e.address.c_str(), &out.sin_addr) == 1;
}

TcpEndpoint fromSockaddr(const sockaddr_in& a) {
  char text[INET_ADDRSTRLEN] = {};
  inet_ntop(AF_INET, &a.sin_addr, text, sizeof(text));
  return {text, ntohs(a.sin_port)};
}

// Waits for `events` on fd, at most timeout_s; returns the revents, 0 on timeout, -1 on error.
int waitFor(int fd, short events, double timeout_s) {
  pollfd p{fd, events, 0};
  for (;;) {
    const int r = ::poll(&p, 1, timeoutMs(timeout_s));
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) return r;
    return p.revents;
  }
}

void closeFd(std::atomic<int>& fd) {
  const int f = fd.exchange(-1);
  if (f >= 0) ::close(f);
}

}  // namespace

TcpStream::TcpStream(int fd) : fd_(fd) {}
TcpStream::~TcpStream() { close(); }
TcpStream::TcpStream(TcpStream&& other) noexcept : fd_(other.fd_.exchange(-1)) {}
TcpStream& TcpStream::operator=(TcpStream&& other) noexcept {
  if (this != &other) {
    close();
    fd_ = other.fd_.exchange(-1);
  }
  return *this;
}

TcpStatus TcpStream::connect(const TcpEndpoint& to, double timeout_s, TcpStream& out, const std::string& from_address) {
  sockaddr_in addr{};
  if (!toSockaddr(to, addr) || to.port == 0) return TcpStatus::error("bad address " + to.text());
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  if (fd < 0) return TcpStatus::error(errnoText("socket"));
  TcpStream s(fd);
  if (!from_address.empty()) {
    sockaddr_in local{};
    if (!toSockaddr({from_address, 0}, local)) return TcpStatus::error("bad local address " + from_address);
    if (::bind(fd, reinterpret_cast<sockaddr*>(&local), sizeof(local)) != 0)
      return TcpStatus::error(errnoText(("bind " + from_address).c_str()));
  }
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    if (errno != EINPROGRESS) return TcpStatus::error(errnoText(("connect " + to.text()).c_str()));
    const int ev = waitFor(fd, POLLOUT, timeout_s);
    if (ev == 0) return TcpStatus::timeout("connect " + to.text() + ": no answer");
    int err = 0;
    socklen_t len = sizeof(err);
    ::getsockopt(fd, SOL_SOCKET, SO_ERROR, &err, &len);
    if (ev < 0 || err != 0) {
      errno = err;
      return TcpStatus::error(errnoText(("connect " + to.text()).c_str()));
    }
  }
  const int one = 1;
  ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
  out = std::move(s);
  return {};
}

TcpStatus TcpStream::readSome(std::span<std::uint8_t> buffer, double timeout_s, std::size_t& received) {
  received = 0;
  const int fd = fd_.load();
  if (fd < 0) return TcpStatus::closed("not connected");
  if (buffer.empty()) return {};
  for (;;) {
    const ssize_t n = ::recv(fd, buffer.data(), buffer.size(), MSG_DONTWAIT);
    if (n > 0) {
      received = static_cast<std::size_t>(n);
      return {};
    }
    if (n == 0) return TcpStatus::closed("the peer closed the connection");
    if (errno == EINTR) continue;
    if (errno != EAGAIN && errno != EWOULDBLOCK) return TcpStatus::error(errnoText("recv"));
    const int ev = waitFor(fd, POLLIN, timeout_s);
    if (ev == 0) return TcpStatus::timeout("nothing received");
    if (ev < 0) return TcpStatus::error(errnoText("poll"));
    if (!isOpen()) return TcpStatus::closed("shut down");
    if ((ev & POLLNVAL) != 0) return TcpStatus::closed("shut down");
    timeout_s = 0.0;  // readable (or hung up): the next recv tells which
  }
}

TcpStatus TcpStream::writeAll(std::span<const std::uint8_t> bytes, double timeout_s) {
  const int fd = fd_.load();
  if (fd < 0) return TcpStatus::closed("not connected");
  const auto deadline = Clock::now() + std::chrono::duration<double>(std::max(0.0, timeout_s));
  std::size_t sent = 0;
  while (sent < bytes.size()) {
    const ssize_t n = ::send(fd, bytes.data() + sent, bytes.size() - sent, MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n > 0) {
      sent += static_cast<std::size_t>(n);
      continue;
    }
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK) {
      if (errno == EPIPE || errno == ECONNRESET) return TcpStatus::closed(errnoText("send"));
      return TcpStatus::error(errnoText("send"));
    }
    const double left = std::chrono::duration<double>(deadline - Clock::now()).count();
    if (left <= 0.0) return TcpStatus::timeout("the peer does not take the bytes");
    const int ev = waitFor(fd, POLLOUT, left);
    if (ev == 0) return TcpStatus::timeout("the peer does not take the bytes");
    if (ev < 0) return TcpStatus::error(errnoText("poll"));
  }
  return {};
}

TcpStatus TcpStream::writeSome(std::span<const std::uint8_t> bytes, std::size_t& sent) {
  sent = 0;
  const int fd = fd_.load();
  if (fd < 0) return TcpStatus::closed("not connected");
  for (;;) {
    const ssize_t n = ::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n >= 0) {
      sent = static_cast<std::size_t>(n);
      return {};
    }
    if (errno == EINTR) continue;
    if (errno == EAGAIN || errno == EWOULDBLOCK) return {};
    if (errno == EPIPE || errno == ECONNRESET) return TcpStatus::closed(errnoText("send"));
    return TcpStatus::error(errnoText("send"));
  }
}

TcpStatus TcpStream::writeAll(std::string_view bytes, double timeout_s) {
  return writeAll(std::span(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size()), timeout_s);
}

void TcpStream::shutdown() {
  const int fd = fd_.load();
  if (fd >= 0) ::shutdown(fd, SHUT_RDWR);
}

void TcpStream::close() { closeFd(fd_); }

TcpEndpoint TcpStream::peer() const {
  sockaddr_in a{};
  socklen_t len = sizeof(a);
  if (::getpeername(fd_.load(), reinterpret_cast<sockaddr*>(&a), &len) != 0) return {"", 0};
  return fromSockaddr(a);
}

TcpEndpoint TcpStream::local() const {
  sockaddr_in a{};
  socklen_t len = sizeof(a);
  if (::getsockname(fd_.load(), reinterpret_cast<sockaddr*>(&a), &len) != 0) return {"", 0};
  return fromSockaddr(a);
}

TcpListener::~TcpListener() { close(); }
TcpListener::TcpListener(TcpListener&& other) noexcept : fd_(other.fd_.exchange(-1)), at_(other.at_) {}
TcpListener& TcpListener::operator=(TcpListener&& other) noexcept {
  if (this != &other) {
    close();
    fd_ = other.fd_.exchange(-1);
    at_ = other.at_;
  }
  return *this;
}

TcpStatus TcpListener::listen(const TcpEndpoint& at, TcpListener& out, int backlog) {
  sockaddr_in addr{};
  if (!toSockaddr(at, addr)) return TcpStatus::error("bad address " + at.text());
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  if (fd < 0) return TcpStatus::error(errnoText("socket"));
  TcpListener l;
  l.fd_ = fd;
  const int one = 1;
  ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0)
    return TcpStatus::error(errnoText(("bind " + at.text()).c_str()));
  if (::listen(fd, backlog) != 0) return TcpStatus::error(errnoText(("listen " + at.text()).c_str()));
  sockaddr_in bound{};
  socklen_t len = sizeof(bound);
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&bound), &len);
  l.at_ = fromSockaddr(bound);
  out = std::move(l);
  return {};
}

TcpStatus TcpListener::accept(double timeout_s, TcpStream& out) {
  const int fd = fd_.load();
  if (fd < 0) return TcpStatus::closed("not listening");
  for (;;) {
    const int c = ::accept4(fd, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
    if (c >= 0) {
      const int one = 1;
      ::setsockopt(c, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
      out = TcpStream(c);
      return {};
    }
    if (errno == EINTR || errno == ECONNABORTED) continue;
    if (errno != EAGAIN && errno != EWOULDBLOCK) {
      if (errno == EINVAL || errno == EBADF) return TcpStatus::closed("shut down");
      return TcpStatus::error(errnoText("accept"));
    }
    const int ev = waitFor(fd, POLLIN, timeout_s);
    if (ev == 0) return TcpStatus::timeout("no connection");
    if (ev < 0) return TcpStatus::error(errnoText("poll"));
    if (!isOpen()) return TcpStatus::closed("shut down");
    timeout_s = 0.0;
  }
}

void TcpListener::shutdown() {
  const int fd = fd_.load();
  if (fd >= 0) ::shutdown(fd, SHUT_RDWR);
}

void TcpListener::close() { closeFd(fd_); }

}  // namespace twinsert::ur
