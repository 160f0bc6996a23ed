#include "twinsert/server/jobs.hpp"

#include "json_views.hpp"

#include <chrono>
#include <cmath>
#include <fstream>

namespace twinsert::server {

using protocol::ErrorCode;
using protocol::ProtocolError;

const char* jobStateName(JobState s) {
  switch (s) {
    case JobState::Queued:
      return "queued";
    case JobState::Running:
      return "running";
    case JobState::Succeeded:
      return "succeeded";
    case JobState::Failed:
      return "failed";
    case JobState::Cancelled:
      return "cancelled";
    case JobState::Interrupted:
      return "interrupted";
  }
  return "unknown";
}

std::optional<JobState> jobStateFromName(const std::string& name) {
  for (JobState s : {JobState::Queued, JobState::Running, JobState::Succeeded, JobState::Failed, JobState::Cancelled,
                     JobState::Interrupted})
    if (name == jobStateName(s)) return s;
  return std::nullopt;
}

Json JobRecord::toJson() const {
  auto stamp = [](double t) { return t > 0.0 ? Json(t) : Json(nullptr); };
  return Json{{"id", id},
              {"kind", kind},
              {"state", jobStateName(state)},
              {"created_at", stamp(created_at)},
              {"started_at", stamp(started_at)},
              {"finished_at", stamp(finished_at)},
              {"request", request},
              {"result", result},
              {"message", message},
              {"phase", phase},
              {"trace_samples", trace_samples}};
}

namespace {

// Largest job number accepted from a journal: ids stay far from wrapping, and exactly
// representable as a double for clients that parse JSON numbers that way.
constexpr std::uint64_t kMaxJobNumber = 1'000'000'000'000'000ULL;

[[noreturn]] void badRecord(const std::string& field, const std::string& why) {
  throw std::runtime_error("job record field '" + field + "' " + why);
}

std::uint64_t jobNumber(const std::string& id) {
  if (id.size() < 5 || id.size() > 4 + 15 || id.rfind("job-", 0) != 0) return 0;
  std::uint64_t n = 0;
  for (std::size_t i = 4; i < id.size(); ++i) {
    if (id[i] < '0' || id[i] > '9') return 0;
    n = n * 10 + static_cast<std::uint64_t>(id[i] - '0');
  }
  return n < kMaxJobNumber ? n : 0;
}

const Json& field(const Json& j, const char* key) {
  if (!j.contains(key)) badRecord(key, "is missing");
  return j[key];
}

std::string stringField(const Json& j, const char* key) {
  const Json& v = field(j, key);
  if (!v.is_string()) badRecord(key, "must be a string");
  return v.get<std::string>();
}

double stampField(const Json& j, const char* key) {
  if (!j.contains(key) || j[key].is_null()) return 0.0;
  const Json& v = j[key];
  if (!v.is_number() || !std::isfinite(v.get<double>()) || v.get<double>() < 0.0 || v.get<double>() > 1e11)
    badRecord(key, "must be a unix time in seconds, or null");
  return v.get<double>();
}

}  // namespace

JobRecord JobRecord::fromJson(const Json& j) {
  if (!j.is_object()) badRecord("job", "must be an object");
  JobRecord r;
  r.id = stringField(j, "id");
  if (jobNumber(r.id) == 0) badRecord("id", "must be job-N with 0 < N < 10^15, got '" + protocol::brief(r.id) + "'");
  r.kind = stringField(j, "kind");
  if (r.kind != "insert" && r.kind != "execute" && r.kind != "assemble")
    badRecord("kind", "must be insert, execute or assemble");
  const auto state = jobStateFromName(stringField(j, "state"));
  if (!state) badRecord("state", "is not a job state");
  r.state = *state;
  r.created_at = stampField(j, "created_at");
  r.started_at = stampField(j, "started_at");
  r.finished_at = stampField(j, "finished_at");
  if (j.contains("request")) {
    if (!j["request"].is_object()) badRecord("request", "must be an object");
    r.request = j["request"];
  }
  if (j.contains("result")) {
    if (!j["result"].is_null() && !j["result"].is_object()) badRecord("result", "must be an object or null");
    r.result = j["result"];
  }
  if (j.contains("message")) r.message = stringField(j, "message");
  if (j.contains("phase")) r.phase = stringField(j, "phase");
  if (j.contains("trace_samples")) {
    const Json& t = j["trace_samples"];
    if (!t.is_number_unsigned() || t.get<std::uint64_t>() > (std::uint64_t{1} << 40))
      badRecord("trace_samples", "must be a non-negative sample count");
    r.trace_samples = t.get<std::uint64_t>();
  }
  return r;
}

std::vector<compliance::TraceSample> Job::traceSlice(std::size_t offset, std::size_t limit) const {
  std::lock_guard lock(mutex_);
  if (offset >= trace_.size()) return {};
  const std::size_t end = std::min(trace_.size(), offset + limit);
  return {trace_.begin() + static_cast<std::ptrdiff_t>(offset), trace_.begin() + static_cast<std::ptrdiff_t>(end)};
}

void Job::setLoadedTrace(std::vector<compliance::TraceSample> trace, bool loaded) {
  std::lock_guard lock(mutex_);
  trace_ = std::move(trace);
  trace_loaded_ = loaded;
}

namespace {

std::uint64_t countTraceSamples(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::string line;
  std::uint64_t lines = 0;
  // Complete lines only: a line cut short by a crash has no '\n' and is not read back either.
  while (std::getline(in, line))
    if (!in.eof()) ++lines;
  return lines > 0 ? lines - 1 : 0;  // less the header
}

}  // namespace

double JobStore::now() {
  using namespace std::chrono;
  return duration_cast<duration<double>>(system_clock::now().time_since_epoch()).count();
}

JobStore::JobStore(Logger& log, std::optional<std::string> journal_dir, std::size_t max_queue)
    : log_(log), max_queue_(max_queue) {
  if (!journal_dir) return;
  journal_ = std::make_unique<Journal>(*journal_dir, log_);
  // Last record per job wins; file order is creation order for the first record of each.
  std::map<std::string, JobRecord> latest;
  std::vector<std::string> order;
  for (const Json& line : journal_->load()) {
    try {
      JobRecord r = JobRecord::fromJson(line.at("job"));
      if (!latest.count(r.id)) order.push_back(r.id);
      latest[r.id] = std::move(r);
    } catch (const std::exception& e) {
      log_.warn("journal_record_skipped", "why", e.what());
    }
  }
  for (const std::string& id : order) {
    JobRecord r = latest[id];
    if (!isTerminal(r.state)) {
      r.message = std::string("server stopped while the job was ") + jobStateName(r.state);
      r.state = JobState::Interrupted;
      r.finished_at = now();
      // The record was written when the job started; its trace went on in chunks.
      r.trace_samples = countTraceSamples(journal_->tracePath(r.id));
      journalRecord(r);
      log_.warn("job_interrupted_by_restart", "job", r.id);
    }
    // Ids continue after the highest restored one (fromJson bounds them far below wrapping).
    next_id_ = std::max<std::uint64_t>(next_id_, jobNumber(r.id) + 1);
    auto job = std::make_shared<Job>(std::move(r), std::nullopt);
    job->trace_loaded_ = false;
    jobs_[id] = job;
    order_.push_back(job);
  }
  log_.info("journal_loaded", "dir", *journal_dir, "jobs", order_.size());
}

JobStore::~JobStore() = default;

void JobStore::journalRecord(const JobRecord& r) {
  if (journal_) journal_->append(Json{{"v", 1}, {"type", "job"}, {"job", r.toJson()}});
}

std::shared_ptr<Job> JobStore::submit(Json request, InsertSpec spec) {
  return enqueue(std::move(request), "insert", std::move(spec), nullptr);
}

std::shared_ptr<Job> JobStore::submitPlan(Json request, const std::string& kind,
                                          std::shared_ptr<const planning::Plan> plan,
                                          std::optional<InsertSpec> insertion) {
  return enqueue(std::move(request), kind, std::move(insertion), std::move(plan));
}

std::shared_ptr<Job> JobStore::enqueue(Json request, const std::string& kind, std::optional<InsertSpec> spec,
                                       std::shared_ptr<const planning::Plan> plan) {
  std::shared_ptr<Job> job;
  // Held until "queued" is out: the control loop cannot report "running" before it.
  std::lock_guard emit_lock(emit_mutex_);
  {
    std::lock_guard lock(mutex_);
    if (closed_) throw ProtocolError(ErrorCode::BackendFault, "the server is stopping: no new jobs");
    if (queue_.size() >= max_queue_)
      throw ProtocolError(ErrorCode::Busy, "job queue is full (" + std::to_string(max_queue_) + " queued); retry later",
                          Json{{"queued", queue_.size()}, {"max_queue", max_queue_}});
    JobRecord r;
    while (jobs_.count("job-" + std::to_string(next_id_))) ++next_id_;  // never replace a job
    r.id = "job-" + std::to_string(next_id_++);
    r.created_at = now();
    r.request = std::move(request);
    r.kind = kind;
    job = std::make_shared<Job>(std::move(r), std::move(spec), std::move(plan));
    jobs_[job->id()] = job;
    order_.push_back(job);
    queue_.push_back(job);
    journalRecord(job->record_);
  }
  log_.info("job_queued", "job", job->id());
  emitHoldingEmitLock(Json{{"event", "state"}, {"job", job->id()}, {"state", "queued"}});
  return job;
}

std::shared_ptr<Job> JobStore::find(const std::string& id) const {
  std::lock_guard lock(mutex_);
  auto it = jobs_.find(id);
  return it == jobs_.end() ? nullptr : it->second;
}

std::vector<std::shared_ptr<Job>> JobStore::all() const {
  std::lock_guard lock(mutex_);
  return order_;
}

std::size_t JobStore::queued() const {
  std::lock_guard lock(mutex_);
  return queue_.size();
}

JobState JobStore::cancel(const std::shared_ptr<Job>& job) {
  {
    std::lock_guard lock(mutex_);
    for (auto it = queue_.begin(); it != queue_.end(); ++it) {
      if (*it == job) {
        queue_.erase(it);
        break;
      }
    }
  }
  const JobState state = job->state();
  if (state == JobState::Queued) {
    finish(job, JobState::Cancelled, nullptr, "cancelled before it started");
    return JobState::Cancelled;
  }
  if (state == JobState::Running) job->cancel_requested = true;
  return state;
}

std::shared_ptr<Job> JobStore::takeNext() {
  std::shared_ptr<Job> job;
  {
    std::lock_guard lock(mutex_);
    if (queue_.empty()) return nullptr;
    job = queue_.front();
    queue_.pop_front();
    // In the same critical section as the state, so that a client that has read "running" from
    // job.status finds the job as cell.state's active_job.
    running_id_ = job->id();
    std::lock_guard job_lock(job->mutex_);
    job->record_.state = JobState::Running;
    job->record_.started_at = now();
    journalRecord(job->record_);
  }
  log_.info("job_started", "job", job->id());
  emit(Json{{"event", "state"}, {"job", job->id()}, {"state", "running"}});
  return job;
}

std::string JobStore::runningJobId() const {
  std::lock_guard lock(mutex_);
  return running_id_;
}

void JobStore::setPhase(const std::shared_ptr<Job>& job, const std::string& phase) {
  {
    std::lock_guard lock(job->mutex_);
    job->record_.phase = phase;
  }
  emit(Json{{"event", "phase"}, {"job", job->id()}, {"phase", phase}});
}

void JobStore::finish(const std::shared_ptr<Job>& job, JobState state, Json result, const std::string& message) {
  JobRecord snapshot;
  {
    std::lock_guard store_lock(mutex_);  // with the state: see takeNext()
    std::lock_guard lock(job->mutex_);
    if (isTerminal(job->record_.state)) return;  // finished once only
    if (running_id_ == job->id()) running_id_.clear();
    job->record_.state = state;
    job->record_.finished_at = now();
    job->record_.result = std::move(result);
    job->record_.message = message;
    snapshot = job->record_;
  }
  journalTrace(job);  // the rest of the trace, before the record that says the job ended
  journalRecord(snapshot);
  log_.info("job_finished", "job", job->id(), "state", jobStateName(state), "message", message);
  emit(Json{{"event", "state"},
            {"job", job->id()},
            {"state", jobStateName(state)},
            {"message", message},
            {"result", snapshot.result}});
  std::vector<std::function<void()>> done;
  {
    std::lock_guard lock(mutex_);
    auto it = waiters_.find(job->id());
    if (it != waiters_.end()) {
      done = std::move(it->second);
      waiters_.erase(it);
    }
  }
  for (auto& d : done) d();
}

void JobStore::journalTrace(const std::shared_ptr<Job>& job) {
  if (!journal_) return;
  std::size_t from = 0, to = 0;
  {
    std::lock_guard lock(job->mutex_);
    from = job->trace_journaled_;
    to = job->trace_.size();
    job->trace_journaled_ = to;
  }
  if (to == from) return;
  // Formatted on the journal thread: the samples [from, to) never change once appended.
  journal_->appendTrace(job->id(), Json{{"v", 2}, {"job", job->id()}}.dump(), [job, from, to] {
    std::string out;
    for (const auto& s : job->traceSlice(from, to - from)) {
      out += compliance::traceSampleToJson(s).dump();
      out += '\n';
    }
    return out;
  });
}

void JobStore::interruptQueued(const std::string& why) {
  std::deque<std::shared_ptr<Job>> queued;
  {
    std::lock_guard lock(mutex_);
    queued.swap(queue_);
    closed_ = true;
  }
  for (auto& job : queued) finish(job, JobState::Interrupted, nullptr, why);
}

std::uint64_t JobStore::addListener(JobListener listener) {
  std::lock_guard lock(mutex_);
  listeners_[next_listener_] = std::move(listener);
  return next_listener_++;
}

void JobStore::removeListener(std::uint64_t id) {
  std::lock_guard lock(mutex_);
  listeners_.erase(id);
}

void JobStore::emit(const Json& event) {
  std::lock_guard emit_lock(emit_mutex_);
  emitHoldingEmitLock(event);
}

void JobStore::emitHoldingEmitLock(const Json& event) {
  std::vector<JobListener> copy;
  {
    std::lock_guard lock(mutex_);
    copy.reserve(listeners_.size());
    for (auto& [id, l] : listeners_) copy.push_back(l);
  }
  for (auto& l : copy) l(event);
}

void JobStore::whenDone(const std::shared_ptr<Job>& job, std::function<void()> done) {
  {
    std::lock_guard lock(mutex_);
    // Checked under the store lock, which finish() takes before calling waiters: no lost wake-up.
    if (!isTerminal(job->state())) {
      waiters_[job->id()].push_back(std::move(done));
      return;
    }
  }
  done();
}

void JobStore::ensureTrace(const std::shared_ptr<Job>& job) {
  if (job->traceLoaded() || !journal_) return;
  std::vector<compliance::TraceSample> samples;
  std::ifstream in(journal_->tracePath(job->id()));
  std::string line;
  bool header = true;
  while (std::getline(in, line)) {
    if (header) {
      header = false;
      continue;
    }
    auto parsed = protocol::parseJson(line);
    try {
      if (parsed.value) samples.push_back(compliance::traceSampleFromJson(*parsed.value));
    } catch (const std::exception& e) {
      log_.warn("trace_line_skipped", "job", job->id(), "why", e.what());
    }
  }
  job->setLoadedTrace(std::move(samples), true);
}

void JobStore::flushJournal() {
  if (journal_) journal_->flush();
}

}  // namespace twinsert::server
