// Private to the server's sources: what the viewer's HTTP port serves, and whom it serves. Pure
// functions, apart from the file system lookup, so that tests can check every refusal without a
// socket (server/tests/test_http_routes.cpp).
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>

#include "twinsert/server/address.hpp"

namespace twinsert::server {

// The folders the page comes from. Only these are served, and only files inside them whose
// names pass resolveHttpTarget().
struct ViewerFiles {
  std::filesystem::path page_dir;     // viewer/page: index.html, viewer.js, ...
  std::filesystem::path modules_dir;  // viewer/node_modules (npm ci, viewer/package-lock.json)
  std::filesystem::path assets_dir;   // assets: robots/*.urdf, parts/<assembly>/*.stl|json
};

struct ResolvedTarget {
  std::filesystem::path file;
  std::string content_type;
  bool immutable = false;  // a pinned library file: cacheable
};

// Maps a request target to a file:
//   /                              -> page_dir/index.html
//   /<name>                        -> page_dir/<name>
//   /vendor/<three|urdf-loader|uplot>/<path>.js|.css|.map  -> modules_dir/<package>/<path>
//   /assets/robots/<name>.urdf     -> assets_dir/robots/<name>.urdf
//   /assets/parts/<assembly>/<name>.stl|.json -> assets_dir/parts/<assembly>/<name>
// The query string is ignored. Every path segment must match [A-Za-z0-9_.-]+ and not start with
// '.', so no '..', no percent-encoding, no hidden files; the file must exist, be a regular file
// and, with symbolic links resolved, lie inside its root. Returns nullopt with `why` otherwise.
std::optional<ResolvedTarget> resolveHttpTarget(std::string_view target, const ViewerFiles& files, std::string& why);

// The Host header names this server: `listen`'s host (or, on loopback, localhost, 127.0.0.1 or
// [::1]) with the bound port; on a wildcard address, any IP address (not a name) with that port.
// A page that reaches the server under another name (DNS rebinding: a name the attacker's DNS
// points at this machine) is refused.
bool hostIsThisServer(std::string_view host_header, const ListenAddress& listen, std::uint16_t bound_port);

// A WebSocket handshake's Origin: absent (not a browser) or "http://" + the Host header. Anything
// else is another site's page trying to drive the cell (cross-site WebSocket hijacking).
bool originAllowed(std::optional<std::string_view> origin, std::string_view host_header);

}  // namespace twinsert::server
