// Private to the server's sources: the networking library the server is written against. Boost.Asio
// (not standalone asio) so that one io_context carries the JSON-lines port and the viewer's
// HTTP/WebSocket port, whose Boost.Beast needs Boost.Asio (docs/viewer.md).
#pragma once

#include <utility>  // Boost 1.74's asio/awaitable.hpp uses std::exchange without including it (C++20)

#include <boost/asio.hpp>

namespace twinsert::server {

namespace asio = boost::asio;
using error_code = boost::system::error_code;
using tcp = asio::ip::tcp;

}  // namespace twinsert::server
