#include "twinsert/server/control_loop.hpp"

#include "twinsert/ur/realtime.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <utility>

namespace twinsert::server {

using Clock = std::chrono::steady_clock;

ControlLoop::ControlLoop(Backend& backend, JobStore& jobs, Logger& log, bool realtime, double job_watchdog_s)
    : backend_(backend),
      jobs_(jobs),
      log_(log),
      realtime_(realtime),
      period_(backend.cell().controlPeriod()),
      job_watchdog_s_(job_watchdog_s) {
  if (!(job_watchdog_s > 0.0) || !std::isfinite(job_watchdog_s))
    throw std::invalid_argument("the job watchdog must be a positive number of seconds");
  publish(0.0);
}

ControlLoop::~ControlLoop() { stop("server stopping"); }

void ControlLoop::start() {
  if (thread_.joinable()) return;
  thread_ = std::thread([this] { run(); });
}

void ControlLoop::stop(const std::string& why) {
  {
    std::lock_guard lock(stop_mutex_);
    if (!stop_requested_) stop_reason_ = why;
  }
  {
    // Under the tasks lock so that runOnLoop either queues before the loop's last drain or refuses.
    std::lock_guard lock(tasks_mutex_);
    stop_requested_ = true;
  }
  if (thread_.joinable()) thread_.join();
}

CellSnapshot ControlLoop::snapshot() const {
  std::shared_ptr<const CellSnapshot> latest;
  {
    std::lock_guard lock(snapshot_mutex_);
    latest = snapshot_;
  }
  return *latest;
}

void ControlLoop::runOnLoop(std::function<Json(Backend&)> task, TaskDone done) {
  {
    std::lock_guard lock(tasks_mutex_);
    if (!stop_requested_) {
      tasks_.emplace_back(std::move(task), std::move(done));
      return;
    }
  }
  done(nullptr, std::make_exception_ptr(
                    protocol::ProtocolError(protocol::ErrorCode::BackendFault, "the control loop is shutting down")));
}

void ControlLoop::publish(double work_s) {
  core::Cell& cell = backend_.cell();
  if (backend_.hasGroundTruth()) backend_.truePartPoses(parts_scratch_);
  auto next = std::make_shared<CellSnapshot>();
  next->cycle = cycle_;
  next->arms.resize(cell.armNames().size());
  for (std::size_t i = 0; i < next->arms.size(); ++i) next->arms[i] = cell.read(static_cast<int>(i));
  next->time_s = next->arms.empty() ? 0.0 : next->arms[0].time_s;
  next->has_ground_truth = backend_.hasGroundTruth();
  next->parts = parts_scratch_;
  next->missed_cycles = missed_;
  next->extra = backend_.extraState();
  max_work_s_ = std::max(max_work_s_, work_s);
  next->max_cycle_work_s = max_work_s_;
  std::shared_ptr<const CellSnapshot> previous;  // freed after the lock, not under it
  std::lock_guard lock(snapshot_mutex_);
  previous = std::exchange(snapshot_, std::move(next));
}

bool ControlLoop::cellAtRest() {
  core::Cell& cell = backend_.cell();
  for (int a = 0; a < static_cast<int>(cell.armNames().size()); ++a) {
    const core::ArmState st = cell.read(a);
    if (st.qd.cwiseAbs().maxCoeff() > 1e-9 || st.gripper_status == core::GripperStatus::Moving) return false;
  }
  return true;
}

void ControlLoop::run() {
  if (realtime_priority_ > 0) {
    if (const std::string why = ur::setThreadRealtimePriority(realtime_priority_); !why.empty())
      log_.warn("control_loop_priority", "priority", realtime_priority_, "error", why);
  }
  log_.info("control_loop_started", "period_s", period_, "realtime", realtime_ ? "true" : "false");
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(period_));
  auto deadline = Clock::now() + period;
  for (;;) {
    const auto cycle_start = Clock::now();
    const bool stopping = stop_requested_;

    // Tasks (scene.reset, ...) run between cycles, on this thread, so the backend has one user.
    std::vector<std::pair<std::function<Json(Backend&)>, TaskDone>> tasks;
    {
      std::lock_guard lock(tasks_mutex_);
      tasks.swap(tasks_);
    }
    if (!tasks.empty()) {
      std::vector<std::pair<Json, std::exception_ptr>> outcomes;
      for (auto& [task, done] : tasks) {
        Json result;
        std::exception_ptr error;
        try {
          result = task(backend_);
        } catch (...) {
          error = std::current_exception();
        }
        outcomes.emplace_back(std::move(result), error);
      }
      // Publish before answering: a client that reads cell.state right after scene.reset must see
      // the new scene, not the snapshot of the old one.
      publish(0.0);
      for (std::size_t i = 0; i < tasks.size(); ++i) tasks[i].second(std::move(outcomes[i].first), outcomes[i].second);
    }

    if (!active_ && !stopping) {
      if (auto job = jobs_.takeNext()) {
        job_t0_ = backend_.cell().read(0).time_s;
        abort_.reset();
        checked_step_ = -1;
        startJob(std::move(job));
      }
    }
    if (active_) stepJob(stopping);
    // Not paced, an idle cell at rest is not advanced: a job then starts from the same state
    // however long planning (wall time) kept the loop idle, so results are reproducible.
    if (active_ || realtime_ || backend_.pacedByCell() || !cellAtRest()) backend_.cell().waitForNextCycle();
    ++cycle_;
    const auto work_end = Clock::now();
    publish(std::chrono::duration<double>(work_end - cycle_start).count());

    if (stopping && !active_) break;

    if (backend_.pacedByCell()) {
      deadline = Clock::now() + period;  // waitForNextCycle() followed the controller's clock
    } else if (realtime_ || !active_) {
      const auto now = Clock::now();
      if (now > deadline) {
        // This cycle ended after its deadline: the robot would have missed a setpoint. Count it
        // and restart the schedule from now rather than bursting to catch up.
        if (realtime_) ++missed_;
        deadline = now + period;
      } else {
        std::this_thread::sleep_until(deadline);
        deadline += period;
      }
    } else {
      deadline = Clock::now() + period;
    }
  }
  std::vector<std::pair<std::function<Json(Backend&)>, TaskDone>> left;
  {
    std::lock_guard lock(tasks_mutex_);
    left.swap(tasks_);
  }
  for (auto& [task, done] : left)
    done(nullptr, std::make_exception_ptr(
                      protocol::ProtocolError(protocol::ErrorCode::BackendFault, "the control loop stopped")));
  log_.info("control_loop_stopped", "cycles", cycle_, "missed_cycles", missed_);
}

namespace {
Json executionToJson(const planning::ExecutionResult& r, const planning::Plan& plan) {
  Json steps = Json::array();
  for (const auto& s : r.steps)
    steps.push_back({{"index", s.index},
                     {"kind", s.kind},
                     {"arm", s.arm},
                     {"stage", s.stage},
                     {"label", s.label},
                     {"started_s", s.started_s},
                     {"duration_s", s.duration_s}});
  Json stages = Json::array();
  for (const auto& s : r.steps) {
    if (stages.empty() || stages.back()["name"] != s.stage) stages.push_back({{"name", s.stage}, {"duration_s", 0.0}});
    stages.back()["duration_s"] = stages.back()["duration_s"].get<double>() + s.duration_s;
  }
  // The failed step is not among the executed ones (it never finished): its kind from the plan.
  Json failed_kind = nullptr;
  if (r.failed_step >= 0 && r.failed_step < static_cast<int>(plan.steps.size()))
    failed_kind = planning::stepKindName(plan.steps[static_cast<std::size_t>(r.failed_step)].kind);
  return Json{{"success", r.success},
              {"reached_insertion", r.reached_insertion},
              {"duration_s", r.duration_s},
              {"failed_step", r.failed_step},
              {"failed_step_kind", failed_kind},
              {"message", r.failure_reason},
              {"stages", stages},
              {"steps", steps}};
}

Json matingErrorToJson(const MatingError& e, const char* axial_key) {
  return Json{{"lateral_m", e.lateral_m}, {axial_key, e.axial_m}, {"angle_rad", e.angle_rad}};
}
}  // namespace

void ControlLoop::startJob(std::shared_ptr<Job> job) {
  if (job->plan()) {
    try {
      executor_ = std::make_unique<planning::PlanExecutor>(*job->plan(), backend_.cell());
    } catch (const std::exception& e) {
      jobs_.finish(job, JobState::Failed, Json{{"success", false}, {"reason", "invalid_plan"}}, e.what());
      return;
    }
    active_ = std::move(job);
    executor_step_ = -1;
    execution_result_ = nullptr;
    zeroing_cycles_ = 0;
    job_missed_start_ = missed_;
    job_cycle_start_ = cycle_;
    trace_copied_ = 0;
    return;
  }
  const InsertSpec& spec = *job->spec();
  if (auto why = insertionStartError(spec)) {
    jobs_.finish(job, JobState::Failed, Json{{"success", false}, {"reason", "not_at_pre_assembly"}, {"message", *why}},
                 "the insertion did not start: " + *why);
    return;
  }
  const core::ArmDescription& arm = backend_.description().arms.at(static_cast<std::size_t>(spec.arm_index));
  const core::Pose T_tcp_sensor = arm.T_flange_tcp.inverse() * arm.T_flange_sensor;
  try {
    controller_ = std::make_unique<compliance::InsertionController>(arm.kinematics(), T_tcp_sensor, spec.parameters,
                                                                    spec.goal, period_);
  } catch (const std::exception& e) {
    jobs_.finish(job, JobState::Failed, Json{{"success", false}, {"reason", "invalid_parameters"}}, e.what());
    return;
  }
  active_ = std::move(job);
  preassembly_truth_ = backend_.trueMating(spec.assembly);
  // Enough for every phase at its timeout: no reallocation inside the loop in the common case.
  const auto& p = spec.parameters;
  const double budget_s = p.linear_timeout_s + p.spiral_timeout_s + p.impedance_timeout_s + 12.0;
  active_->reserveTrace(static_cast<std::size_t>(budget_s / period_) + 16);
  controller_->start(backend_.cell().read(spec.arm_index));
  trace_copied_ = 0;
  last_phase_ = controller_->phase();
  job_missed_start_ = missed_;
  job_cycle_start_ = cycle_;
  jobs_.setPhase(active_, compliance::phaseName(last_phase_));
}

std::optional<std::string> ControlLoop::insertionStartError(const InsertSpec& spec) const {
  // Only an insertion of an assembly's part has a part to hold; a bare goal (the fingertips as
  // the peg) does not.
  if (spec.assembly.empty()) return std::nullopt;
  const core::ArmState state = backend_.cell().read(spec.arm_index);
  if (state.gripper_status != core::GripperStatus::StoppedOnObjectClosing)
    return "the " + spec.arm + " gripper holds no part (its status is not 'holding')";
  return backend_.insertionStartError(spec.assembly);
}

void ControlLoop::startInsertion(const core::ArmState& state) {
  const InsertSpec& spec = *active_->spec();
  const core::ArmDescription& arm = backend_.description().arms.at(static_cast<std::size_t>(spec.arm_index));
  controller_ = std::make_unique<compliance::InsertionController>(
      arm.kinematics(), arm.T_flange_tcp.inverse() * arm.T_flange_sensor, spec.parameters, spec.goal, period_);
  const auto& p = spec.parameters;
  active_->reserveTrace(
      static_cast<std::size_t>((p.linear_timeout_s + p.spiral_timeout_s + p.impedance_timeout_s + 12.0) / period_) +
      16);
  controller_->start(state);
  // Where the plan's execution really left the mating part: what the insertion has to absorb.
  preassembly_truth_ = backend_.trueMating(spec.assembly);
  last_phase_ = controller_->phase();
  jobs_.setPhase(active_, std::string("insertion: ") + compliance::phaseName(last_phase_));
}

bool ControlLoop::abortRequested() {
  if (abort_) return true;
  if (backend_.cell().read(0).time_s - job_t0_ > job_watchdog_s_) {
    abort_ = Abort{"watchdog_timeout", watchdogMessage()};
    log_.error("job_watchdog", "job", active_->id(), "limit_s", job_watchdog_s_);
  } else if (auto fault = backend_.jobFault()) {
    abort_ = Abort{fault->reason, fault->message + ": arms stopped"};
    log_.error("job_backend_abort", "job", active_->id(), "reason", fault->reason, "message", fault->message);
  }
  return abort_.has_value();
}

std::string ControlLoop::withBackendReasons(std::string message) const {
  if (backend_.connections().is_null()) return message;
  std::string reasons;
  for (int i = 0; i < static_cast<int>(backend_.description().arms.size()); ++i) {
    const Backend::StartupProgress p = backend_.startupProgress(i);
    if (!p.ready && !p.reason.empty())
      reasons += (reasons.empty() ? "" : "; ") + backend_.description().arms[static_cast<std::size_t>(i)].name +
                 " arm: " + p.reason;
  }
  return reasons.empty() ? message : message + " (" + reasons + ")";
}

std::string ControlLoop::watchdogMessage() const {
  char text[160];
  std::snprintf(text, sizeof text, "the job ran past the watchdog (%.0f s of controller time): arm stopped",
                job_watchdog_s_);
  return text;
}

void ControlLoop::stepPlan(bool stopping) {
  core::Cell& cell = backend_.cell();
  if (stopping || active_->cancel_requested || abortRequested()) executor_->requestStop();
  // Each motion is checked before its first command is sent: the executor starts the step it
  // points at on this step() call.
  if (!abort_ && !stopping && !active_->cancel_requested && !executor_->finished() &&
      executor_->currentStep() != checked_step_) {
    const int index = executor_->currentStep();
    const auto& next = executor_->plan().steps.at(static_cast<std::size_t>(index));
    const Backend::MotionVerdict v = backend_.checkMotion(index, next);
    if (v.pending) return;  // the arms hold their targets while the check goes on
    checked_step_ = index;
    if (v.refusal) {
      abort_ = Abort{"motion_refused", "step " + std::to_string(index) + " (" + next.label + "): " + *v.refusal};
      log_.error("job_motion_refused", "job", active_->id(), "step", index, "why", *v.refusal);
      executor_->requestStop();
    }
  }
  executor_->step(cell);
  if (executor_->currentStep() != executor_step_ && !executor_->finished()) {
    executor_step_ = executor_->currentStep();
    const auto& st = executor_->plan().steps[static_cast<std::size_t>(executor_step_)];
    jobs_.setPhase(active_, st.stage + ": " + st.label);
  }
  if (!executor_->finished()) return;
  const planning::ExecutionResult& r = executor_->result();
  Json exec = executionToJson(r, executor_->plan());
  const bool assemble = active_->record().kind == "assemble";
  if (r.success && assemble && r.reached_insertion && active_->spec()) {
    // Zero the wrist sensor with the part held and still, then hand over to the compliant phase.
    execution_result_ = std::move(exec);
    executor_.reset();
    core::ArmCommand zero;
    zero.zero_wrist_sensor = true;
    (void)cell.write(active_->spec()->arm_index, zero);
    zeroing_cycles_ = 2;
    return;
  }
  JobState state = r.success ? JobState::Succeeded : JobState::Failed;
  std::string message = r.success ? "plan executed" : withBackendReasons(r.failure_reason);
  if (r.stopped) {
    if (abort_) {
      state = JobState::Failed;
      message = abort_->message;
    } else if (stopping) {
      state = JobState::Interrupted;
      std::lock_guard lock(stop_mutex_);
      message = "stopped safely: " + stop_reason_;
    } else {
      state = JobState::Cancelled;
      message = "cancelled by request; arms stopped";
    }
  }
  Json result{{"success", r.success},
              {"reason", r.success   ? std::string("none")
                         : abort_    ? abort_->reason
                         : r.stopped ? std::string("stop_requested")
                                     : std::string("execution_failed")},
              {"execution", std::move(exec)},
              {"cycles", cycle_ + 1 - job_cycle_start_},
              {"missed_cycles", missed_ - job_missed_start_}};
  jobs_.finish(active_, state, std::move(result), message);
  active_.reset();
  executor_.reset();
}

void ControlLoop::stepJob(bool stopping) {
  if (executor_) return stepPlan(stopping);
  if (!controller_) {
    // assemble: waiting for the sensor zeroing to take effect.
    if (stopping || active_->cancel_requested) {
      jobs_.finish(active_, stopping ? JobState::Interrupted : JobState::Cancelled,
                   Json{{"success", false}, {"reason", "stop_requested"}, {"execution", execution_result_}},
                   "stopped before the insertion");
      active_.reset();
      return;
    }
    if (--zeroing_cycles_ > 0) return;
    startInsertion(backend_.cell().read(active_->spec()->arm_index));
  }
  const int arm = active_->spec()->arm_index;
  core::Cell& cell = backend_.cell();
  if (stopping || active_->cancel_requested || abortRequested()) controller_->requestStop();
  const core::ArmCommand cmd = controller_->step(cell.read(arm));
  const core::WriteResult written = cell.write(arm, cmd);
  const auto& trace = controller_->trace();
  for (; trace_copied_ < trace.size(); ++trace_copied_) active_->appendTrace(trace[trace_copied_]);
  const auto now = Clock::now();
  if (now >= trace_chunk_due_) {
    // A running job's trace reaches the journal at least once a second: kill -9 loses at most that.
    jobs_.journalTrace(active_);
    trace_chunk_due_ = now + std::chrono::seconds(1);
  }
  if (!written.ok()) {
    (void)cell.write(arm, core::ArmCommand::stop());
    Json result{{"success", false}, {"reason", "backend_fault"}, {"message", written.message}};
    jobs_.finish(active_, JobState::Failed, std::move(result),
                 withBackendReasons("backend rejected a command: " + written.message));
    log_.error("job_backend_fault", "job", active_->id(), "error", written.message);
    active_.reset();
    controller_.reset();
    return;
  }
  if (controller_->phase() != last_phase_) {
    last_phase_ = controller_->phase();
    jobs_.setPhase(active_, (execution_result_.is_null() ? std::string() : std::string("insertion: ")) +
                                compliance::phaseName(last_phase_));
  }
  if (controller_->finished()) finishJob(stopping);
}

void ControlLoop::finishJob(bool stopping) {
  const compliance::InsertionResult& r = controller_->result();
  Json result{{"success", r.success},
              {"reason", compliance::abortReasonName(r.reason)},
              {"message", r.message},
              {"total_time_s", r.total_time_s},
              {"phase_time_s",
               {{"linear", r.phase_time_s[0]}, {"spiral", r.phase_time_s[1]}, {"impedance", r.phase_time_s[2]}}},
              {"retract_time_s", r.retract_time_s},
              {"peak_force_n", r.peak_force_n},
              {"peak_torque_nm", r.peak_torque_nm},
              {"final_depth_m", r.final_depth_m},
              {"spiral_radius_at_find_m", r.spiral_radius_at_find_m},
              {"search_passes", r.search_passes},
              {"search_backoffs", r.search_backoffs},
              {"yaw_turned_rad", r.final_yaw_rad},
              {"cycles", cycle_ + 1 - job_cycle_start_},
              {"missed_cycles", missed_ - job_missed_start_}};
  // Ground truth where the backend has it: the error the insertion started from, and where it ended.
  if (preassembly_truth_) {
    result["preassembly_error"] = matingErrorToJson(preassembly_truth_->from_preassembly, "axial_m");
    preassembly_truth_.reset();
    if (auto final_truth = backend_.trueMating(active_->spec()->assembly)) {
      result["final_error"] = matingErrorToJson(final_truth->from_assembled, "depth_short_m");
      result["final_error"]["mated"] = final_truth->mated;
    }
  }
  if (!execution_result_.is_null()) {
    // assemble: the insertion's result, with the plan's execution beside it.
    Json insertion = result;
    insertion.erase("cycles");
    insertion.erase("missed_cycles");
    result["insertion"] = std::move(insertion);
    result["execution"] = std::move(execution_result_);
    execution_result_ = nullptr;
  }
  JobState state = JobState::Failed;
  std::string message = r.success ? r.message : withBackendReasons(r.message);
  if (r.success) {
    state = JobState::Succeeded;
  } else if (r.reason == compliance::AbortReason::StopRequested) {
    if (abort_) {
      result["reason"] = abort_->reason;
      if (result.contains("insertion")) result["insertion"]["reason"] = abort_->reason;
      message = abort_->message;
    } else if (stopping) {
      state = JobState::Interrupted;
      std::lock_guard lock(stop_mutex_);
      message = "stopped safely: " + stop_reason_;
    } else {
      state = JobState::Cancelled;
      message = "cancelled by request; arm stopped";
    }
  }
  jobs_.finish(active_, state, std::move(result), message);
  active_.reset();
  controller_.reset();
}

}  // namespace twinsert::server
