// End to end over the UR protocols: twinsert-server with --backend ur against the emulator, driven
// through the JSON-lines API as a factory client would. The square peg `insert`, the manifold's
// whole `assemble` job, and jobs that a fault ends: each fails with a named reason, the server
// stays up, and the cell recovers.
#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <thread>

#include "emulated_ur_cell.hpp"
#include "line_client.hpp"
#include "twinsert/server/server.hpp"

namespace twinsert::testing {
namespace {

using protocol::Json;
using server::testing::LineClient;
using server::testing::ServerThread;

// The emulator with a scene, the cell file it writes (PC-side ports left free), and a server on it.
class UrServerTest : public ::testing::Test {
 protected:
  void startRig(const Json& scene, std::string mirror = {}, double mirror_max_force_n = 40.0) {
    ursim::EmulatorOptions o = emulatorOptions(ur::ControllerGeneration::Cb3);
    o.scene = scene;
    description_ = core::loadCell(cellFile());
    emulator_ = std::make_unique<ursim::UrEmulator>(description_, std::move(o));
    emulator_->start();
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    cell_file_ = std::filesystem::temp_directory_path() /
                 ("twinsert_ur_" + std::to_string(::getpid()) + "_" + info->name() + ".json");
    emulator_->writeCellFile(cellFile(), cell_file_.string());
    std::ifstream in(cell_file_);
    Json doc = Json::parse(in);
    for (auto& arm : doc["arms"]) {
      arm["ur"]["reverse_port"] = 0;       // tests run side by side
      arm["ur"]["stale_timeout_s"] = 2.0;  // lock-step: the controller clock is not wall time
    }
    std::ofstream(cell_file_) << doc.dump(1);
    server::ServerOptions so;
    so.backend = "ur";
    so.mirror = std::move(mirror);
    so.mirror_max_force_divergence_n = mirror_max_force_n;
    so.cell_file = cell_file_.string();
    so.listen = server::ListenAddress{"127.0.0.1", 0};
    server_ = std::make_unique<server::Server>(so, log_);
    thread_ = std::make_unique<ServerThread>(*server_);
    client_ = std::make_unique<LineClient>(server_->port(), 120);
  }
  void TearDown() override {
    client_.reset();
    thread_.reset();
    server_.reset();
    if (emulator_) emulator_->stop();
    std::error_code ec;
    std::filesystem::remove(cell_file_, ec);
  }
  LineClient& c() { return *client_; }
  Json startup() {
    const Json r = c().call("cell.startup", {{"timeout_s", 60}});
    EXPECT_TRUE(r.contains("result")) << r.dump();
    return r;
  }
  Json wait(const Json& id, double timeout_s) {
    const Json r = c().call("job.wait", {{"id", id}, {"timeout_s", timeout_s}});
    EXPECT_TRUE(r.contains("result")) << r.dump();
    return r.value("result", Json::object());
  }
  // Polls job.status until `pred(record)` or about 60 s.
  template <class Pred>
  Json waitFor(const Json& id, Pred pred) {
    Json rec;
    for (int i = 0; i < 6000; ++i) {
      rec = c().call("job.status", {{"id", id}})["result"];
      if (pred(rec)) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));  // polling a remote state, as a client does
    }
    return rec;
  }
  Json emulatorState() { return emulator_->control({{"method", "state"}}); }
  Json partPose(const std::string& name) {
    const Json state = emulatorState();
    EXPECT_TRUE(state.contains("parts")) << state.dump();
    for (const Json& p : state.value("parts", Json::array()))
      if (p["name"] == name) return Json{{"position", p["position"]}, {"quaternion_xyzw", p["quaternion_xyzw"]}};
    ADD_FAILURE() << "no part " << name << " in " << state.dump().substr(0, 500);
    return nullptr;
  }

  static Json insertionScene(Json offset) {
    return Json{{"scenario", "insertion"},
                {"assembly", "square_peg"},
                {"arm", "right"},
                {"seed", 3},
                {"scene_errors", {{"hole_offset_m", std::move(offset)}}}};
  }
  static Json insertRequest() {
    return Json{{"arm", "right"}, {"goal", {{"approach_distance_m", 0.005}, {"insertion_depth_m", 0.015}}}};
  }

  server::Logger log_{server::LogLevel::Off};
  core::CellDescription description_;
  std::unique_ptr<ursim::UrEmulator> emulator_;
  std::filesystem::path cell_file_;
  std::unique_ptr<server::Server> server_;
  std::unique_ptr<ServerThread> thread_;
  std::unique_ptr<LineClient> client_;
};

TEST_F(UrServerTest, TheSquarePegInsertsOverTheUrProtocols) {
  startRig(insertionScene({0.0016, -0.0008}));
  const Json info = c().call("server.info")["result"];
  EXPECT_EQ(info["backend"], "ur");
  ASSERT_EQ(info["connections"].size(), 2u);
  const Json up = startup();
  ASSERT_EQ(up["result"]["ready"], true) << up.dump();
  for (const Json& arm : c().call("cell.describe")["result"]["connections"]) EXPECT_EQ(arm["state"], "ready") << arm;
  const Json job = c().call("insert", insertRequest());
  ASSERT_TRUE(job.contains("result")) << job.dump();
  const Json rec = wait(job["result"]["id"], 300);
  ASSERT_EQ(rec["state"], "succeeded") << rec.dump();
  EXPECT_GT(rec["result"]["phase_time_s"]["spiral"].get<double>(), 0.0);
  EXPECT_LT(rec["result"]["peak_force_n"].get<double>(), 40.0);
  // Ground truth from the emulator's twin: the peg is in the hole.
  const Json peg = partPose("peg")["position"], block = partPose("block")["position"];
  EXPECT_LT(std::hypot(peg[0].get<double>() - block[0].get<double>(), peg[1].get<double>() - block[1].get<double>()),
            0.0008);
  EXPECT_LT(peg[2].get<double>() - (block[2].get<double>() + 0.005), 0.001);
}

TEST_F(UrServerTest, TheManifoldAssemblesOverTheUrProtocols) {
  startRig(Json{{"scenario", "table"}, {"assembly", "manifold"}, {"seed", 4}});
  ASSERT_EQ(startup()["result"]["ready"], true);
  // A physical cell has no scene: the client gives the parts' poses (here the emulator's truth).
  const Json initial{{"mating", partPose("manifold_mating")}, {"assembly", partPose("manifold_assembly")}};
  const Json r = c().call("assemble", {{"assembly", "manifold"}, {"initial", initial}, {"options", {{"seed", 4}}}});
  ASSERT_TRUE(r.contains("result")) << r.dump();
  const Json rec = wait(r["result"]["id"], 900);
  ASSERT_EQ(rec["state"], "succeeded") << rec.dump().substr(0, 3000);
  EXPECT_TRUE(rec["result"]["insertion"]["success"].get<bool>());
}

TEST_F(UrServerTest, AnRtdeSocketThatDiesMidJobFailsTheJobWithTheReason) {
  startRig(insertionScene({0.006, 0.0}));  // beyond the spiral: a long search
  ASSERT_EQ(startup()["result"]["ready"], true);
  const Json id = c().call("insert", insertRequest())["result"]["id"];
  waitFor(id, [](const Json& rec) { return rec.value("phase", "").find("spiral") != std::string::npos; });
  ASSERT_EQ(emulator_->control({{"method", "drop"}, {"params", {{"arm", "right"}, {"socket", "rtde"}}}})["ok"], true);
  const Json rec = wait(id, 120);
  EXPECT_EQ(rec["state"], "failed") << rec.dump();
  EXPECT_NE(rec.value("message", "").find("RTDE"), std::string::npos) << rec.dump();
  // The other arm, the job store and the server are untouched; the arm comes back.
  const Json conns = c().call("server.info")["result"]["connections"];
  EXPECT_EQ(conns[0]["state"], "ready") << conns.dump();
  ASSERT_EQ(startup()["result"]["ready"], true);
  // A new job runs to its own end again: the search, which cannot reach this hole, not a fault.
  const Json again = c().call("insert", insertRequest());
  ASSERT_TRUE(again.contains("result")) << again.dump();
  const Json second = wait(again["result"]["id"], 300);
  EXPECT_EQ(second["result"]["reason"], "hole_not_found") << second.dump().substr(0, 1500);
}

TEST_F(UrServerTest, AProtectiveStopMidInsertionFailsTheJobAndUnlocksAfterFiveSeconds) {
  startRig(insertionScene({0.006, 0.0}));  // beyond the spiral: a long search
  ASSERT_EQ(startup()["result"]["ready"], true);
  const Json id = c().call("insert", insertRequest())["result"]["id"];
  waitFor(id, [](const Json& rec) { return rec.value("phase", "").find("spiral") != std::string::npos; });
  ASSERT_EQ(emulator_->control({{"method", "protective_stop"}, {"params", {{"arm", "right"}}}})["ok"], true);
  const Json rec = wait(id, 120);
  EXPECT_EQ(rec["state"], "failed") << rec.dump();
  EXPECT_EQ(c().call("cell.state")["result"]["arms"]["right"]["safety_mode"], 3);
  const Json early = c().call("cell.unlock_protective_stop", {{"arm", "right"}});
  ASSERT_TRUE(early.contains("error")) << early.dump();
  EXPECT_NE(early["error"]["message"].get<std::string>().find("Cannot unlock"), std::string::npos);
  const double t0 = c().call("cell.state")["result"]["time_s"];
  while (c().call("cell.state")["result"]["time_s"].get<double>() < t0 + 5.5)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  const Json late = c().call("cell.unlock_protective_stop", {{"arm", "right"}});
  ASSERT_TRUE(late.contains("result")) << late.dump();
  ASSERT_EQ(startup()["result"]["ready"], true);
  EXPECT_EQ(c().call("cell.state")["result"]["arms"]["right"]["safety_mode"], 1);
}

TEST_F(UrServerTest, InMirrorModeTheTwinFollowsAndTheJobRunsOverTheUrProtocols) {
  const Json scene = insertionScene({0.0016, -0.0008});
  startRig(scene, "twin");
  // The twin's scene is the mirror's belief: the same insertion scene as the real cell's.
  ASSERT_TRUE(c().call("scene.reset", scene).contains("result"));
  ASSERT_EQ(startup()["result"]["ready"], true);
  const Json id = c().call("insert", insertRequest())["result"]["id"];
  const Json rec = wait(id, 300);
  EXPECT_EQ(rec["state"], "succeeded") << rec.dump().substr(0, 2000);
  const Json mirror = c().call("cell.state")["result"]["mirror"];
  ASSERT_TRUE(mirror.is_object());
  EXPECT_LT(mirror["arms"]["right"]["tcp_divergence_m"].get<double>(), 0.002) << mirror.dump();
}

TEST_F(UrServerTest, InMirrorModeADivergenceStopsTheJob) {
  // The twin's scene has no hole block: when the real peg meets the block, the forces differ.
  startRig(insertionScene({0.0016, -0.0008}), "twin", 3.0);
  ASSERT_EQ(startup()["result"]["ready"], true);
  const Json id = c().call("insert", insertRequest())["result"]["id"];
  const Json rec = wait(id, 300);
  EXPECT_EQ(rec["state"], "failed") << rec.dump().substr(0, 2000);
  EXPECT_EQ(rec["result"]["reason"], "mirror_divergence") << rec.dump().substr(0, 2000);
  EXPECT_NE(rec.value("message", "").find("wrist force"), std::string::npos) << rec.value("message", "");
}

TEST(UrServerWithoutCell, StaysUpAndNamesWhyTheArmsAreNotReady) {
  // A cell file whose controllers are not there (a closed loopback port).
  ur::TcpListener probe;
  ASSERT_TRUE(ur::TcpListener::listen({"127.0.0.1", 0}, probe).ok());
  const int dead_port = probe.endpoint().port;
  probe.close();
  std::ifstream in(cellFile());
  Json doc = Json::parse(in);
  for (auto& arm : doc["arms"]) {
    arm["urdf"] = std::string(TWINSERT_ASSETS_DIR) + "/robots/ur3_2f85.urdf";
    arm["ur"] = {{"robot_address", "127.0.0.1"},
                 {"generation", "cb3"},
                 {"pc_address", "127.0.0.1"},
                 {"reverse_port", 0},
                 {"ports",
                  {{"rtde", dead_port},
                   {"dashboard", dead_port},
                   {"primary", dead_port},
                   {"gripper", dead_port},
                   {"ft300", dead_port}}}};
  }
  const auto path =
      std::filesystem::temp_directory_path() / ("twinsert_ur_dead_" + std::to_string(::getpid()) + ".json");
  std::ofstream(path) << doc.dump();
  server::Logger log(server::LogLevel::Off);
  server::ServerOptions so;
  so.backend = "ur";
  so.cell_file = path.string();
  so.listen = server::ListenAddress{"127.0.0.1", 0};
  server::Server s(so, log);
  ServerThread t(s);
  LineClient c(s.port());
  const Json conns = c.call("server.info")["result"]["connections"];
  ASSERT_EQ(conns.size(), 2u);
  EXPECT_EQ(conns[0]["state"], "disconnected");
  const Json r = c.call("cell.startup", {{"timeout_s", 1.0}});
  ASSERT_TRUE(r.contains("error")) << r.dump();
  EXPECT_NE(r["error"]["message"].get<std::string>().find("RTDE"), std::string::npos) << r.dump();
  const Json job =
      c.call("insert", {{"arm", "right"}, {"goal", {{"approach_distance_m", 0.005}, {"insertion_depth_m", 0.01}}}});
  ASSERT_TRUE(job.contains("result"));
  const Json rec = c.call("job.wait", {{"id", job["result"]["id"]}, {"timeout_s", 30}})["result"];
  EXPECT_EQ(rec["state"], "failed");
  EXPECT_NE(rec.value("message", "").find("right arm: RTDE not connected"), std::string::npos) << rec.dump();
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace twinsert::testing
