// Listen-address parsing and the loopback rule: a server reachable from other machines must
// demand a token, so the classification lives in one tested function.
#pragma once

#include <cstdint>
#include <string>

namespace twinsert::server {

struct ListenAddress {
  std::string host = "127.0.0.1";
  std::uint16_t port = 7420;  // 0: an ephemeral port (tests)
};

// "HOST:PORT", "[V6]:PORT" or "HOST". Throws std::invalid_argument naming what is wrong.
ListenAddress parseListenAddress(const std::string& text);

// "HOST:PORT", with an IPv6 host in brackets: the authority of a URL.
std::string formatHostPort(const std::string& host, std::uint16_t port);

// True for 127.0.0.0/8, ::1 and ::ffff:127.x.y.z. Unspecified (0.0.0.0, ::) and everything else
// is not loopback. Throws std::invalid_argument for text that is not an IP address.
bool isLoopbackAddress(const std::string& host);

}  // namespace twinsert::server
