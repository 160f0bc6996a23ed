#include "twinsert/tools/assembly_benchmark.hpp"

#include <algorithm>
#include <atomic>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <exception>
#include <iomanip>
#include <mutex>
#include <stdexcept>
#include <thread>

#include "twinsert/protocol/line_decoder.hpp"
#include "twinsert/server/log.hpp"
#include "twinsert/server/server.hpp"
#include "twinsert/trials/insertion_trials.hpp"
#include "twinsert/ur/tcp.hpp"

namespace twinsert::tools {

namespace {

using Clock = std::chrono::steady_clock;

double secondsSince(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// A blocking JSON-RPC client on one connection: one request at a time, its response matched by
// id (notifications and late answers to timed-out requests are skipped).
class ServerConnection {
 public:
  explicit ServerConnection(std::uint16_t port) {
    const ur::TcpStatus st = ur::TcpStream::connect(ur::TcpEndpoint{"127.0.0.1", port}, 10.0, stream_);
    if (!st.ok()) throw std::runtime_error("cannot connect to the in-process server: " + st.message);
  }

  // The whole response (with "result" or "error"); throws std::runtime_error when none arrives
  // within timeout_s or the connection fails.
  Json call(const std::string& method, const Json& params, double timeout_s) {
    const std::int64_t id = next_id_++;
    const std::string line =
        protocol::serializeLine(Json{{"jsonrpc", "2.0"}, {"id", id}, {"method", method}, {"params", params}});
    if (const ur::TcpStatus st = stream_.writeAll(line, 10.0); !st.ok())
      throw std::runtime_error(method + ": cannot send: " + st.message);
    const auto deadline = Clock::now() + std::chrono::duration<double>(timeout_s);
    std::vector<protocol::DecodedLine> lines;
    for (;;) {
      while (!pending_.empty()) {
        const protocol::JsonParse parsed = protocol::parseJson(pending_.front());
        pending_.pop_front();
        if (!parsed.value) throw std::runtime_error(method + ": the server's answer is not JSON: " + parsed.error);
        if (parsed.value->contains("id") && (*parsed.value)["id"] == id) return *parsed.value;
      }
      const double left = std::chrono::duration<double>(deadline - Clock::now()).count();
      if (left <= 0.0) throw std::runtime_error(method + ": no answer within " + std::to_string(timeout_s) + " s");
      std::size_t received = 0;
      const ur::TcpStatus st = stream_.readSome(buffer_, left, received);
      if (st.kind == ur::TcpStatus::Kind::Timeout) continue;
      if (!st.ok()) throw std::runtime_error(method + ": connection lost: " + st.message);
      lines.clear();
      decoder_.feed(std::string_view(reinterpret_cast<const char*>(buffer_.data()), received), lines);
      for (auto& l : lines)
        if (l.kind == protocol::DecodedLine::Kind::Line) pending_.push_back(std::move(l.text));
    }
  }

 private:
  ur::TcpStream stream_;
  // A plan with its steps is ~100 KB on one line; far more than any answer needs.
  protocol::LineDecoder decoder_{std::size_t{64} << 20};
  std::vector<std::uint8_t> buffer_ = std::vector<std::uint8_t>(std::size_t{1} << 16);
  std::deque<std::string> pending_;
  std::int64_t next_id_ = 1;
};

// One twinsert server in this process, served on its own thread for the object's life: what
// `twinsert-server --backend twin` is, without the pacing (jobs run as fast as the twin allows),
// the journal or the signal handling, on an ephemeral loopback port.
class InProcessServer {
 public:
  InProcessServer() : server_(options(), log_), thread_([this] { server_.run(); }) {}
  ~InProcessServer() {
    server_.requestStop("benchmark done");
    thread_.join();
  }
  InProcessServer(const InProcessServer&) = delete;
  InProcessServer& operator=(const InProcessServer&) = delete;
  std::uint16_t port() const { return server_.port(); }

 private:
  static server::ServerOptions options() {
    server::ServerOptions o;
    o.listen = server::ListenAddress{"127.0.0.1", 0};
    o.backend = "twin";
    o.realtime = false;
    o.io_threads = 1;
    o.handle_signals = false;
    return o;
  }
  server::Logger log_{server::LogLevel::Error};  // one per server: a logger is not shared
  server::Server server_;
  std::thread thread_;
};

bool terminalState(const std::string& state) {
  return state == "succeeded" || state == "failed" || state == "cancelled" || state == "interrupted";
}

double number(const Json& j, const char* key) {
  const auto it = j.find(key);
  return it != j.end() && it->is_number() ? it->get<double>() : 0.0;
}

std::string text(const Json& j, const char* key) {
  const auto it = j.find(key);
  return it != j.end() && it->is_string() ? it->get<std::string>() : std::string();
}

const Json& member(const Json& j, const char* key) {
  static const Json null_json = nullptr;
  if (!j.is_object()) return null_json;
  const auto it = j.find(key);
  return it != j.end() ? *it : null_json;
}

std::vector<StageTime> stagesFrom(const Json& stages, const char* time_key) {
  std::vector<StageTime> out;
  if (!stages.is_array()) return out;
  for (const Json& s : stages) out.push_back({text(s, "name"), number(s, time_key)});
  return out;
}

std::optional<TruthError> truthFrom(const Json& j, const char* axial_key) {
  if (!j.is_object()) return std::nullopt;
  return TruthError{number(j, axial_key), number(j, "lateral_m"), number(j, "angle_rad")};
}

void fail(TrialRecord& r, std::string stage, std::string reason, std::string message) {
  r.success = false;
  r.failure_stage = std::move(stage);
  r.failure_reason = std::move(reason);
  r.failure_message = std::move(message);
}

// An error response's stage, kind and message.
void failFromError(TrialRecord& r, const Json& error, const char* stage_of_infeasible) {
  const std::string kind = text(member(error, "data"), "kind");
  const std::string message = text(error, "message");
  if (kind == "infeasible")
    fail(r, stage_of_infeasible, failureKind(message), message);
  else
    fail(r, "server", kind.empty() ? std::string("error") : kind, message);
}

TrialRecord runTrial(ServerConnection& c, const BenchmarkOptions& o, std::uint64_t seed) {
  const auto t0 = Clock::now();
  Json scene = nullptr, plan = nullptr, job = nullptr;
  std::string lost;  // why the exchange broke off, if it did
  try {
    scene = c.call("scene.reset", Json{{"scenario", "table"}, {"assembly", o.assembly}, {"seed", seed}}, 600.0);
    if (!scene.contains("error")) {
      Json params = Json{{"assembly", o.assembly}};
      if (o.execute && !o.strategy.empty()) params["strategy"] = o.strategy;
      for (const auto& [key, value] : o.extra_params.items()) params[key] = value;
      plan = c.call(o.execute ? "assemble" : "plan", params, 900.0);
      const Json& id = member(member(plan, "result"), "id");
      if (o.execute && id.is_string()) {
        const auto give_up = t0 + std::chrono::duration<double>(o.job_timeout_s);
        bool cancelled = false;
        for (;;) {
          const Json answer = c.call("job.wait", Json{{"id", id}, {"timeout_s", 60.0}}, 120.0);
          if (answer.contains("error")) {
            job = nullptr;
            lost = "job.wait: " + text(answer["error"], "message");
            break;
          }
          job = answer["result"];
          if (terminalState(text(job, "state"))) break;
          if (!cancelled && Clock::now() > give_up) {
            // The arm stops within a cycle; the job then ends `cancelled` and the next scene.reset
            // does not find the server busy.
            (void)c.call("job.cancel", Json{{"id", id}}, 30.0);
            cancelled = true;
          }
        }
      }
    }
  } catch (const std::exception& e) {
    lost = e.what();
  }
  TrialRecord r = trialFromAnswers(seed, scene, plan, job);
  if (!lost.empty()) fail(r, "server", "no_answer", lost);
  r.wall_time_s = secondsSince(t0);
  return r;
}

// Median, p90 (linear between order statistics) and max.
QuantileStat statOf(std::vector<double> v) {
  QuantileStat s;
  s.count = static_cast<int>(v.size());
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  auto at = [&](double q) {
    const double x = q * static_cast<double>(v.size() - 1);
    const auto lo = static_cast<std::size_t>(x);
    const std::size_t hi = std::min(lo + 1, v.size() - 1);
    return v[lo] + (x - static_cast<double>(lo)) * (v[hi] - v[lo]);
  };
  s.median = at(0.5);
  s.p90 = at(0.9);
  s.max = v.back();
  return s;
}

// One time per stage name: a stage that recurs in a plan counts once, with its times summed.
std::map<std::string, double> byName(const std::vector<StageTime>& stages) {
  std::map<std::string, double> out;
  for (const auto& st : stages) out[st.name] += st.time_s;
  return out;
}

Json statJson(const QuantileStat& s) {
  return Json{{"count", s.count}, {"median", s.median}, {"p90", s.p90}, {"max", s.max}};
}

Json stagesJson(const std::vector<StageTime>& stages) {
  Json out = Json::array();
  for (const auto& s : stages) out.push_back(Json{{"name", s.name}, {"time_s", s.time_s}});
  return out;
}

Json truthJson(const std::optional<TruthError>& e, const char* axial_key) {
  if (!e) return nullptr;
  return Json{{"lateral_m", e->lateral_m}, {axial_key, e->axial_m}, {"angle_rad", e->angle_rad}};
}

}  // namespace

std::string failureKind(std::string_view message) {
  std::string s(message);
  auto dropThrough = [&s](std::string_view marker) {
    const auto at = s.find(marker);
    if (at != std::string::npos) s.erase(0, at + marker.size());
  };
  if (s.rfind("no plan for ", 0) == 0) dropThrough(": ");
  s = s.substr(0, s.find("; "));
  // A step's description ends in `"label"): ` (a label may hold ": " itself); an attempt's label in ": ".
  if (s.rfind("step ", 0) == 0) dropThrough("\"): ");
  if (s.rfind("with the ", 0) == 0) dropThrough(": ");
  std::string out;
  int depth = 0;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const char ch = s[i];
    if (ch == '(') ++depth;
    if (depth > 0) {
      if (ch == ')') --depth;
      continue;
    }
    const bool word_before = i > 0 && (std::isalnum(static_cast<unsigned char>(s[i - 1])) || s[i - 1] == '_');
    if (std::isdigit(static_cast<unsigned char>(ch)) && !word_before) {
      while (i + 1 < s.size() && (std::isdigit(static_cast<unsigned char>(s[i + 1])) || s[i + 1] == '.')) ++i;
      out += '#';
      continue;
    }
    if (ch == ' ' && (out.empty() || out.back() == ' ')) continue;
    out += ch;
  }
  while (!out.empty() && (out.back() == ' ' || out.back() == ':' || out.back() == ',')) out.pop_back();
  return out;
}

TrialRecord trialFromAnswers(std::uint64_t seed, const Json& scene_response, const Json& plan_response,
                             const Json& job_record) {
  TrialRecord r;
  r.seed = seed;
  if (const Json& e = member(scene_response, "error"); !e.is_null()) {
    failFromError(r, e, "scene");
    return r;
  }
  if (const Json& e = member(plan_response, "error"); !e.is_null()) {
    failFromError(r, e, "planning");
    r.planning_stats = member(member(e, "data"), "planning");
    return r;
  }
  const Json& answer = member(plan_response, "result");
  if (!answer.is_object()) {
    fail(r, "server", "no_answer", "no answer to plan / assemble");
    return r;
  }
  r.planning_stats = member(answer, "planning");
  const Json& plan = member(answer, "plan");
  r.mating_arm = text(plan, "mating_arm");
  r.handovers = static_cast<int>(number(plan, "handovers"));
  r.perpendicular_handover = member(plan, "perpendicular_handover") == true;
  r.estimated_duration_s = number(plan, "estimated_duration_s");
  r.planned_stages = stagesFrom(member(plan, "stages"), "estimated_time_s");
  if (!answer.contains("id")) {  // plan only
    r.success = member(answer, "success") == true;
    if (!r.success) fail(r, "planning", "unsuccessful", text(answer, "reason"));
    return r;
  }
  if (!job_record.is_object()) {
    fail(r, "server", "no_job_record", "the job's record never came");
    return r;
  }
  r.job_state = text(job_record, "state");
  const Json& result = member(job_record, "result");
  const Json& execution = member(result, "execution");
  r.reached_insertion = member(execution, "reached_insertion") == true;
  r.executed_s = number(execution, "duration_s");
  r.executed_stages = stagesFrom(member(execution, "stages"), "duration_s");
  const Json& insertion = member(result, "insertion");
  if (insertion.is_object()) {
    r.insertion_ran = true;
    r.insertion_s = number(insertion, "total_time_s");
    const Json& phases = member(insertion, "phase_time_s");
    r.linear_s = number(phases, "linear");
    r.spiral_s = number(phases, "spiral");
    r.impedance_s = number(phases, "impedance");
    r.retract_s = number(insertion, "retract_time_s");
    r.peak_force_n = number(insertion, "peak_force_n");
    r.peak_torque_nm = number(insertion, "peak_torque_nm");
  }
  r.preassembly_error = truthFrom(member(result, "preassembly_error"), "axial_m");
  const Json& final_error = member(result, "final_error");
  r.final_error = truthFrom(final_error, "depth_short_m");
  if (const Json& mated = member(final_error, "mated"); mated.is_boolean()) r.mated = mated.get<bool>();

  const std::string job_message = text(job_record, "message");
  if (r.job_state == "succeeded") {
    r.success = r.mated.value_or(true);
    if (!r.success)
      fail(r, "insertion", "ground_truth_not_mated",
           "the controller reported success but the ground truth says the part is not mated");
    return r;
  }
  const std::string reason = text(result, "reason");
  if (insertion.is_object()) {
    fail(r, "insertion", reason.empty() ? std::string("unknown") : reason, job_message);
  } else if (execution.is_object()) {
    // Why a step failed: its kind, and the reason unless it is the generic one (then the message's kind).
    std::string why = reason == "execution_failed" || reason.empty() ? failureKind(text(execution, "message")) : reason;
    const Json& step_kind = member(execution, "failed_step_kind");
    if (step_kind.is_string()) why = step_kind.get<std::string>() + ": " + why;
    fail(r, "execution", why, job_message);
  } else {
    fail(r, "server", reason.empty() ? r.job_state : reason, job_message);
  }
  return r;
}

BenchmarkSummary summarize(const BenchmarkOptions& options, const std::vector<TrialRecord>& records) {
  BenchmarkSummary s;
  s.assembly = options.assembly;
  s.strategy = options.strategy;
  s.execute = options.execute;
  s.trials = static_cast<int>(records.size());
  std::vector<double> planning, executed, insertion, linear, spiral, impedance, peak, pre_lat, pre_ax, pre_ang,
      final_short, final_lat, wall;
  std::map<std::string, std::vector<double>> planned_stages, executed_stages;
  for (const TrialRecord& r : records) {
    if (r.success)
      ++s.successes;
    else
      ++s.failures[r.failure_stage][r.failure_reason];
    if (r.planning_stats.is_object()) planning.push_back(number(r.planning_stats, "total_time_s"));
    for (const auto& [name, t] : byName(r.planned_stages)) planned_stages[name].push_back(t);
    if (r.reached_insertion) {  // every stage ran whole
      executed.push_back(r.executed_s);
      for (const auto& [name, t] : byName(r.executed_stages)) executed_stages[name].push_back(t);
    }
    if (r.insertion_ran) {
      peak.push_back(r.peak_force_n);
      if (r.success) {
        insertion.push_back(r.insertion_s);
        linear.push_back(r.linear_s);
        spiral.push_back(r.spiral_s);
        impedance.push_back(r.impedance_s);
      }
    }
    if (r.preassembly_error) {
      pre_lat.push_back(r.preassembly_error->lateral_m);
      pre_ax.push_back(std::abs(r.preassembly_error->axial_m));
      pre_ang.push_back(r.preassembly_error->angle_rad);
    }
    if (r.final_error) {
      final_short.push_back(r.final_error->axial_m);
      final_lat.push_back(r.final_error->lateral_m);
    }
    wall.push_back(r.wall_time_s);
  }
  s.success_rate = s.trials > 0 ? static_cast<double>(s.successes) / s.trials : 0.0;
  trials::wilsonInterval(s.successes, s.trials, s.wilson_low, s.wilson_high);
  for (auto& [name, v] : planned_stages) s.planned_stage_s[name] = statOf(std::move(v));
  for (auto& [name, v] : executed_stages) s.executed_stage_s[name] = statOf(std::move(v));
  s.planning_s = statOf(std::move(planning));
  s.executed_s = statOf(std::move(executed));
  s.insertion_s = statOf(std::move(insertion));
  s.linear_s = statOf(std::move(linear));
  s.spiral_s = statOf(std::move(spiral));
  s.impedance_s = statOf(std::move(impedance));
  s.peak_force_n = statOf(std::move(peak));
  s.preassembly_lateral_m = statOf(std::move(pre_lat));
  s.preassembly_axial_abs_m = statOf(std::move(pre_ax));
  s.preassembly_angle_rad = statOf(std::move(pre_ang));
  s.final_depth_short_m = statOf(std::move(final_short));
  s.final_lateral_m = statOf(std::move(final_lat));
  s.wall_s = statOf(std::move(wall));
  return s;
}

std::vector<TrialRecord> runBenchmark(const BenchmarkOptions& options, std::ostream* progress) {
  if (options.trials < 1) throw std::invalid_argument("trials must be at least 1");
  if (options.threads < 1) throw std::invalid_argument("threads must be at least 1");
  std::vector<TrialRecord> records(static_cast<std::size_t>(options.trials));
  std::atomic<int> next{0};
  std::mutex progress_mutex;
  const int workers = std::min(options.threads, options.trials);
  std::vector<std::exception_ptr> errors(static_cast<std::size_t>(workers));
  auto work = [&](int w) {
    try {
      InProcessServer server;
      ServerConnection connection(server.port());
      for (int k = next++; k < options.trials; k = next++) {
        TrialRecord r = runTrial(connection, options, options.seed + static_cast<std::uint64_t>(k));
        if (progress) {
          std::lock_guard lock(progress_mutex);
          *progress << "seed " << r.seed << ": ";
          if (r.success)
            *progress << "ok";
          else
            *progress << "FAILED " << r.failure_stage << ": " << r.failure_reason;
          *progress << " (" << std::fixed << std::setprecision(1) << r.wall_time_s << " s wall)" << std::endl;
        }
        records[static_cast<std::size_t>(k)] = std::move(r);
      }
    } catch (...) {
      errors[static_cast<std::size_t>(w)] = std::current_exception();
      next = options.trials;  // the others stop after their current trial
    }
  };
  std::vector<std::thread> threads;
  for (int w = 0; w < workers; ++w) threads.emplace_back(work, w);
  for (auto& t : threads) t.join();
  for (const auto& e : errors)
    if (e) std::rethrow_exception(e);
  return records;
}

Json toJson(const TrialRecord& r) {
  Json failure = nullptr;
  if (!r.success)
    failure = Json{{"stage", r.failure_stage}, {"reason", r.failure_reason}, {"message", r.failure_message}};
  Json final_error = truthJson(r.final_error, "depth_short_m");
  if (r.mated && final_error.is_object()) final_error["mated"] = *r.mated;
  return Json{{"seed", r.seed},
              {"success", r.success},
              {"failure", failure},
              {"job_state", r.job_state.empty() ? Json(nullptr) : Json(r.job_state)},
              {"planning", r.planning_stats},
              {"plan",
               {{"mating_arm", r.mating_arm},
                {"handovers", r.handovers},
                {"perpendicular_handover", r.perpendicular_handover},
                {"estimated_duration_s", r.estimated_duration_s},
                {"stages", stagesJson(r.planned_stages)}}},
              {"execution",
               {{"reached_insertion", r.reached_insertion},
                {"duration_s", r.executed_s},
                {"stages", stagesJson(r.executed_stages)}}},
              {"insertion",
               {{"ran", r.insertion_ran},
                {"total_time_s", r.insertion_s},
                {"phase_time_s", {{"linear", r.linear_s}, {"spiral", r.spiral_s}, {"impedance", r.impedance_s}}},
                {"retract_time_s", r.retract_s},
                {"peak_force_n", r.peak_force_n},
                {"peak_torque_nm", r.peak_torque_nm}}},
              {"preassembly_error", truthJson(r.preassembly_error, "axial_m")},
              {"final_error", final_error},
              {"wall_time_s", r.wall_time_s}};
}

Json benchmarkToJson(const BenchmarkOptions& options, const BenchmarkSummary& s,
                     const std::vector<TrialRecord>& records) {
  Json failures = Json::object();
  for (const auto& [stage, kinds] : s.failures)
    for (const auto& [kind, n] : kinds) failures[stage][kind] = n;
  Json planned = Json::object(), executed = Json::object();
  for (const auto& [name, st] : s.planned_stage_s) planned[name] = statJson(st);
  for (const auto& [name, st] : s.executed_stage_s) executed[name] = statJson(st);
  Json summary{
      {"assembly", s.assembly},
      {"strategy", s.strategy.empty() ? Json(nullptr) : Json(s.strategy)},
      {"mode", s.execute ? "execute" : "plan"},
      {"seed", options.seed},
      {"trials", s.trials},
      {"successes", s.successes},
      {"success_rate", s.success_rate},
      {"wilson95", {s.wilson_low, s.wilson_high}},
      {"failures", failures},
      {"planning_time_s", statJson(s.planning_s)},
      {"planned_stage_s", planned},
      {"executed_s", statJson(s.executed_s)},
      {"executed_stage_s", executed},
      {"insertion_time_s", statJson(s.insertion_s)},
      {"phase_time_s",
       {{"linear", statJson(s.linear_s)}, {"spiral", statJson(s.spiral_s)}, {"impedance", statJson(s.impedance_s)}}},
      {"peak_force_n", statJson(s.peak_force_n)},
      {"preassembly_error",
       {{"lateral_m", statJson(s.preassembly_lateral_m)},
        {"axial_abs_m", statJson(s.preassembly_axial_abs_m)},
        {"angle_rad", statJson(s.preassembly_angle_rad)}}},
      {"final_error", {{"depth_short_m", statJson(s.final_depth_short_m)}, {"lateral_m", statJson(s.final_lateral_m)}}},
      {"wall_time_s", statJson(s.wall_s)}};
  Json trials = Json::array();
  for (const auto& r : records) trials.push_back(toJson(r));
  return Json{{"summary", std::move(summary)}, {"trials", std::move(trials)}};
}

void printSummary(std::ostream& out, const BenchmarkSummary& s) {
  auto line = [&out](const std::string& what, const QuantileStat& st, double scale, const char* unit) {
    if (st.count == 0) return;
    out << "  " << std::left << std::setw(30) << what << " " << std::right << std::fixed << std::setprecision(3)
        << "median " << st.median * scale << ", p90 " << st.p90 * scale << ", max " << st.max * scale << " " << unit
        << " (" << st.count << ")\n";
  };
  out << s.assembly << (s.strategy.empty() ? "" : " ") << s.strategy << " ("
      << (s.execute ? "plan, execute, insert" : "plan only") << "): " << s.successes << "/" << s.trials
      << " succeeded, " << std::fixed << std::setprecision(1) << 100.0 * s.success_rate << "% (Wilson 95% "
      << 100.0 * s.wilson_low << "-" << 100.0 * s.wilson_high << "%)\n";
  for (const auto& [stage, kinds] : s.failures)
    for (const auto& [kind, n] : kinds) out << "  failed in " << stage << " x" << n << ": " << kind << "\n";
  line("planning", s.planning_s, 1.0, "s");
  for (const auto& [name, st] : s.planned_stage_s) line(std::string("planned ").append(name), st, 1.0, "s");
  for (const auto& [name, st] : s.executed_stage_s) line(std::string("executed ").append(name), st, 1.0, "s");
  line("executed (simulated)", s.executed_s, 1.0, "s");
  line("insertion (successes)", s.insertion_s, 1.0, "s");
  line("  linear", s.linear_s, 1.0, "s");
  line("  spiral", s.spiral_s, 1.0, "s");
  line("  impedance", s.impedance_s, 1.0, "s");
  line("peak force", s.peak_force_n, 1.0, "N");
  line("pre-assembly lateral", s.preassembly_lateral_m, 1e3, "mm");
  line("pre-assembly |axial|", s.preassembly_axial_abs_m, 1e3, "mm");
  line("pre-assembly angle", s.preassembly_angle_rad, 180.0 / M_PI, "deg");
  line("final depth short", s.final_depth_short_m, 1e3, "mm");
  line("final lateral", s.final_lateral_m, 1e3, "mm");
  line("wall per trial", s.wall_s, 1.0, "s");
}

}  // namespace twinsert::tools
