// The control-loop thread: the only thread that touches the backend. Each cycle it runs the
// active job's controller (read → step → write), advances the backend one period, and publishes a
// snapshot of the cell under a short lock so that queries never wait behind a job.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "twinsert/planning/plan_executor.hpp"
#include "twinsert/server/backend.hpp"
#include "twinsert/server/jobs.hpp"
#include "twinsert/server/log.hpp"

namespace twinsert::server {

struct CellSnapshot {
  std::uint64_t cycle = 0;
  double time_s = 0.0;  // backend clock
  std::vector<core::ArmState> arms;
  std::vector<PartPose> parts;  // twin only
  bool has_ground_truth = false;
  std::uint64_t missed_cycles = 0;  // since the server started (paced mode only)
  double max_cycle_work_s = 0.0;    // longest compute time of one cycle
  Json extra;                       // Backend::extraState() (mirror mode's divergence), null for most backends
};

class ControlLoop {
 public:
  // realtime: pace every cycle to the wall clock; otherwise a running job goes as fast as the
  // backend allows and an idle loop still ticks at the control period, advancing the backend only
  // until every arm and gripper is at rest (so results do not depend on idle wall time). job_watchdog_s: a job
  // still running after this much backend time (the controller's clock, simulated on the twin)
  // is stopped like a cancel and fails with reason watchdog_timeout, so every job ends and no
  // trace grows without bound whatever a phase does.
  ControlLoop(Backend& backend, JobStore& jobs, Logger& log, bool realtime, double job_watchdog_s = 900.0);
  ~ControlLoop();

  // SCHED_FIFO priority (1-99) the loop's thread takes when it starts; 0 (default) leaves it
  // normal. Call before start().
  void setRealtimePriority(int priority) { realtime_priority_ = priority; }
  void start();
  // Stops a running job safely (its arm is commanded to stop in the next cycle, the job ends
  // interrupted with `why`), then ends the thread. Idempotent.
  void stop(const std::string& why);

  CellSnapshot snapshot() const;
  double controlPeriod() const { return period_; }
  bool realtime() const { return realtime_; }

  // Runs `task` on the loop thread between cycles, then calls `done` there with its result or the
  // exception it threw (done must be quick: post elsewhere).
  using TaskDone = std::function<void(Json result, std::exception_ptr error)>;
  void runOnLoop(std::function<Json(Backend&)> task, TaskDone done);
  // Whether a job is running (for scene.reset's Busy check, evaluated on the loop thread).
  bool jobActive() const { return active_ != nullptr; }

 private:
  void run();
  void startJob(std::shared_ptr<Job> job);
  void stepJob(bool stopping);
  void finishJob(bool stopping);
  // execute / assemble jobs: the plan's steps, then (assemble) the insertion.
  void stepPlan(bool stopping);
  void startInsertion(const core::ArmState& state);
  // Why an `insert` job cannot start where the arm is (nullopt: it can).
  std::optional<std::string> insertionStartError(const InsertSpec& spec) const;
  void publish(double work_s);
  // Every arm still and no gripper moving (an idle loop that is not paced stops advancing then).
  bool cellAtRest();
  // True once the active job must stop from outside: the watchdog, or the backend's own reason
  // (Backend::jobFault). Sets abort_.
  bool abortRequested();
  std::string watchdogMessage() const;
  // A failed job's message with the reasons the backend gives for arms that are not ready (the
  // physical cell: "right arm: RTDE not connected ..."), so that the job names the fault.
  std::string withBackendReasons(std::string message) const;

  Backend& backend_;
  JobStore& jobs_;
  Logger& log_;
  bool realtime_;
  double period_;
  double job_watchdog_s_;

  std::thread thread_;
  std::atomic<bool> stop_requested_{false};
  std::string stop_reason_;
  std::mutex stop_mutex_;

  // Loop-thread state.
  std::shared_ptr<Job> active_;
  std::unique_ptr<compliance::InsertionController> controller_;
  std::unique_ptr<planning::PlanExecutor> executor_;
  int executor_step_ = -1;
  Json execution_result_;   // the plan part of an assemble job's result
  int zeroing_cycles_ = 0;  // assemble: cycles left before the insertion starts (sensor zeroing)
  // Ground truth at the start of the active job's insertion (twin; nullopt elsewhere).
  std::optional<MatingTruth> preassembly_truth_;
  std::size_t trace_copied_ = 0;
  std::chrono::steady_clock::time_point trace_chunk_due_{};  // next journalTrace of the active job
  compliance::Phase last_phase_ = compliance::Phase::Idle;
  std::uint64_t job_missed_start_ = 0, job_cycle_start_ = 0;
  double job_t0_ = 0.0;  // backend time when the active job started
  // Why the active job is being stopped from outside the job: the watchdog ("watchdog_timeout"),
  // a backend fault such as mirror divergence, or a planned motion the backend refused.
  struct Abort {
    std::string reason;   // result.reason
    std::string message;  // the job's message
  };
  std::optional<Abort> abort_;
  int checked_step_ = -1;  // the last plan step checked with Backend::checkMotion
  int realtime_priority_ = 0;
  std::uint64_t cycle_ = 0, missed_ = 0;
  double max_work_s_ = 0.0;
  std::vector<PartPose> parts_scratch_;

  // Built whole each cycle, then swapped in: the lock guards a pointer swap, so a reader that is
  // preempted while holding it (a busy machine, many state subscribers) delays the loop by no
  // more than that, and never by a copy.
  mutable std::mutex snapshot_mutex_;
  std::shared_ptr<const CellSnapshot> snapshot_;

  std::mutex tasks_mutex_;
  std::vector<std::pair<std::function<Json(Backend&)>, TaskDone>> tasks_;
};

}  // namespace twinsert::server
