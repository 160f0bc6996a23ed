// twinsert-ursim: the cell's UR3 controllers emulated on the twin (docs/ursim.md). Prints one JSON
// "ready" line on stdout once every socket listens, then runs until SIGINT or SIGTERM.
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "twinsert/core/cell.hpp"
#include "twinsert/core/robot_model.hpp"
#include "twinsert/ursim/emulator.hpp"

namespace {

using twinsert::protocol::Json;

const char* kUsage =
    "usage: twinsert-ursim [options]\n"
    "  --cell FILE               cell file (default: assets/cells/dual_ur3.json); its arms' \"ur\" sections\n"
    "                            give addresses and ports (defaults: 127.0.0.2, 127.0.0.3, standard ports)\n"
    "  --write-cell FILE         write a copy of the cell file with the \"ur\" sections as bound\n"
    "  --generation cb3|e-series controller generation (125 or 500 Hz); default: the cell file's\n"
    "  --pacing realtime|lockstep\n"
    "  --initial-state power_off|running\n"
    "  --free-ports              bind port 0 everywhere and report the ports\n"
    "  --no-secondary            do not open the secondary port 30002\n"
    "  --control-port P          control socket port on 127.0.0.1 (default 0: any free port)\n"
    "  --pc-address A            the PC's address for every arm (written to --write-cell)\n"
    "  --reverse-ports P0[,P1]   the PC's reverse ports per arm (written to --write-cell)\n"
    "  --ft-rate HZ              FT300 frames per controller second (default 100)\n"
    "  --lockstep-grace S        wall seconds a lockstep cycle waits for a servo message (default 0.5)\n"
    "  --realtime-priority N     SCHED_FIFO priority 1-99 for the servo path's threads (needs root)\n"
    "  --scene JSON              scene.reset params at start, e.g. '{\"scenario\":\"square_hole\"}'\n"
    "  --seed N                  fault RNG seed (jitter, garbage bytes)\n"
    "  faults from the start (every arm):\n"
    "  --rtde-delay S  --rtde-jitter S  --split-frames  --ft-stall\n";

[[noreturn]] void usage(const std::string& why) {
  std::cerr << "twinsert-ursim: " << why << "\n" << kUsage;
  std::exit(2);
}

double number(const std::string& flag, const std::string& v) {
  try {
    std::size_t used = 0;
    const double d = std::stod(v, &used);
    if (used != v.size()) throw std::invalid_argument("trailing");
    return d;
  } catch (const std::exception&) {
    usage(flag + " needs a number, got '" + v + "'");
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::string cell_path = std::string(TWINSERT_ASSETS_DIR) + "/cells/dual_ur3.json";
  std::string write_cell, scene_text, pc_address;
  std::vector<int> reverse_ports;
  twinsert::ursim::EmulatorOptions opt;
  double rtde_delay = 0.0, rtde_jitter = 0.0;
  bool split = false, ft_stall = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) usage(a + " needs a value");
      return argv[++i];
    };
    if (a == "--help" || a == "-h") {
      std::cout << kUsage;
      return 0;
    } else if (a == "--cell") {
      cell_path = next();
    } else if (a == "--write-cell") {
      write_cell = next();
    } else if (a == "--generation") {
      const std::string g = next();
      if (g == "cb3") {
        opt.generation = twinsert::ur::ControllerGeneration::Cb3;
      } else if (g == "e-series") {
        opt.generation = twinsert::ur::ControllerGeneration::ESeries;
      } else {
        usage("--generation is cb3 or e-series");
      }
    } else if (a == "--pacing") {
      const std::string p = next();
      if (p == "realtime") {
        opt.pacing = twinsert::ursim::Pacing::Realtime;
      } else if (p == "lockstep") {
        opt.pacing = twinsert::ursim::Pacing::Lockstep;
      } else {
        usage("--pacing is realtime or lockstep");
      }
    } else if (a == "--initial-state") {
      const std::string s = next();
      if (s == "power_off") {
        opt.initial_state = twinsert::ursim::InitialRobotState::PowerOff;
      } else if (s == "running") {
        opt.initial_state = twinsert::ursim::InitialRobotState::Running;
      } else {
        usage("--initial-state is power_off or running");
      }
    } else if (a == "--free-ports") {
      opt.free_ports = true;
    } else if (a == "--no-secondary") {
      opt.secondary_port = false;
    } else if (a == "--control-port") {
      opt.control_port = static_cast<int>(number(a, next()));
    } else if (a == "--pc-address") {
      pc_address = next();
    } else if (a == "--reverse-ports") {
      std::stringstream ss(next());
      std::string part;
      while (std::getline(ss, part, ',')) reverse_ports.push_back(static_cast<int>(number(a, part)));
    } else if (a == "--ft-rate") {
      opt.ft_rate_hz = number(a, next());
    } else if (a == "--lockstep-grace") {
      opt.lockstep_grace_s = number(a, next());
    } else if (a == "--realtime-priority") {
      opt.realtime_priority = static_cast<int>(number(a, next()));
    } else if (a == "--scene") {
      scene_text = next();
    } else if (a == "--seed") {
      opt.fault_seed = static_cast<std::uint64_t>(number(a, next()));
    } else if (a == "--rtde-delay") {
      rtde_delay = number(a, next());
    } else if (a == "--rtde-jitter") {
      rtde_jitter = number(a, next());
    } else if (a == "--split-frames") {
      split = true;
    } else if (a == "--ft-stall") {
      ft_stall = true;
    } else {
      usage("unknown option " + a);
    }
  }

  // SIGINT and SIGTERM are taken by sigwait below, so every thread is started with them blocked.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  try {
    const twinsert::core::CellDescription cell = twinsert::core::loadCell(cell_path);
    opt.arms = twinsert::ursim::loadEmulatorArms(cell_path, cell);
    for (std::size_t i = 0; i < opt.arms.size(); ++i) {
      if (!pc_address.empty()) opt.arms[i].pc_address = pc_address;
      if (i < reverse_ports.size()) opt.arms[i].reverse_port = reverse_ports[i];
    }
    if (!scene_text.empty()) {
      const auto p = twinsert::protocol::parseJson(scene_text);
      if (!p.value || !p.value->is_object()) usage("--scene needs a JSON object");
      opt.scene = *p.value;
    }
    twinsert::ursim::UrEmulator emulator(cell, opt);
    emulator.start();
    auto fault = [&](const Json& request) {
      const Json r = emulator.control(request);
      if (r.contains("error")) throw std::runtime_error(r["error"].get<std::string>());
    };
    if (rtde_delay > 0.0 || rtde_jitter > 0.0)
      fault(Json{{"method", "rtde.delay"}, {"params", {{"delay_s", rtde_delay}, {"jitter_s", rtde_jitter}}}});
    if (split) fault(Json{{"method", "split"}, {"params", {{"on", true}}}});
    if (ft_stall) fault(Json{{"method", "ft.stall"}, {"params", {{"on", true}}}});
    if (!write_cell.empty()) emulator.writeCellFile(cell_path, write_cell);
    std::cout << emulator.readyInfo().dump() << std::endl;
    int sig = 0;
    sigwait(&signals, &sig);
    emulator.stop();
  } catch (const std::exception& e) {
    std::cerr << "twinsert-ursim: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
