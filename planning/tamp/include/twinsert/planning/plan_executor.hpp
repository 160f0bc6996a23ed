// Runs a plan's motion and gripper steps on any backend through the Cell interface, one control
// cycle at a time (the caller owns the loop and calls waitForNextCycle()), so the server's control
// loop, tests and tools drive it alike. It sees only what a real robot gives: joint states and the
// gripper's object detection. Insertion steps are not run here: execution pauses before one and
// reports it, and the caller hands over to the compliant controller.
#pragma once

#include <string>
#include <vector>

#include "twinsert/core/cell_interface.hpp"
#include "twinsert/planning/plan.hpp"

namespace twinsert::planning {

struct ExecutionOptions {
  double start_tolerance_rad = 0.02;    // a motion step starts only this close to its first state
  double settle_tolerance_rad = 0.002;  // ... and ends when the arm is this close to its last one
  double settle_speed_rad_s = 0.005;    // ... and every joint slower than this
  double settle_timeout_s = 2.0;        // after the trajectory's end
  double gripper_timeout_s = 3.0;
  double gripper_speed_mps = 0.1;
  // A closing gripper must stop on the part within this of the planned contact width.
  double grasp_width_tolerance_m = 0.006;
};

struct StepRecord {
  int index = 0;
  std::string kind, arm, stage, label;
  double started_s = 0.0;   // backend time
  double duration_s = 0.0;  // measured
};

struct ExecutionResult {
  bool success = false;
  bool stopped = false;            // requestStop() ended it
  bool reached_insertion = false;  // paused before an Insertion step (success is true then)
  int insertion_step = -1;
  std::string failure_reason;  // names the step, its label and what went wrong
  int failed_step = -1;
  std::vector<StepRecord> steps;
  double duration_s = 0.0;
};

class PlanExecutor {
 public:
  // Throws std::invalid_argument when a step names an arm the cell lacks.
  PlanExecutor(const Plan& plan, const core::Cell& cell, const ExecutionOptions& options = {});

  // One control cycle: reads the arms' states and writes this cycle's commands.
  void step(core::Cell& cell);
  // Honoured at the next step(): both arms are stopped and execution ends.
  void requestStop() { stop_requested_ = true; }
  bool finished() const { return finished_; }
  const ExecutionResult& result() const { return result_; }
  int currentStep() const { return index_; }
  const Plan& plan() const { return plan_; }

 private:
  void fail(core::Cell& cell, const std::string& why);
  void nextStep(double now);

  Plan plan_;
  ExecutionOptions options_;
  std::vector<int> arm_index_;  // per step
  int index_ = 0;
  bool step_started_ = false;
  double step_t0_ = 0.0;
  double exec_t0_ = -1.0;
  bool finished_ = false;
  bool stop_requested_ = false;
  ExecutionResult result_;
};

}  // namespace twinsert::planning
