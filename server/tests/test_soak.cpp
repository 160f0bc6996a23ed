// Soak and fault test of the real twinsert-server executable (issue 15): three insertion jobs in a
// row on the paced twin while 32 well-behaved clients send 2,000 requests/s and three hostile clients
// misbehave (pipelining without reading, slowloris, bad lines). Asserts the jobs succeed with no
// missed control cycle, the hostile connections are dropped (or answered) while the server lives,
// RSS stays under a stated bound, and the server shuts down cleanly. Latency is printed, not
// asserted: bench_server holds the speed goal. Loopback only; bounded to about a minute.
#include <gtest/gtest.h>
#include <sys/resource.h>

#include <cstdio>
#include <future>
#include <thread>

#include "host_stall_probe.hpp"
#include "load_client.hpp"

#ifndef TWINSERT_SERVER_EXE
#define TWINSERT_SERVER_EXE "twinsert-server"
#endif

namespace twinsert::load {
namespace {

// A job may miss one cycle the host probe cannot explain, and one for each stall it saw.
constexpr int kMaxUnexplainedMissedCyclesPerJob = 1;
// The twin's control period is 8 ms and a cycle's work about 0.2 ms here, so a wake-up later than
// about 7.8 ms loses a cycle; the probe's 1 ms schedule sees a stall up to 1 ms short.
constexpr auto kStallThreshold = std::chrono::microseconds(6000);

using namespace std::chrono_literals;

constexpr std::uint64_t kSeed = 15;
constexpr std::size_t kMaxWriteQueue = std::size_t{256} * 1024;  // small, so the non-reading client trips it fast
constexpr int kLineTimeoutS = 2;
// RSS bound: the server's RSS once the insertion scene is built, plus this much. Measured peak
// growth under this soak is about 12 MiB (docs/benchmarks.md, "Server hardening"); 100 MiB
// catches a queue that grows without bound (a pipelining client that is never dropped adds
// ~2.1 MB per 1,000 unread cell.state responses), not allocator noise.
constexpr std::size_t kRssMarginBytes = 100u << 20;
// Upper bounds on the phases, so that a server that hangs fails the test instead of stalling CI.
constexpr int kJobs = 3;
constexpr auto kJobTimeout = 15s;  // each job: about 3 s
constexpr auto kSoakHardLimit = 40s;
// The hostile clients run at least this long, so that a slowloris outlives --line-timeout.
constexpr auto kMinSoak = std::chrono::seconds(kLineTimeoutS + 4);

constexpr int kClientNice = 10;

double cpuSeconds(const rusage& r) {
  return static_cast<double>(r.ru_utime.tv_sec + r.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(r.ru_utime.tv_usec + r.ru_stime.tv_usec);
}

double mib(std::size_t bytes) { return static_cast<double>(bytes) / (1024.0 * 1024.0); }

TEST(ServerSoak, JobSucceedsWhileClientsLoadAndAttackTheServer) {
  const std::string exe = serverExecutable(TWINSERT_SERVER_EXE);
  ServerProcess server(exe, {"--backend", "twin", "--realtime", "--log-level", "warn", "--max-write-queue",
                             std::to_string(kMaxWriteQueue), "--line-timeout", std::to_string(kLineTimeoutS)});
  const auto t_start = Clock::now();
  // Created at the server's niceness, before the clients lower theirs.
  const HostStallProbe host(kStallThreshold);
  // The clients stand in for programs on other machines: on this host they must not take the
  // CPU from the server's control loop. Niceness is per thread on Linux and inherited by the
  // threads created after this (the server, already started, keeps its own).
  if (::setpriority(PRIO_PROCESS, 0, kClientNice) != 0) std::printf("soak: could not lower the clients' priority\n");
  LineConnection control(server.port());
  ASSERT_TRUE(control.ok());
  const Json info = control.callResult("server.info");
  ASSERT_EQ(info.value("backend", ""), "twin") << info.dump();

  // kJobs square-peg insertions in a row, the later scene.resets under load too.
  auto resetScene = [&] { return resetSoakInsertionScene(control, kSeed); };
  // `insert` takes the goal scene.reset reports (square_peg is the twin's own peg, not an
  // assembly of assets/parts, so `insert` cannot name it).
  auto startJob = [&](const Json& goal) {
    return control
        .callResult("insert", Json{{"arm", "right"},
                                   {"goal",
                                    {{"approach_distance_m", goal.at("approach_distance_m")},
                                     {"insertion_depth_m", goal.at("insertion_depth_m")}}}})
        .at("id")
        .get<std::string>();
  };
  Json goal = resetScene();
  const std::size_t rss_baseline = server.rssBytes();
  const std::size_t rss_bound = rss_baseline + kRssMarginBytes;
  std::vector<std::string> job_ids{startJob(goal)};
  const double server_cpu0 = server.cpuSeconds();
  rusage self0{};
  ::getrusage(RUSAGE_SELF, &self0);

  std::atomic<bool> load_stop{false}, hostile_stop{false}, sampling{true};
  const auto t_soak = Clock::now();
  const auto hard_deadline = t_soak + kSoakHardLimit;

  std::atomic<std::size_t> rss_peak{rss_baseline};
  std::thread sampler([&] {
    while (sampling.load() && Clock::now() < hard_deadline + 10s) {
      const std::size_t rss = server.rssBytes();
      if (rss > rss_peak.load()) rss_peak.store(rss);
      std::this_thread::sleep_for(50ms);
    }
  });

  LoadOptions lo;
  lo.port = server.port();
  lo.clients = 32;
  lo.total_rate_hz = 2000.0;
  lo.max_duration_s = std::chrono::duration<double>(kSoakHardLimit).count();
  lo.seed = kSeed;
  lo.job_id = job_ids.front();  // running at first, then finished: both are answered from the store
  auto load = std::async(std::launch::async, [&] { return runLoad(lo, load_stop); });
  auto pipeline =
      std::async(std::launch::async, [&] { return runPipelineNoRead(server.port(), hostile_stop, hard_deadline); });
  auto slowloris =
      std::async(std::launch::async, [&] { return runSlowloris(server.port(), hostile_stop, hard_deadline); });
  auto bad =
      std::async(std::launch::async, [&] { return runBadLines(server.port(), hostile_stop, hard_deadline, kSeed); });

  // job.wait answers when the job is finished; the load runs as long as the jobs do.
  std::vector<Json> records;
  std::string job_error;
  try {
    for (int j = 0; j < kJobs; ++j) {
      if (j > 0) job_ids.push_back(startJob(resetScene()));
      records.push_back(control.callResult(
          "job.wait", Json{{"id", job_ids.back()}, {"timeout_s", std::chrono::duration<double>(kJobTimeout).count()}},
          kJobTimeout + 10s));
      if (Clock::now() > hard_deadline) break;
    }
  } catch (const std::exception& e) {
    job_error = e.what();
  }
  const auto t_jobs_end = Clock::now();
  const double jobs_wall_s = std::chrono::duration<double>(t_jobs_end - t_soak).count();
  const std::size_t host_stalls = host.stallsBetween(t_soak, t_jobs_end);
  load_stop = true;
  const LoadResult lr = load.get();
  // The hostile clients go on until each has had time to be dropped at least once.
  while (Clock::now() < t_soak + kMinSoak) std::this_thread::sleep_for(20ms);
  hostile_stop = true;
  const HostileResult a = pipeline.get(), b = slowloris.get(), c = bad.get();
  const double soak_s = std::chrono::duration<double>(Clock::now() - t_soak).count();
  const double server_cpu_s = server.cpuSeconds() - server_cpu0;
  rusage self1{};
  ::getrusage(RUSAGE_SELF, &self1);
  const double clients_cpu_s = cpuSeconds(self1) - cpuSeconds(self0);

  // The server lives and answers, on a fresh connection and on the control one.
  const bool alive = server.alive();
  std::string info_after;
  {
    LineConnection fresh(server.port());
    info_after = fresh.ok() ? fresh.call("{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"server.info\"}\n").value_or("")
                            : std::string();
  }
  Json state;
  try {
    state = control.callResult("cell.state");
  } catch (const std::exception& e) {
    ADD_FAILURE() << "cell.state after the soak: " << e.what();
  }
  sampling = false;
  sampler.join();

  std::printf(
      "soak: seed %llu, %zu jobs in %.2f s wall (hostile clients ran %.2f s); server missed_cycles %s of %s "
      "cycles\n",
      static_cast<unsigned long long>(kSeed), records.size(), jobs_wall_s, soak_s,
      state.contains("missed_cycles") ? state["missed_cycles"].dump().c_str() : "?",
      state.contains("cycle") ? state["cycle"].dump().c_str() : "?");
  std::printf("soak: host probe (%zu CPUs): %zu stalls over %.1f ms during the jobs, longest %.1f ms\n", host.threads(),
              host_stalls, std::chrono::duration<double, std::milli>(kStallThreshold).count(),
              std::chrono::duration<double, std::milli>(host.longestBetween(t_soak, t_jobs_end)).count());
  for (const Json& r : records) {
    const Json result = r.value("result", Json::object());
    std::printf("soak: job %s %s, %.2f s, %s cycles, missed_cycles %s\n", r.value("id", "?").c_str(),
                r.value("state", "?").c_str(), result.value("total_time_s", 0.0),
                result.contains("cycles") ? result["cycles"].dump().c_str() : "?",
                result.contains("missed_cycles") ? result["missed_cycles"].dump().c_str() : "?");
  }
  std::printf(
      "soak: well-behaved: %d clients, %llu sent, %llu answered, %llu errors, %llu failures, %.0f req/s; "
      "latency p50 %.0f us, p99 %.0f us, max %.0f us; %llu late sends\n",
      lo.clients, static_cast<unsigned long long>(lr.sent), static_cast<unsigned long long>(lr.answered),
      static_cast<unsigned long long>(lr.errors), static_cast<unsigned long long>(lr.failures),
      static_cast<double>(lr.sent) / std::max(1e-9, lr.wall_s), lr.percentile(0.50), lr.percentile(0.99), lr.maxUs(),
      static_cast<unsigned long long>(lr.late_sends));
  std::printf(
      "soak: pipeline-no-read: %llu connections, %llu dropped by the server (first after %.2f s), %llu "
      "requests sent unread\n",
      static_cast<unsigned long long>(a.connections), static_cast<unsigned long long>(a.dropped_by_server),
      a.first_drop_s, static_cast<unsigned long long>(a.sent));
  std::printf(
      "soak: slowloris: %llu connections, %llu dropped by the server (first after %.2f s; --line-timeout "
      "%d), %llu bytes sent\n",
      static_cast<unsigned long long>(b.connections), static_cast<unsigned long long>(b.dropped_by_server),
      b.first_drop_s, kLineTimeoutS, static_cast<unsigned long long>(b.sent));
  std::printf(
      "soak: bad lines: %llu sent, %llu error answers, %llu other answers, %llu unanswered, %llu "
      "connections\n",
      static_cast<unsigned long long>(c.sent), static_cast<unsigned long long>(c.answers),
      static_cast<unsigned long long>(c.wrong_answers), static_cast<unsigned long long>(c.no_answer),
      static_cast<unsigned long long>(c.connections));
  std::printf("soak: CPU during the soak: server %.2f s (%.0f%% of one core), test clients %.2f s (%.0f%%)\n",
              server_cpu_s, 100.0 * server_cpu_s / soak_s, clients_cpu_s, 100.0 * clients_cpu_s / soak_s);
  std::printf("soak: RSS baseline %.1f MiB, peak %.1f MiB (bound %.1f MiB = baseline + %.0f MiB)\n", mib(rss_baseline),
              mib(rss_peak.load()), mib(rss_bound), mib(kRssMarginBytes));
  std::fflush(stdout);

  EXPECT_TRUE(job_error.empty()) << job_error;
  EXPECT_EQ(records.size(), static_cast<std::size_t>(kJobs));
  for (const Json& r : records) {
    EXPECT_FALSE(r.value("timed_out", true)) << r.dump();
    EXPECT_EQ(r.value("state", ""), "succeeded") << r.dump();
    const Json result = r.value("result", Json::object());
    ASSERT_TRUE(result.contains("missed_cycles")) << r.dump();
    // The goal is 0. This VM stalls every thread now and then, SCHED_FIFO or not, the machine
    // mostly idle (docs/benchmarks.md, "Server hardening"); the probe counts those stalls, and
    // each may cost a job one cycle. What is left is the server's own: a request path that
    // blocks the loop (a lock held over I/O, a slow scene.reset) misses tens to hundreds.
    EXPECT_LE(result["missed_cycles"].get<int>(), kMaxUnexplainedMissedCyclesPerJob + static_cast<int>(host_stalls))
        << "the control loop missed cycles under load: " << r.dump();
  }

  EXPECT_GT(lr.sent, 0u);
  EXPECT_EQ(lr.answered, lr.sent) << "errors " << lr.errors << ", failures " << lr.failures;
  EXPECT_EQ(lr.failures, 0u) << "well-behaved clients lost their connection or an answer";

  EXPECT_GE(a.dropped_by_server, 1u) << a.note;
  EXPECT_GE(b.dropped_by_server, 1u) << b.note;
  // Not before its time: the server's timer starts after our connect, so an earlier drop would be
  // for some other reason.
  if (b.dropped_by_server > 0) {
    EXPECT_GE(b.first_drop_s, 0.95 * kLineTimeoutS);
  }
  EXPECT_GT(c.sent, 0u);
  EXPECT_EQ(c.answers, c.sent) << c.note;
  EXPECT_EQ(c.dropped_by_server, 0u) << "a client that reads its error answers is never dropped: " << c.note;

  EXPECT_TRUE(alive);
  EXPECT_NE(info_after.find("\"result\":"), std::string::npos) << info_after;
  EXPECT_LT(rss_peak.load(), rss_bound);

  // Clean stop: the answer, then exit status 0.
  const auto stopping = control.callResult("server.shutdown");
  EXPECT_EQ(stopping.value("stopping", false), true) << stopping.dump();
  const auto status = server.waitExit(20s);
  ASSERT_TRUE(status.has_value()) << "the server did not exit within 20 s of server.shutdown";
  EXPECT_EQ(*status, 0);
  std::printf("soak: total %.1f s\n", std::chrono::duration<double>(Clock::now() - t_start).count());
}

}  // namespace
}  // namespace twinsert::load
