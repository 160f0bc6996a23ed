#include "twinsert/server/address.hpp"

#include <boost/asio/ip/address.hpp>
#include <stdexcept>

namespace twinsert::server {

ListenAddress parseListenAddress(const std::string& text) {
  ListenAddress out;
  std::string host = text, port;
  if (!text.empty() && text.front() == '[') {
    const auto close = text.find(']');
    if (close == std::string::npos) throw std::invalid_argument("listen address '" + text + "' lacks ']'");
    host = text.substr(1, close - 1);
    if (close + 1 < text.size()) {
      if (text[close + 1] != ':') throw std::invalid_argument("listen address '" + text + "': expected ':' after ']'");
      port = text.substr(close + 2);
    }
  } else if (const auto colon = text.rfind(':'); colon != std::string::npos) {
    host = text.substr(0, colon);
    port = text.substr(colon + 1);
  }
  if (host.empty()) throw std::invalid_argument("listen address '" + text + "' has no host");
  (void)isLoopbackAddress(host);  // validates the host
  out.host = host;
  if (!port.empty()) {
    std::size_t used = 0;
    long value = -1;
    try {
      value = std::stol(port, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != port.size() || value < 0 || value > 65535)
      throw std::invalid_argument("listen port '" + port + "' is not an integer in [0, 65535]");
    out.port = static_cast<std::uint16_t>(value);
  }
  return out;
}

std::string formatHostPort(const std::string& host, std::uint16_t port) {
  const bool v6 = host.find(':') != std::string::npos;
  return (v6 ? "[" + host + "]" : host) + ":" + std::to_string(port);
}

bool isLoopbackAddress(const std::string& host) {
  boost::system::error_code ec;
  const boost::asio::ip::address a = boost::asio::ip::make_address(host, ec);
  if (ec) throw std::invalid_argument("'" + host + "' is not an IPv4 or IPv6 address");
  if (a.is_v4()) return a.to_v4().is_loopback();
  const auto v6 = a.to_v6();
  if (v6.is_loopback()) return true;
  if (v6.is_v4_mapped()) return boost::asio::ip::make_address_v4(boost::asio::ip::v4_mapped, v6).is_loopback();
  return false;
}

}  // namespace twinsert::server
