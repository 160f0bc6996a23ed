#include "twinsert/planning/plan_executor.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace twinsert::planning {

namespace {
std::string describe(int index, const PlanStep& s) {
  std::ostringstream o;
  o << "step " << index << " (" << stepKindName(s.kind) << ", " << s.arm << " arm, \"" << s.label << "\")";
  return o.str();
}
}  // namespace

PlanExecutor::PlanExecutor(const Plan& plan, const core::Cell& cell, const ExecutionOptions& options)
    : plan_(plan), options_(options) {
  for (size_t i = 0; i < plan_.steps.size(); ++i) {
    const int a = cell.armIndex(plan_.steps[i].arm);
    if (a < 0)
      throw std::invalid_argument("plan step " + std::to_string(i) + " names arm \"" + plan_.steps[i].arm +
                                  "\", which this cell does not have");
    arm_index_.push_back(a);
  }
}

void PlanExecutor::fail(core::Cell& cell, const std::string& why) {
  for (int a = 0; a < static_cast<int>(cell.armNames().size()); ++a) (void)cell.write(a, core::ArmCommand::stop());
  result_.success = false;
  result_.failure_reason = why;
  result_.failed_step = index_;
  finished_ = true;
}

void PlanExecutor::nextStep(double now) {
  StepRecord r;
  const PlanStep& s = plan_.steps[static_cast<size_t>(index_)];
  r.index = index_;
  r.kind = stepKindName(s.kind);
  r.arm = s.arm;
  r.stage = s.stage;
  r.label = s.label;
  r.started_s = step_t0_;
  r.duration_s = now - step_t0_;
  result_.steps.push_back(r);
  ++index_;
  step_started_ = false;
}

void PlanExecutor::step(core::Cell& cell) {
  if (finished_) return;
  const double period = cell.controlPeriod();
  const double now = cell.read(0).time_s;
  if (exec_t0_ < 0.0) exec_t0_ = now;
  auto finish = [&](bool ok) {
    result_.success = ok;
    result_.duration_s = now - exec_t0_;
    finished_ = true;
  };
  if (stop_requested_) {
    for (int a = 0; a < static_cast<int>(cell.armNames().size()); ++a) (void)cell.write(a, core::ArmCommand::stop());
    result_.stopped = true;
    result_.failure_reason = "stopped on request";
    result_.failed_step = index_;
    finish(false);
    return;
  }
  if (index_ >= static_cast<int>(plan_.steps.size())) {
    finish(true);
    return;
  }
  const PlanStep& s = plan_.steps[static_cast<size_t>(index_)];
  const int arm = arm_index_[static_cast<size_t>(index_)];
  const core::ArmState st = cell.read(arm);
  if (st.safety_mode != core::SafetyMode::Normal || st.robot_mode != core::RobotMode::Running) {
    fail(cell, describe(index_, s) + ": the " + s.arm + " arm left normal running (safety mode " +
                   std::to_string(static_cast<int>(st.safety_mode)) + ")");
    result_.duration_s = now - exec_t0_;
    return;
  }
  if (s.kind == StepKind::Insertion) {
    result_.reached_insertion = true;
    result_.insertion_step = index_;
    finish(true);
    return;
  }
  if (!step_started_) {
    step_started_ = true;
    step_t0_ = now;
    if (s.moves()) {
      const double off = (st.q - s.startQ()).cwiseAbs().maxCoeff();
      if (off > options_.start_tolerance_rad) {
        std::ostringstream o;
        o << describe(index_, s) << ": the arm is " << off << " rad from the step's first state (tolerance "
          << options_.start_tolerance_rad << ")";
        fail(cell, o.str());
        return;
      }
    } else {
      const double width = s.kind == StepKind::GripperClose ? 0.0 : s.gripper_width_m;
      const core::WriteResult w = cell.write(
          arm,
          core::ArmCommand::gripperTo(width, options_.gripper_speed_mps,
                                      s.kind == StepKind::GripperClose ? std::max(20.0, s.gripper_force_n) : 50.0));
      if (!w.ok()) fail(cell, describe(index_, s) + ": gripper command rejected: " + w.message);
      return;  // the gripper starts moving in the next cycle
    }
  }
  const double t = now - step_t0_;
  if (s.moves()) {
    const double duration = s.kind == StepKind::JointMotion ? s.trajectory.duration() : s.linear.duration();
    const core::Joint6 q_cmd = s.positionAt(t + period);
    const core::WriteResult w = cell.write(arm, core::ArmCommand::servo(q_cmd));
    if (!w.ok()) {
      fail(cell, describe(index_, s) + ": servo target rejected: " + w.message);
      return;
    }
    if (t + period >= duration) {
      const double err = (st.q - s.endQ()).cwiseAbs().maxCoeff();
      // At the last state and at rest: a servo still lagging behind would carry the arm on into
      // the next step (and a sensor zeroed then reads the motion).
      if (err <= options_.settle_tolerance_rad && st.qd.cwiseAbs().maxCoeff() <= options_.settle_speed_rad_s) {
        nextStep(now);
      } else if (t > duration + options_.settle_timeout_s) {
        std::ostringstream o;
        o << describe(index_, s) << ": the arm did not settle at the last state (" << err << " rad off after "
          << options_.settle_timeout_s << " s)";
        fail(cell, o.str());
      }
    }
    return;
  }
  // Gripper steps: wait for the fingers to stop.
  if (st.gripper_status == core::GripperStatus::Moving) {
    if (t > options_.gripper_timeout_s) fail(cell, describe(index_, s) + ": the gripper did not stop moving");
    return;
  }
  if (t < 2.0 * period) return;  // the command has not taken effect yet
  if (s.kind == StepKind::GripperClose) {
    if (!st.objectGrasped()) {
      std::ostringstream o;
      o << describe(index_, s) << ": the gripper closed to " << st.gripper_width_m * 1000.0
        << " mm without stopping on the part (expected contact at " << s.gripper_width_m * 1000.0 << " mm)";
      fail(cell, o.str());
      return;
    }
    if (std::abs(st.gripper_width_m - s.gripper_width_m) > options_.grasp_width_tolerance_m) {
      std::ostringstream o;
      o << describe(index_, s) << ": the gripper stopped at " << st.gripper_width_m * 1000.0 << " mm, expected "
        << s.gripper_width_m * 1000.0 << " mm: not the planned grasp";
      fail(cell, o.str());
      return;
    }
  }
  nextStep(now);
}

}  // namespace twinsert::planning
