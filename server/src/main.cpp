// twinsert-server: see docs/protocol.md and `twinsert-server --help`.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "twinsert/server/backend.hpp"
#include "twinsert/server/server.hpp"

namespace {

void usage(std::FILE* out) {
  std::string backends;
  for (const auto& b : twinsert::server::availableBackends()) backends += (backends.empty() ? "" : "|") + b;
  std::fprintf(out,
               "usage: twinsert-server [--listen HOST:PORT] [--backend %s] [--cell FILE] [--parts DIR]\n"
               "                       [--realtime] [--realtime-priority N] [--token-file F] [--journal DIR] "
               "[--log-level LEVEL]\n"
               "                       [--max-line BYTES] [--queue N] [--io-threads N]\n"
               "                       [--max-connections N] [--max-write-queue BYTES] [--line-timeout S]\n"
               "                       [--max-depth N] [--job-watchdog S]\n"
               "                       [--mirror twin [--mirror-max-tcp M] [--mirror-max-force N]]\n"
               "                       [--http HOST:PORT [--viewer-dir DIR]]\n"
               "  --listen      address to listen on (default 127.0.0.1:7420; port 0 = ephemeral).\n"
               "                A non-loopback address requires --token-file.\n"
               "  --http        also serve the browser viewer (docs/viewer.md) and the same JSON-RPC over a\n"
               "                WebSocket at /rpc on this address (e.g. 127.0.0.1:7421; port 0 = ephemeral).\n"
               "                A non-loopback address requires --token-file.\n"
               "  --viewer-dir  the viewer's folder (page/, node_modules/); default: the source tree's.\n"
               "  --realtime    pace the control loop to the wall clock (always true on a real cell).\n"
               "  --realtime-priority N  SCHED_FIFO priority 1-99 for the control loop (root; 500 Hz cells).\n"
               "  --backend ur  the physical UR3 cell; --cell names a cell file with a \"ur\" section per\n"
               "                arm (docs/ur.md). cell.startup powers it on and starts the program.\n"
               "  --mirror twin  (ur only) a twin follows the real cell, checks every planned motion\n"
               "                against its scene first, and stops a job when real and twin diverge by\n"
               "                more than --mirror-max-tcp metres (0.01) or --mirror-max-force N (40).\n"
               "  --log-level   debug|info|warn|error|off (default info); logs go to stderr.\n"
               "  --max-connections  clients at once (default 64); one more gets an error and is closed.\n"
               "  --max-write-queue  bytes of answers queued for a client that does not read before it\n"
               "                is dropped (default 8388608).\n"
               "  --line-timeout     seconds a line may stay half sent before the connection is dropped\n"
               "                (default 10).\n"
               "  --max-depth   nesting of arrays and objects in a request (default 64, at most 1000).\n"
               "  --job-watchdog  seconds of controller time after which a running job is stopped and\n"
               "                fails (default 900).\n"
               "  Limits: docs/protocol.md, section Limits.\n",
               backends.c_str());
}

std::size_t parseCount(const std::string& flag, const std::string& value) {
  std::size_t used = 0;
  unsigned long long n = 0;
  try {
    n = std::stoull(value, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != value.size() || value.empty() || value[0] == '-')
    throw std::invalid_argument(flag + " needs a non-negative integer, got '" + value + "'");
  return static_cast<std::size_t>(n);
}

// A positive finite number; `unit` words the error ("seconds", "metres").
double parsePositive(const std::string& flag, const std::string& value, const char* unit) {
  std::size_t used = 0;
  double x = 0.0;
  try {
    x = std::stod(value, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != value.size() || value.empty() || !(x > 0.0) || !std::isfinite(x))
    throw std::invalid_argument(flag + " needs a positive number of " + unit + ", got '" + value + "'");
  return x;
}

double parseSeconds(const std::string& flag, const std::string& value) { return parsePositive(flag, value, "seconds"); }

}  // namespace

int main(int argc, char** argv) {
  using namespace twinsert::server;
  ServerOptions options;
  options.handle_signals = true;
  LogLevel level = LogLevel::Info;
  std::string listen = "127.0.0.1:7420";
  try {
    for (int i = 1; i < argc; ++i) {
      const std::string arg = argv[i];
      auto value = [&]() -> std::string {
        if (i + 1 >= argc) throw std::invalid_argument(arg + " needs a value");
        return argv[++i];
      };
      if (arg == "--help" || arg == "-h") {
        usage(stdout);
        return 0;
      } else if (arg == "--listen") {
        listen = value();
      } else if (arg == "--http") {
        options.http = parseListenAddress(value());
      } else if (arg == "--viewer-dir") {
        options.viewer_dir = value();
      } else if (arg == "--backend") {
        options.backend = value();
      } else if (arg == "--mirror") {
        options.mirror = value();
      } else if (arg == "--mirror-max-tcp") {
        options.mirror_max_tcp_divergence_m = parsePositive(arg, value(), "metres");
      } else if (arg == "--mirror-max-force") {
        options.mirror_max_force_divergence_n = parsePositive(arg, value(), "newtons");
      } else if (arg == "--cell") {
        options.cell_file = value();
      } else if (arg == "--parts") {
        options.parts_dir = value();
      } else if (arg == "--realtime") {
        options.realtime = true;
      } else if (arg == "--realtime-priority") {
        const std::size_t p = parseCount(arg, value());
        if (p < 1 || p > 99) throw std::invalid_argument("--realtime-priority must be in 1-99");
        options.realtime_priority = static_cast<int>(p);
      } else if (arg == "--token-file") {
        options.token = readTokenFile(value());
      } else if (arg == "--journal") {
        options.journal_dir = value();
      } else if (arg == "--log-level") {
        level = parseLogLevel(value());
      } else if (arg == "--max-line") {
        options.max_line_bytes = parseCount(arg, value());
      } else if (arg == "--queue") {
        options.max_queue = parseCount(arg, value());
      } else if (arg == "--max-connections") {
        options.max_connections = parseCount(arg, value());
      } else if (arg == "--max-write-queue") {
        options.max_write_queue_bytes = parseCount(arg, value());
      } else if (arg == "--line-timeout") {
        options.line_timeout_s = parseSeconds(arg, value());
      } else if (arg == "--job-watchdog") {
        options.job_watchdog_s = parseSeconds(arg, value());
      } else if (arg == "--max-depth") {
        const std::size_t depth = parseCount(arg, value());
        if (depth > 1000) throw std::invalid_argument("--max-depth must be at most 1000");
        options.max_json_depth = static_cast<int>(depth);
      } else if (arg == "--io-threads") {
        options.io_threads = static_cast<int>(parseCount(arg, value()));
      } else {
        throw std::invalid_argument("unknown option '" + arg + "' (see --help)");
      }
    }
    options.listen = parseListenAddress(listen);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "twinsert-server: %s\n", e.what());
    return 2;
  }

  Logger log(level);
  try {
    Server server(options, log);
    // Tests and scripts that ask for port 0 read the bound port from this line on stdout.
    std::printf("listening %s %u\n", options.listen.host.c_str(), static_cast<unsigned>(server.port()));
    if (const auto http = server.httpPort())
      std::printf("viewer http://%s/\n", formatHostPort(options.http->host, *http).c_str());
    std::fflush(stdout);
    server.run();
  } catch (const std::exception& e) {
    log.error("server_failed", "error", e.what());
    std::fprintf(stderr, "twinsert-server: %s\n", e.what());
    return 1;
  }
  return 0;
}
