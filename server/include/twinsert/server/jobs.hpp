// Jobs: the server owns them (JobStore), a job owns its request, result and trace. The control
// loop takes queued jobs one at a time and reports back through JobStore; sessions read them.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "twinsert/compliance/insertion.hpp"
#include "twinsert/planning/plan.hpp"
#include "twinsert/protocol/jsonrpc.hpp"
#include "twinsert/server/journal.hpp"
#include "twinsert/server/log.hpp"

namespace twinsert::server {

using protocol::Json;

enum class JobState { Queued, Running, Succeeded, Failed, Cancelled, Interrupted };
const char* jobStateName(JobState s);
std::optional<JobState> jobStateFromName(const std::string& name);
inline bool isTerminal(JobState s) { return s != JobState::Queued && s != JobState::Running; }

// A validated insertion request, ready for the control loop.
struct InsertSpec {
  int arm_index = 0;
  std::string arm;
  std::string assembly;  // empty: goal given in the request
  compliance::InsertionParameters parameters;
  compliance::InsertionGoal goal;
};

// What job.status answers and the journal stores (the trace lives beside it).
struct JobRecord {
  std::string id;
  std::string kind = "insert";
  JobState state = JobState::Queued;
  double created_at = 0.0, started_at = 0.0, finished_at = 0.0;  // unix seconds; 0 = not yet
  Json request = Json::object();
  Json result = nullptr;  // set when finished
  std::string message;    // why it failed, was cancelled or interrupted
  std::string phase;      // current controller phase while running
  std::uint64_t trace_samples = 0;

  Json toJson() const;
  // Throws std::runtime_error naming the field of a malformed or out-of-range record (an id that
  // is not job-N with N below 10^15, an unknown kind or state, a negative or non-finite time, a
  // trace_samples that is not a count).
  static JobRecord fromJson(const Json& j);
};

class Job {
 public:
  Job(JobRecord record, std::optional<InsertSpec> spec, std::shared_ptr<const planning::Plan> plan = nullptr)
      : record_(std::move(record)), spec_(std::move(spec)), plan_(std::move(plan)) {}

  const std::string& id() const { return record_.id; }  // immutable after construction
  JobRecord record() const {
    std::lock_guard lock(mutex_);
    return record_;
  }
  JobState state() const {
    std::lock_guard lock(mutex_);
    return record_.state;
  }
  const std::optional<InsertSpec>& spec() const { return spec_; }  // immutable; absent for restored jobs
  // execute / assemble jobs: the plan to run (immutable; absent for insert and restored jobs).
  const std::shared_ptr<const planning::Plan>& plan() const { return plan_; }

  std::atomic<bool> cancel_requested{false};

  // Trace access (the control loop appends; readers page).
  void appendTrace(const compliance::TraceSample& s) {
    std::lock_guard lock(mutex_);
    trace_.push_back(s);
    record_.trace_samples = trace_.size();
  }
  void reserveTrace(std::size_t n) {
    std::lock_guard lock(mutex_);
    trace_.reserve(n);
  }
  std::size_t traceSize() const {
    std::lock_guard lock(mutex_);
    return trace_.size();
  }
  std::vector<compliance::TraceSample> traceSlice(std::size_t offset, std::size_t limit) const;
  // Restored jobs: the trace is read from the journal's trace file on first use.
  void setLoadedTrace(std::vector<compliance::TraceSample> trace, bool loaded_from_disk);
  bool traceLoaded() const {
    std::lock_guard lock(mutex_);
    return trace_loaded_;
  }

 private:
  friend class JobStore;
  mutable std::mutex mutex_;
  JobRecord record_;
  std::optional<InsertSpec> spec_;
  std::shared_ptr<const planning::Plan> plan_;
  std::vector<compliance::TraceSample> trace_;
  bool trace_loaded_ = true;         // false for restored jobs until read from disk
  std::size_t trace_journaled_ = 0;  // samples handed to the journal so far
};

// Event sent to listeners: {"event": "state"|"phase", "job": id, "state": ..., ...}.
using JobListener = std::function<void(const Json& event)>;

class JobStore {
 public:
  // With a journal directory, earlier jobs are restored from it: queued or running ones become
  // interrupted. Throws std::runtime_error when the directory cannot be used.
  JobStore(Logger& log, std::optional<std::string> journal_dir, std::size_t max_queue);
  ~JobStore();

  // Throws ProtocolError(Busy) when the queue is full.
  std::shared_ptr<Job> submit(Json request, InsertSpec spec);
  // execute (no insertion) or assemble (insertion after the plan, with `insertion`) jobs.
  std::shared_ptr<Job> submitPlan(Json request, const std::string& kind, std::shared_ptr<const planning::Plan> plan,
                                  std::optional<InsertSpec> insertion);
  std::shared_ptr<Job> find(const std::string& id) const;
  std::vector<std::shared_ptr<Job>> all() const;  // creation order
  std::size_t queued() const;

  // A queued job is cancelled at once; a running one is flagged for the control loop (which stops
  // it within a cycle). Returns the state after the call.
  JobState cancel(const std::shared_ptr<Job>& job);

  // Control loop side.
  std::shared_ptr<Job> takeNext();  // marks it running; nullptr when none queued
  // The job takeNext() started and finish() has not yet ended; empty when none. It changes in the
  // same critical section as that job's state, so it agrees with job.status.
  std::string runningJobId() const;
  void setPhase(const std::shared_ptr<Job>& job, const std::string& phase);
  void finish(const std::shared_ptr<Job>& job, JobState state, Json result, const std::string& message);
  // Shutdown: every queued job becomes interrupted, and later submissions fail (BackendFault).
  void interruptQueued(const std::string& why);
  // Hands the samples appended since the last call to the journal (appended to the job's trace
  // file on the journal thread). The control loop calls it at least once a second while a job
  // runs, and finish() once more, so a crash loses at most the last second of a trace.
  void journalTrace(const std::shared_ptr<Job>& job);

  std::uint64_t addListener(JobListener listener);
  void removeListener(std::uint64_t id);
  // Calls `done` once the job is terminal (at once if it already is).
  void whenDone(const std::shared_ptr<Job>& job, std::function<void()> done);

  // Restored jobs' trace from disk (no-op for live ones).
  void ensureTrace(const std::shared_ptr<Job>& job);

  // Blocks until everything handed to the journal is on disk.
  void flushJournal();
  bool journaling() const { return journal_ != nullptr; }

 private:
  std::shared_ptr<Job> enqueue(Json request, const std::string& kind, std::optional<InsertSpec> spec,
                               std::shared_ptr<const planning::Plan> plan);
  void emit(const Json& event);
  void emitHoldingEmitLock(const Json& event);
  // Serialises event delivery, so a job's events reach listeners in the order they happened even
  // when the request thread (queued) and the control loop (running) emit them.
  std::mutex emit_mutex_;
  void journalRecord(const JobRecord& r);
  static double now();

  Logger& log_;
  std::unique_ptr<Journal> journal_;
  std::size_t max_queue_;
  mutable std::mutex mutex_;
  std::map<std::string, std::shared_ptr<Job>> jobs_;
  std::vector<std::shared_ptr<Job>> order_;
  std::deque<std::shared_ptr<Job>> queue_;
  std::string running_id_;  // see runningJobId()
  std::uint64_t next_id_ = 1;
  bool closed_ = false;  // after interruptQueued: the server is stopping
  std::map<std::uint64_t, JobListener> listeners_;
  std::uint64_t next_listener_ = 1;
  std::map<std::string, std::vector<std::function<void()>>> waiters_;
};

}  // namespace twinsert::server
