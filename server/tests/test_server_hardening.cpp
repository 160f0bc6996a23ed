// Issue 15: each defect an outside tester found, reproduced over a real loopback socket against
// an in-process server. Every test here failed (or crashed the process) before its fix.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

#include "line_client.hpp"
#include "twinsert/server/auth_limiter.hpp"
#include "twinsert/server/backend.hpp"
#include "twinsert/server/jobs.hpp"
#include "twinsert/server/server.hpp"

namespace twinsert::server {
namespace {

using protocol::Json;
using testing::LineClient;
using testing::ServerThread;
using Clock = std::chrono::steady_clock;

ServerOptions mockOptions() {
  ServerOptions o;
  o.backend = "mock";
  o.listen = ListenAddress{"127.0.0.1", 0};
  o.realtime = true;
  return o;
}

// The twin as fast as it runs: these tests wait on its scenes, not on real time.
ServerOptions twinOptions() {
  ServerOptions o = mockOptions();
  o.backend = "twin";
  o.realtime = false;
  return o;
}

bool haveTwin() {
  const auto kinds = availableBackends();
  return std::find(kinds.begin(), kinds.end(), "twin") != kinds.end();
}

Json longInsert() {
  return Json{{"arm", "right"}, {"goal", {{"approach_distance_m", 0.05}, {"insertion_depth_m", 0.01}}}};
}

std::string line(const Json& request) { return protocol::serializeLine(request); }

Json request(int id, const std::string& method, Json params = Json::object()) {
  return Json{{"jsonrpc", "2.0"}, {"id", id}, {"method", method}, {"params", std::move(params)}};
}

void waitRunning(LineClient& c, const Json& id) {
  for (int i = 0; i < 400 && c.call("job.status", {{"id", id}})["result"]["state"] != "running"; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
}

class TempDir {
 public:
  TempDir() {
    path_ = std::filesystem::temp_directory_path() /
            ("twinsert-hardening-" + std::to_string(::getpid()) + "-" + std::to_string(counter_++));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() { std::filesystem::remove_all(path_); }
  std::string str() const { return path_.string(); }

 private:
  static inline int counter_ = 0;
  std::filesystem::path path_;
};

TEST(ServerHardening, NumbersBeyondADoubleAreAnsweredNotFatal) {
  Logger log(LogLevel::Off);
  Server server(mockOptions(), log);
  ServerThread running(server);
  LineClient c(server.port());
  for (const char* bad : {"1e400\n", "-1e400\n", "1.8e308\n", "[1e309]\n",
                          "{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"job.list\",\"params\":{\"limit\":1e400}}\n"}) {
    c.sendRaw(bad);
    EXPECT_EQ(LineClient::code(c.next()), -32700) << bad;
  }
  EXPECT_EQ(c.call("server.info")["result"]["name"], "twinsert-server");
}

TEST(ServerHardening, DeepNestingIsRefusedAndTheErrorPathStaysBounded) {
  Logger log(LogLevel::Off);
  Server server(mockOptions(), log);
  ServerThread running(server);
  LineClient c(server.port());
  for (const char* method : {"subscribe", "unsubscribe"}) {
    const std::string deep = std::string("{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"") + method +
                             "\",\"params\":{\"events\":" + std::string(75000, '[') + std::string(75000, ']') + "}}\n";
    c.sendRaw(deep);
    const Json r = c.next();
    EXPECT_EQ(LineClient::code(r), -32600) << method;
  }
  // Within the limit, the unknown stream is named, its rendering bounded.
  const Json nested = c.call("subscribe", {{"events", Json::array({Json::array({std::string(5000, 'x')})})}});
  EXPECT_EQ(LineClient::code(nested), -32602);
  EXPECT_LT(nested["error"]["message"].get<std::string>().size(), 300u);
  EXPECT_TRUE(c.call("server.info").contains("result"));
}

TEST(ServerHardening, DuplicateKeysAreRefused) {
  Logger log(LogLevel::Off);
  Server server(mockOptions(), log);
  ServerThread running(server);
  LineClient c(server.port());
  c.sendRaw("{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"server.info\",\"method\":\"server.shutdown\"}\n");
  EXPECT_EQ(LineClient::code(c.next()), -32600);
  EXPECT_TRUE(c.call("server.info").contains("result")) << "the server must not have shut down";
}

TEST(ServerHardening, AssemblyNamesNeverBecomePaths) {
  if (!haveTwin()) GTEST_SKIP() << "twin not in this build";
  Logger log(LogLevel::Off);
  const ServerOptions o = twinOptions();
  Server server(o, log);
  ServerThread running(server);
  LineClient c(server.port(), 10);
  const std::string nul("manifold\0/../x", 14);
  for (const std::string& name : {std::string("../../.."), std::string("../../../etc/passwd"), nul,
                                  std::string("/dev/stdin"), std::string("manifold/../manifold"), std::string("")}) {
    for (const char* scenario : {"insertion", "table"}) {
      const auto t0 = Clock::now();
      const Json r = c.call("scene.reset", {{"scenario", scenario}, {"assembly", name}});
      EXPECT_LT(Clock::now() - t0, std::chrono::seconds(5)) << "a path was opened: " << name;
      ASSERT_TRUE(r.contains("error")) << name << " " << scenario << " " << r.dump();
      EXPECT_EQ(r["error"]["data"]["kind"], "not_found") << name << " " << r.dump();
      EXPECT_EQ(r["error"]["data"]["kind"], "not_found") << name;
      EXPECT_EQ(r["error"]["data"]["field"], "params.assembly");
      const std::string message = r["error"]["message"];
      EXPECT_EQ(message.find("root:"), std::string::npos) << "file contents quoted: " << message;
    }
    EXPECT_EQ(LineClient::code(c.call("insert", {{"arm", "right"}, {"assembly", name}})), -32005) << name;
    EXPECT_EQ(LineClient::code(c.call("plan", {{"assembly", name}})), -32005) << name;
  }
  // The control loop is not blocked (a FIFO or /dev/stdin would have held it).
  EXPECT_TRUE(c.call("scene.reset", {{"scenario", "empty"}}).contains("result"));
}

// The insertion scene's errors are bounded; one out of its bound is refused naming it and leaves
// the scene as it was, and one inside builds the scene.
TEST(ServerHardening, InsertionSceneErrorsOutOfBoundsAreRefusedByName) {
  if (!haveTwin()) GTEST_SKIP() << "twin not in this build";
  Logger log(LogLevel::Off);
  Server server(twinOptions(), log);
  ServerThread running(server);
  LineClient c(server.port(), 30);
  for (const auto& [key, value] : std::vector<std::pair<std::string, Json>>{{"grasp_turn_rad", {0.3, 0.0}},
                                                                            {"grasp_turn_rad", {0.0}},
                                                                            {"grasp_offset_m", {0.0, 0.006}},
                                                                            {"hole_yaw_rad", 0.25}}) {
    const Json r =
        c.call("scene.reset", {{"scenario", "insertion"}, {"assembly", "usb_a"}, {"scene_errors", {{key, value}}}});
    ASSERT_TRUE(r.contains("error")) << key << " " << r.dump();
    EXPECT_EQ(LineClient::code(r), -32602) << r.dump();
    EXPECT_NE(r["error"]["data"]["field"].get<std::string>().find(key), std::string::npos) << r.dump();
    EXPECT_TRUE(c.call("cell.state")["result"]["parts"].empty()) << "a refused scene changes nothing";
  }
  const Json ok =
      c.call("scene.reset",
             {{"scenario", "insertion"}, {"assembly", "usb_a"}, {"scene_errors", {{"grasp_turn_rad", {0.03, -0.02}}}}});
  EXPECT_TRUE(ok.contains("result")) << ok.dump();
}

TEST(ServerHardening, InsertRefusesToStartAwayFromThePreAssemblyPose) {
  if (!haveTwin()) GTEST_SKIP() << "twin not in this build";
  Logger log(LogLevel::Off);
  const ServerOptions o = twinOptions();
  Server server(o, log);
  ServerThread running(server);
  LineClient c(server.port(), 60);
  // Arms at home, parts on the table: the old server pushed until the force limit.
  ASSERT_TRUE(c.call("scene.reset", {{"scenario", "table"}, {"assembly", "usb_a"}, {"seed", 4}}).contains("result"));
  const Json id = c.call("insert", {{"arm", "right"}, {"assembly", "usb_a"}})["result"]["id"];
  const Json done = c.call("job.wait", {{"id", id}, {"timeout_s", 30}})["result"];
  EXPECT_EQ(done["state"], "failed");
  EXPECT_EQ(done["result"]["reason"], "not_at_pre_assembly") << done.dump();
  EXPECT_EQ(done["trace_samples"], 0) << "the arm must not have moved";
  // At the pre-assembly pose of the insertion scene, it starts.
  ASSERT_TRUE(
      c.call("scene.reset", {{"scenario", "insertion"}, {"assembly", "usb_a"}, {"arm", "right"}}).contains("result"));
  const Json id2 = c.call("insert", {{"arm", "right"}, {"assembly", "usb_a"}})["result"]["id"];
  const Json done2 = c.call("job.wait", {{"id", id2}, {"timeout_s", 60}})["result"];
  EXPECT_NE(done2["result"]["reason"], "not_at_pre_assembly") << done2.dump();
  EXPECT_GT(done2["trace_samples"].get<int>(), 0);
}

TEST(ServerHardening, AGoalDirectionThatOverflowsIsReportedAgainstTheGoal) {
  Logger log(LogLevel::Off);
  Server server(mockOptions(), log);
  ServerThread running(server);
  LineClient c(server.port());
  for (const Json& direction : {Json{1e200, 1e200, 0.0}, Json{1e7, 0.0, 0.0}, Json{0.0, 0.0, 0.0}}) {
    const Json r = c.call(
        "insert", {{"arm", "right"},
                   {"goal", {{"direction", direction}, {"approach_distance_m", 0.01}, {"insertion_depth_m", 0.01}}}});
    ASSERT_EQ(LineClient::code(r), -32602) << r.dump();
    EXPECT_EQ(r["error"]["data"]["field"], "params.goal.direction") << r.dump();
  }
  // A large but finite direction is normalised.
  const Json ok =
      c.call("insert",
             {{"arm", "right"},
              {"goal", {{"direction", {0.0, 0.0, -1e5}}, {"approach_distance_m", 0.001}, {"insertion_depth_m", 0.001}}},
              {"parameters", {{"linear_timeout_s", 0.05}}}});
  ASSERT_TRUE(ok.contains("result")) << ok.dump();
  c.call("job.wait", {{"id", ok["result"]["id"]}, {"timeout_s", 5}});
}

TEST(ServerHardening, LongNamesAreEchoedBoundedAndABadStrategyNamesItsField) {
  Logger log(LogLevel::Off);
  Server server(mockOptions(), log);
  ServerThread running(server);
  LineClient c(server.port());
  const std::string huge(200000, 'z');
  for (const Json& r : {c.call("job.status", {{"id", huge}}), c.call("plan.get", {{"plan_id", huge}}), c.call(huge),
                        c.call("insert", {{"arm", huge}}), c.call("insert", {{"arm", "right"}, {"assembly", huge}}),
                        c.call("insert", {{"arm", "right"}, {"assembly", "usb_a"}, {"strategy", huge}})}) {
    ASSERT_TRUE(r.contains("error")) << r.dump().substr(0, 200);
    EXPECT_LT(r.dump().size(), 1000u) << r.dump().substr(0, 200);
  }
  // Through parameters.strategy with an assembly: was an internal error blaming the part's file.
  const Json bad = c.call("insert", {{"arm", "right"}, {"assembly", "usb_a"}, {"parameters", {{"strategy", "bogus"}}}});
  ASSERT_EQ(LineClient::code(bad), -32602) << bad.dump();
  EXPECT_EQ(bad["error"]["data"]["field"], "params.parameters.strategy");
}

TEST(ServerHardening, ConnectionsBeyondTheLimitGetOneErrorAndAreClosed) {
  Logger log(LogLevel::Off);
  ServerOptions o = mockOptions();
  o.max_connections = 2;
  Server server(o, log);
  ServerThread running(server);
  LineClient a(server.port()), b(server.port());
  ASSERT_TRUE(a.call("server.info").contains("result"));
  ASSERT_TRUE(b.call("server.info").contains("result"));
  LineClient refused(server.port(), 5);
  const Json e = refused.next();
  EXPECT_EQ(e["error"]["data"]["kind"], "busy");
  EXPECT_EQ(e["error"]["data"]["max_connections"], 2);
  EXPECT_TRUE(refused.closedByServer());
  // A slot frees when a client leaves.
  { LineClient gone(server.port(), 5); }
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_TRUE(a.call("server.info").contains("result"));
}

// Beyond half the write bound the server stops reading the client's requests (backpressure), and
// drops it once it has not read for the line timeout.
TEST(ServerHardening, AClientThatNeverReadsIsPausedThenDropped) {
  Logger log(LogLevel::Off);
  ServerOptions o = mockOptions();
  o.max_write_queue_bytes = 64 * 1024;
  o.line_timeout_s = 0.5;
  Server server(o, log);
  ServerThread running(server);
  LineClient hog(server.port(), 10);
  // Small socket buffers so that the server's queue, not the kernel, holds the answers.
  int small = 4096;
  ::setsockopt(hog.fd(), SOL_SOCKET, SO_RCVBUF, &small, sizeof small);
  std::string burst;
  for (int i = 0; i < 200; ++i) burst += line(request(i, "cell.describe"));
  bool dropped = false;
  for (int round = 0; round < 100 && !dropped; ++round) {
    try {
      hog.sendRaw(burst);
    } catch (const std::exception&) {
      dropped = true;  // the server closed: our sends fail
    }
  }
  EXPECT_TRUE(dropped || hog.closedByServer());
  LineClient other(server.port());
  EXPECT_TRUE(other.call("server.info").contains("result"));
}

TEST(ServerHardening, AHalfSentLineTimesOutButAnIdleConnectionDoesNot) {
  Logger log(LogLevel::Off);
  ServerOptions o = mockOptions();
  o.line_timeout_s = 0.3;
  Server server(o, log);
  ServerThread running(server);
  LineClient slow(server.port(), 5), idle(server.port(), 5);
  ASSERT_TRUE(idle.call("server.info").contains("result"));
  slow.sendRaw("{\"jsonrpc\":\"2.0\",\"id\":1,");
  const auto t0 = Clock::now();
  EXPECT_TRUE(slow.closedByServer());
  EXPECT_LT(Clock::now() - t0, std::chrono::seconds(3));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  EXPECT_TRUE(idle.call("server.info").contains("result")) << "no line begun: no timeout";
}

TEST(ServerHardening, HttpRequestsAreRefusedAndTheirBodyIsNeverRun) {
  Logger log(LogLevel::Off);
  Server server(mockOptions(), log);
  ServerThread running(server);
  LineClient browser(server.port(), 5);
  const std::string body = line(request(1, "insert", longInsert()));
  browser.sendRaw("POST / HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: text/plain\r\nContent-Length: " +
                  std::to_string(body.size()) + "\r\n\r\n" + body);
  const Json e = browser.next();
  EXPECT_EQ(e["error"]["data"]["kind"], "invalid_request");
  EXPECT_NE(e["error"]["message"].get<std::string>().find("not HTTP"), std::string::npos);
  EXPECT_TRUE(browser.closedByServer());
  LineClient c(server.port());
  EXPECT_TRUE(c.call("job.list")["result"]["jobs"].empty()) << "the POST body ran";
}

TEST(ServerHardening, FailedAuthRevokesAndIsRateLimited) {
  Logger log(LogLevel::Off);
  ServerOptions o = mockOptions();
  o.token = "s3cret";
  o.auth_failures_per_connection = 3;
  o.auth_failures_per_peer = 5;
  o.auth_window_s = 30.0;
  Server server(o, log);
  ServerThread running(server);
  {
    LineClient c(server.port(), 5);
    ASSERT_EQ(c.call("auth", {{"token", "s3cret"}})["result"]["authenticated"], true);
    EXPECT_EQ(LineClient::code(c.call("auth", {{"token", "guess"}})), -32001);
    EXPECT_EQ(LineClient::code(c.call("job.cancel", {{"id", "job-1"}})), -32001) << "a wrong token must revoke";
    EXPECT_EQ(LineClient::code(c.call("auth", {{"token", "guess2"}})), -32001);
    const Json third = c.call("auth", {{"token", "guess3"}});
    EXPECT_NE(third["error"]["message"].get<std::string>().find("closed"), std::string::npos);
    EXPECT_TRUE(c.closedByServer()) << "three failures close the connection";
  }
  // 3 failures so far from 127.0.0.1; two more reach the per-peer limit.
  {
    LineClient c(server.port(), 5);
    EXPECT_EQ(LineClient::code(c.call("auth", {{"token", "a"}})), -32001);
    EXPECT_EQ(LineClient::code(c.call("auth", {{"token", "b"}})), -32001);
  }
  LineClient c(server.port(), 5);
  const Json refused = c.call("auth", {{"token", "s3cret"}});  // even the right token, for now
  ASSERT_EQ(LineClient::code(refused), -32001) << refused.dump();
  EXPECT_GT(refused["error"]["data"]["retry_after_s"].get<double>(), 0.0);
  EXPECT_NE(refused["error"]["message"].get<std::string>().find("too many failed auth attempts"), std::string::npos);
}

TEST(AuthLimiter, BlocksAPeerForTheWindowAndForgetsTheStalest) {
  AuthLimiter limiter(2, std::chrono::seconds(10), 2);
  const auto t0 = Clock::now();
  EXPECT_FALSE(limiter.retryAfter("a", t0));
  limiter.recordFailure("a", t0);
  EXPECT_FALSE(limiter.retryAfter("a", t0));
  limiter.recordFailure("a", t0 + std::chrono::seconds(1));
  const auto wait = limiter.retryAfter("a", t0 + std::chrono::seconds(2));
  ASSERT_TRUE(wait);
  EXPECT_NEAR(*wait, 8.0, 1e-6);
  EXPECT_FALSE(limiter.retryAfter("a", t0 + std::chrono::seconds(11)));
  EXPECT_FALSE(limiter.retryAfter("b", t0)) << "per peer";
  limiter.recordFailure("b", t0 + std::chrono::seconds(1));
  limiter.recordFailure("c", t0 + std::chrono::seconds(2));
  limiter.recordFailure("d", t0 + std::chrono::seconds(3));
  EXPECT_LE(limiter.trackedPeers(), 2u);
}

TEST(ServerHardening, ShutdownWhileAPlanRunsIsPromptAndSafe) {
  if (!haveTwin()) GTEST_SKIP() << "twin not in this build";
  Logger log(LogLevel::Off);
  const ServerOptions o = twinOptions();
  auto server = std::make_unique<Server>(o, log);
  std::thread thread([&] { server->run(); });
  {
    LineClient c(server->port(), 60);
    ASSERT_TRUE(
        c.call("scene.reset", {{"scenario", "table"}, {"assembly", "manifold"}, {"seed", 11}}).contains("result"));
    // A first plan builds the planner (not interruptible); a second one with a long budget is the
    // one shut down in the middle.
    const Json first = c.call("plan", {{"assembly", "manifold"}, {"include_steps", false}});
    ASSERT_TRUE(first.contains("result") || first.contains("error"));
    c.sendRaw(
        line(request(99, "plan",
                     {{"assembly", "manifold"},
                      {"include_steps", false},
                      {"options", {{"time_budget_s", 600}, {"perpendicular_handover", "required"}, {"seed", 5}}}})));
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    const auto t0 = Clock::now();
    server->requestStop("test: shutdown while planning");
    thread.join();
    EXPECT_LT(Clock::now() - t0, std::chrono::seconds(3)) << "the plan in progress was waited for";
  }
  server.reset();
}

TEST(ServerHardening, ShutdownStopsARunningJobSafelyAndKeepsItsTrace) {
  TempDir dir;
  Logger log(LogLevel::Off);
  ServerOptions o = mockOptions();
  o.journal_dir = dir.str();
  std::string id;
  {
    Server server(o, log);
    std::thread thread([&] { server.run(); });
    LineClient c(server.port());
    id = c.call("insert", longInsert())["result"]["id"];
    waitRunning(c, id);
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    const auto t0 = Clock::now();
    server.requestStop("SIGTERM");
    thread.join();
    EXPECT_LT(Clock::now() - t0, std::chrono::seconds(1));
  }
  // Restarted from the journal: the job ended interrupted, stopped safely, with its trace.
  Server again(o, log);
  ServerThread running(again);
  LineClient c(again.port());
  const Json status = c.call("job.status", {{"id", id}})["result"];
  EXPECT_EQ(status["state"], "interrupted");
  EXPECT_NE(status["message"].get<std::string>().find("stopped safely"), std::string::npos) << status.dump();
  EXPECT_GT(status["trace_samples"].get<int>(), 10);
  const Json trace = c.call("job.trace", {{"id", id}, {"limit", 10000}})["result"];
  EXPECT_EQ(trace["total"], status["trace_samples"]);
}

TEST(ServerHardening, ARunningJobsTraceReachesTheJournalInChunks) {
  TempDir dir;
  Logger log(LogLevel::Off);
  ServerOptions o = mockOptions();
  o.journal_dir = dir.str();
  Server server(o, log);
  ServerThread running(server);
  LineClient c(server.port());
  const Json id = c.call("insert", longInsert())["result"]["id"];
  waitRunning(c, id);
  std::this_thread::sleep_for(std::chrono::milliseconds(2300));
  // While it runs, the trace file already holds at least the samples of a second ago.
  const std::string path = dir.str() + "/traces/" + id.get<std::string>() + ".jsonl";
  std::ifstream in(path);
  std::string text;
  int lines = 0;
  while (std::getline(in, text)) ++lines;
  EXPECT_GT(lines - 1, 100) << path;  // 125 samples a second on the paced mock
  EXPECT_EQ(c.call("job.status", {{"id", id}})["result"]["state"], "running");
  c.call("job.cancel", {{"id", id}});
  c.call("job.wait", {{"id", id}, {"timeout_s", 5}});
}

// Issue 19: a guided manifold job stayed in retract for 29,000 simulated seconds and never ended;
// whatever a phase does, the watchdog ends the job with the arm stopped and the trace bounded.
TEST(ServerHardening, TheWatchdogEndsAJobThatRunsTooLong) {
  Logger log(LogLevel::Off);
  ServerOptions o = mockOptions();
  o.realtime = false;
  o.job_watchdog_s = 0.5;
  Server server(o, log);
  ServerThread running(server);
  LineClient c(server.port());
  const Json id = c.call("insert", longInsert())["result"]["id"];  // 2.5 s of approach
  const Json done = c.call("job.wait", {{"id", id}, {"timeout_s", 10}})["result"];
  EXPECT_EQ(done["state"], "failed");
  EXPECT_EQ(done["result"]["reason"], "watchdog_timeout") << done.dump();
  EXPECT_NE(done["message"].get<std::string>().find("watchdog"), std::string::npos);
  EXPECT_LE(done["trace_samples"].get<int>(), static_cast<int>(0.5 / 0.008) + 3);
  EXPECT_GE(done["trace_samples"].get<int>(), static_cast<int>(0.5 / 0.008) - 3);
  const Json arm = c.call("cell.state")["result"]["arms"]["right"];
  for (double v : arm["qd"]) EXPECT_EQ(v, 0.0) << "arm still moving after the watchdog";
  // The next job gets its own full allowance.
  const Json short_job = c.call("insert", {{"arm", "right"},
                                           {"goal", {{"approach_distance_m", 0.002}, {"insertion_depth_m", 0.01}}},
                                           {"parameters", {{"linear_timeout_s", 0.1}}}})["result"]["id"];
  const Json second = c.call("job.wait", {{"id", short_job}, {"timeout_s", 10}})["result"];
  EXPECT_NE(second["result"]["reason"], "watchdog_timeout") << second.dump();
}

TEST(JobJournal, OutOfRangeRecordsAreSkippedAndIdsStayUnique) {
  TempDir dir;
  Logger log(LogLevel::Off);
  {
    std::ofstream out(dir.str() + "/jobs.jsonl");
    auto record = [](const std::string& id, Json extra = Json::object()) {
      Json job{{"id", id}, {"kind", "insert"}, {"state", "succeeded"}, {"trace_samples", 0}};
      for (auto& [k, v] : extra.items()) job[k] = v;
      return Json{{"v", 1}, {"type", "job"}, {"job", job}}.dump();
    };
    out << record("job-3") << '\n';
    out << record("job-4", {{"trace_samples", -1}}) << '\n';
    out << record("job-18446744073709551615") << '\n';
    out << record("job-99999999999999999999") << '\n';
    out << record("job-5", {{"created_at", -7}}) << '\n';
    out << record("job-6", {{"kind", "rm -rf"}}) << '\n';
    out << record("x-7") << '\n';
    out << "{\"v\":1,\"type\":\"job\",\"job\":{\"id\":\"job-8\",\"state\":\"queued\",\"kind\":\"insert\",\"x\":1e400}}"
           "\n";
    out << std::string(10000, '[') << '\n';
  }
  JobStore store(log, dir.str(), 8);
  const auto all = store.all();
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0]->id(), "job-3");
  InsertSpec spec;
  const auto fresh = store.submit(Json::object(), spec);
  EXPECT_EQ(fresh->id(), "job-4");
  EXPECT_EQ(store.find("job-3")->state(), JobState::Succeeded) << "an old job was replaced";
}

}  // namespace
}  // namespace twinsert::server
