// The physical backend's costs (issue 16, docs/benchmarks.md "UR backend"):
//   BM_RtdeDecode      one state data package through the stream decoder and the recipe decoder;
//   BM_UrCellCycle     read + write + waitForNextCycle of UrCell against twinsert-ursim in
//                      lock-step (both arms, CB3 and e-Series): the cost of a cycle over the protocols;
//   BM_UrPacing500Hz   UrCell holding both arms at 500 Hz against the emulator paced in real time
//                      for TWINSERT_PACING_S seconds (default 60): the intervals between the servo
//                      messages the emulator receives (jitter = interval − period), the time from an
//                      RTDE state to its servo message, and missed cycles; with normal scheduling
//                      (/0) and with the servo path at SCHED_FIFO 80 (/80, needs root).
#include <benchmark/benchmark.h>
#include <pthread.h>
#include <sched.h>

#include <chrono>
#include <cstdlib>
#include <string>
#include <vector>

#include "twinsert/core/cell.hpp"
#include "twinsert/ur/realtime.hpp"
#include "twinsert/ur/rtde.hpp"
#include "twinsert/ur/ur_cell.hpp"
#include "twinsert/ursim/emulator.hpp"

namespace {

using namespace twinsert;

void BM_RtdeDecode(benchmark::State& state) {
  ur::RtdeState s;
  s.timestamp_s = 42.0;
  s.actual_q_rad << 0.1, -1.2, 1.3, -0.4, 0.5, -3.0;
  s.robot_mode = ur::RtdeRobotMode::Running;
  const std::vector<std::uint8_t> bytes = ur::encodeRtdeState(1, s);
  const ur::RtdeRecipe recipe = ur::rtdeStateRecipe(1);
  ur::RtdeDecoder decoder;
  std::vector<ur::RtdeEvent> events;
  for (auto _ : state) {
    events.clear();
    decoder.feed(std::span<const std::uint8_t>(bytes), events);
    auto decoded = ur::decodeRtdeState(events.front().package, recipe);
    benchmark::DoNotOptimize(decoded);
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * bytes.size()));
  state.SetLabel(std::to_string(bytes.size()) + " B package");
}
BENCHMARK(BM_RtdeDecode);

struct Rig {
  core::CellDescription cell = core::loadCell(std::string(TWINSERT_ASSETS_DIR) + "/cells/dual_ur3.json");
  std::unique_ptr<ursim::UrEmulator> emulator;
  std::unique_ptr<ur::UrCell> ur;

  Rig(ur::ControllerGeneration g, ursim::Pacing pacing, int priority = 0) {
    ursim::EmulatorOptions o;
    o.generation = g;
    o.pacing = pacing;
    o.initial_state = ursim::InitialRobotState::Running;
    o.free_ports = true;
    o.log = [](std::string_view) {};
    o.realtime_priority = priority;
    emulator = std::make_unique<ursim::UrEmulator>(cell, std::move(o));
    emulator->start();
    ur::UrCellConfig c;
    for (int i = 0; i < emulator->armCount(); ++i) {
      ur::UrArmConfig a = emulator->armConfig(i);
      a.pc_address = "127.0.0.1";
      a.reverse_port = 0;
      a.generation = emulator->generation();
      if (pacing == ursim::Pacing::Lockstep) a.stale_timeout_s = 2.0;
      c.arms.push_back(a);
    }
    ur = std::make_unique<ur::UrCell>(cell, c);
  }
  ~Rig() {
    ur.reset();
    emulator->stop();
  }
  bool start(benchmark::State& state) {
    const std::string why = ur->startup(30.0);
    if (!why.empty()) state.SkipWithError(("start-up: " + why).c_str());
    return why.empty();
  }
};

void BM_UrCellCycle(benchmark::State& state) {
  const auto g = state.range(0) == 0 ? ur::ControllerGeneration::Cb3 : ur::ControllerGeneration::ESeries;
  Rig rig(g, ursim::Pacing::Lockstep);
  if (!rig.start(state)) return;
  std::vector<core::Joint6> hold;
  for (int a = 0; a < 2; ++a) hold.push_back(rig.ur->read(a).q);
  for (auto _ : state) {
    for (int a = 0; a < 2; ++a) {
      const core::ArmState s = rig.ur->read(a);
      benchmark::DoNotOptimize(s);
      if (!rig.ur->write(a, core::ArmCommand::servo(hold[static_cast<std::size_t>(a)])).ok()) {
        state.SkipWithError("write refused");
        return;
      }
    }
    rig.ur->waitForNextCycle();
  }
  state.SetLabel(std::string(ur::generationName(g)) + ", lock-step, 2 arms");
  state.counters["controller_rt_factor"] = benchmark::Counter(
      static_cast<double>(state.iterations()) * rig.ur->controlPeriod(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_UrCellCycle)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond)->UseRealTime();

// Arg: SCHED_FIFO priority of the PC's control thread and the emulator's servo path (0: normal).
void BM_UrPacing500Hz(benchmark::State& state) {
  const char* env = std::getenv("TWINSERT_PACING_S");
  const double seconds = env ? std::atof(env) : 60.0;
  const int priority = static_cast<int>(state.range(0));
  Rig rig(ur::ControllerGeneration::ESeries, ursim::Pacing::Realtime, priority);
  if (priority > 0) {
    if (const std::string why = ur::setThreadRealtimePriority(priority); !why.empty()) {
      state.SkipWithError(why.c_str());
      return;
    }
  }
  if (!rig.start(state)) return;
  for (auto _ : state) {
    rig.emulator->control({{"method", "stats"}, {"params", {{"reset", true}}}});
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    std::vector<core::Joint6> hold;
    for (int a = 0; a < 2; ++a) hold.push_back(rig.ur->read(a).q);
    while (std::chrono::steady_clock::now() < end) {
      for (int a = 0; a < 2; ++a) (void)rig.ur->write(a, core::ArmCommand::servo(hold[static_cast<std::size_t>(a)]));
      rig.ur->waitForNextCycle();
    }
  }
  const double period = rig.ur->controlPeriod();
  double jitter_p99 = 0, jitter_max = 0, latency_p99 = 0, latency_max = 0, missed = 0, messages = 0;
  for (int a = 0; a < 2; ++a) {
    const ursim::ServoTimingStats s = rig.emulator->servoStats(a);
    jitter_p99 = std::max(jitter_p99, s.interval_p99_s - period);
    jitter_max = std::max(jitter_max, s.interval_max_s - period);
    latency_p99 = std::max(latency_p99, s.latency_p99_s);
    latency_max = std::max(latency_max, s.latency_max_s);
    missed += static_cast<double>(s.missed_cycles);
    messages += static_cast<double>(s.messages);
  }
  state.counters["jitter_p99_ms"] = jitter_p99 * 1e3;
  state.counters["jitter_max_ms"] = jitter_max * 1e3;
  state.counters["state_to_command_p99_ms"] = latency_p99 * 1e3;
  state.counters["state_to_command_max_ms"] = latency_max * 1e3;
  state.counters["missed_cycles"] = missed;
  state.counters["servo_messages"] = messages;
  state.SetLabel(std::to_string(static_cast<int>(seconds)) + " s at 500 Hz, real-time pacing, 2 arms" +
                 (priority > 0 ? ", SCHED_FIFO " + std::to_string(priority) : ", normal scheduling"));
  if (priority > 0) {
    sched_param normal{};
    pthread_setschedparam(pthread_self(), SCHED_OTHER, &normal);
  }
}
BENCHMARK(BM_UrPacing500Hz)->Arg(0)->Arg(80)->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
