#include "http_routes.hpp"

#include <algorithm>
#include <array>
#include <boost/asio/ip/address.hpp>
#include <system_error>
#include <vector>

namespace twinsert::server {

namespace {

bool safeSegment(std::string_view s) {
  if (s.empty() || s.front() == '.' || s.size() > 128) return false;
  return std::all_of(s.begin(), s.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '-' ||
           c == '.';
  });
}

std::vector<std::string_view> splitSegments(std::string_view path) {
  std::vector<std::string_view> out;
  while (!path.empty()) {
    const auto slash = path.find('/');
    out.push_back(path.substr(0, slash));
    if (slash == std::string_view::npos) break;
    path.remove_prefix(slash + 1);
  }
  return out;
}

std::string contentType(const std::filesystem::path& file) {
  static constexpr std::array<std::pair<std::string_view, std::string_view>, 9> kTypes{{
      {".html", "text/html; charset=utf-8"},
      {".js", "text/javascript; charset=utf-8"},
      {".mjs", "text/javascript; charset=utf-8"},
      {".css", "text/css; charset=utf-8"},
      {".json", "application/json"},
      {".map", "application/json"},
      {".urdf", "application/xml"},
      {".stl", "model/stl"},
      {".png", "image/png"},
  }};
  const std::string ext = file.extension().string();
  for (const auto& [e, type] : kTypes)
    if (ext == e) return std::string(type);
  return {};
}

bool endsWith(std::string_view s, std::string_view suffix) {
  return s.size() >= suffix.size() && s.substr(s.size() - suffix.size()) == suffix;
}

// "192.168.1.20" or "[fe80::1]": an address, not a name that DNS could point anywhere.
bool isIpLiteral(std::string_view host) {
  if (host.size() > 2 && host.front() == '[' && host.back() == ']') host = host.substr(1, host.size() - 2);
  boost::system::error_code ec;
  (void)boost::asio::ip::make_address(std::string(host), ec);
  return !ec;
}

// `root`/`rel` when it is a regular file inside root with links resolved.
std::optional<std::filesystem::path> fileInside(const std::filesystem::path& root, const std::filesystem::path& rel,
                                                std::string& why) {
  std::error_code ec;
  const auto canonical_root = std::filesystem::canonical(root, ec);
  if (ec) {
    why = "the server has no " + root.string() + " (see docs/viewer.md)";
    return std::nullopt;
  }
  const auto file = std::filesystem::canonical(canonical_root / rel, ec);
  if (ec || !std::filesystem::is_regular_file(file, ec)) {
    why = "no such file";
    return std::nullopt;
  }
  const auto [r, f] = std::mismatch(canonical_root.begin(), canonical_root.end(), file.begin(), file.end());
  if (r != canonical_root.end()) {
    why = "outside the served folders";
    return std::nullopt;
  }
  return file;
}

}  // namespace

std::optional<ResolvedTarget> resolveHttpTarget(std::string_view target, const ViewerFiles& files, std::string& why) {
  target = target.substr(0, target.find('?'));
  if (target.empty() || target.front() != '/') {
    why = "the target must be an absolute path";
    return std::nullopt;
  }
  target.remove_prefix(1);
  std::vector<std::string_view> seg =
      target.empty() ? std::vector<std::string_view>{"index.html"} : splitSegments(target);
  for (auto s : seg) {
    if (!safeSegment(s)) {
      why = "path segment '" + std::string(s.substr(0, 64)) + "' is not a plain file name";
      return std::nullopt;
    }
  }
  std::filesystem::path root, rel;
  bool immutable = false;
  const auto joinFrom = [&seg](std::size_t first) {
    std::filesystem::path p;
    for (std::size_t i = first; i < seg.size(); ++i) p /= std::string(seg[i]);
    return p;
  };
  if (seg[0] == "vendor") {
    static constexpr std::array<std::string_view, 3> kPackages{"three", "urdf-loader", "uplot"};
    if (seg.size() < 3 || std::find(kPackages.begin(), kPackages.end(), seg[1]) == kPackages.end()) {
      why = "/vendor/ serves only three, urdf-loader and uplot";
      return std::nullopt;
    }
    if (!endsWith(seg.back(), ".js") && !endsWith(seg.back(), ".css") && !endsWith(seg.back(), ".map")) {
      why = "/vendor/ serves scripts and style sheets only";  // no package page runs on this origin
      return std::nullopt;
    }
    root = files.modules_dir / std::string(seg[1]);
    rel = joinFrom(2);
    immutable = true;
  } else if (seg[0] == "assets") {
    const bool robot = seg.size() == 3 && seg[1] == "robots" && endsWith(seg[2], ".urdf");
    const bool part = seg.size() == 4 && seg[1] == "parts" && (endsWith(seg[3], ".stl") || endsWith(seg[3], ".json"));
    if (!robot && !part) {
      why = "/assets/ serves robots/*.urdf and parts/<assembly>/*.stl|json only";
      return std::nullopt;
    }
    root = files.assets_dir / std::string(seg[1]);
    rel = joinFrom(2);
  } else if (seg.size() == 1) {
    root = files.page_dir;
    rel = std::string(seg[0]);
  } else {
    why = "no such file";
    return std::nullopt;
  }
  auto file = fileInside(root, rel, why);
  if (!file) return std::nullopt;
  std::string type = contentType(*file);
  if (type.empty()) {
    why = "not a file type the viewer serves";
    return std::nullopt;
  }
  return ResolvedTarget{std::move(*file), std::move(type), immutable};
}

bool hostIsThisServer(std::string_view host_header, const ListenAddress& listen, std::uint16_t bound_port) {
  std::string port(1, ':');  // not ":" + to_string(): GCC 12 warns there (-Wrestrict, a false positive)
  port += std::to_string(bound_port);
  if (!endsWith(host_header, port) || host_header.size() == port.size()) return false;
  const std::string_view host = host_header.substr(0, host_header.size() - port.size());
  if (listen.host == "0.0.0.0" || listen.host == "::") return isIpLiteral(host);
  if (host_header == formatHostPort(listen.host, bound_port)) return true;
  if (!isLoopbackAddress(listen.host)) return false;
  return host == "localhost" || host == "127.0.0.1" || host == "[::1]";
}

bool originAllowed(std::optional<std::string_view> origin, std::string_view host_header) {
  if (!origin) return true;
  constexpr std::string_view kScheme = "http://";
  return origin->size() == kScheme.size() + host_header.size() && origin->substr(0, kScheme.size()) == kScheme &&
         origin->substr(kScheme.size()) == host_header;
}

}  // namespace twinsert::server
