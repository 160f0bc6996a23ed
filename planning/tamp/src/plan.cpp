#include "twinsert/planning/plan.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>

namespace twinsert::planning {

using core::Joint6;
using nlohmann::json;

const char* stepKindName(StepKind kind) {
  switch (kind) {
    case StepKind::JointMotion:
      return "joint_motion";
    case StepKind::LinearMove:
      return "linear_move";
    case StepKind::GripperClose:
      return "gripper_close";
    case StepKind::GripperOpen:
      return "gripper_open";
    case StepKind::Insertion:
      return "insertion";
  }
  return "unknown";
}

StepKind stepKindFromName(const std::string& name) {
  for (StepKind k : {StepKind::JointMotion, StepKind::LinearMove, StepKind::GripperClose, StepKind::GripperOpen,
                     StepKind::Insertion}) {
    if (name == stepKindName(k)) return k;
  }
  throw std::invalid_argument("unknown step kind \"" + name +
                              "\" (expected joint_motion, linear_move, gripper_close, gripper_open or insertion)");
}

Joint6 TimedPath::position(double time) const {
  if (q.empty()) throw std::out_of_range("TimedPath::position on an empty path");
  if (time <= 0.0 || q.size() == 1) return q.front();
  if (time >= t.back()) return q.back();
  const auto it = std::upper_bound(t.begin(), t.end(), time);
  const size_t i = static_cast<size_t>(it - t.begin());  // t[i-1] <= time < t[i]
  const double s = (time - t[i - 1]) / (t[i] - t[i - 1]);
  return q[i - 1] + s * (q[i] - q[i - 1]);
}

TimedPath timeLinearPath(const std::vector<Joint6>& path, const core::ArmKinematics& kinematics,
                         const ArmJointLimits& limits, double max_speed_mps, double max_accel_mps2) {
  if (path.empty()) throw std::invalid_argument("timeLinearPath: empty path");
  if (!(max_speed_mps > 0.0) || !(max_accel_mps2 > 0.0))
    throw std::invalid_argument("timeLinearPath: speed and acceleration must be > 0");
  // Arc length of the TCP (plus a rotation term so a pure reorientation still takes time).
  std::vector<double> s(path.size(), 0.0);
  for (size_t i = 1; i < path.size(); ++i) {
    const core::Pose A = kinematics.tcpInWorld(path[i - 1]);
    const core::Pose B = kinematics.tcpInWorld(path[i]);
    const double angle = Eigen::AngleAxisd(A.linear().transpose() * B.linear()).angle();
    s[i] = s[i - 1] + std::max((B.translation() - A.translation()).norm(), 0.05 * angle);
  }
  const double L = s.back();
  TimedPath out;
  out.q = path;
  out.t.assign(path.size(), 0.0);
  if (L <= 0.0) {
    out.q = {path.front()};
    out.t = {0.0};
    return out;
  }
  // Trapezoid in arc length; then slowed down as a whole until no joint beats its speed limit.
  for (double scale = 1.0;; scale *= 0.8) {
    const double v = max_speed_mps * scale, a = max_accel_mps2 * scale * scale;
    const double d_acc = 0.5 * v * v / a;
    double v_peak = v, t_acc = v / a;
    if (2.0 * d_acc > L) {
      v_peak = std::sqrt(a * L);
      t_acc = v_peak / a;
    }
    const double d_ramp = 0.5 * a * t_acc * t_acc;
    const double t_cruise = (L - 2.0 * d_ramp) / v_peak;
    auto timeAt = [&](double x) {
      if (x <= d_ramp) return std::sqrt(2.0 * x / a);
      if (x <= L - d_ramp) return t_acc + (x - d_ramp) / v_peak;
      const double rest = std::max(0.0, L - x);
      return 2.0 * t_acc + t_cruise - std::sqrt(2.0 * rest / a);
    };
    for (size_t i = 0; i < path.size(); ++i) out.t[i] = timeAt(s[i]);
    // Equal times (repeated states) would divide by zero in position(): nudge them apart.
    for (size_t i = 1; i < path.size(); ++i) out.t[i] = std::max(out.t[i], out.t[i - 1] + 1e-6);
    bool within = true;
    for (size_t i = 1; i < path.size() && within; ++i) {
      const double dt = out.t[i] - out.t[i - 1];
      for (int j = 0; j < 6; ++j) {
        if (std::abs(path[i][j] - path[i - 1][j]) / dt > limits.max_velocity[j]) {
          within = false;
          break;
        }
      }
    }
    if (within || scale < 1e-3) return out;
  }
}

Joint6 PlanStep::positionAt(double t) const {
  if (kind == StepKind::JointMotion) return trajectory.position(t);
  if (kind == StepKind::LinearMove) return linear.position(t);
  throw std::logic_error("PlanStep::positionAt on a step that does not move");
}
Joint6 PlanStep::startQ() const {
  if (kind == StepKind::JointMotion) return trajectory.start();
  if (kind == StepKind::LinearMove) return linear.q.front();
  throw std::logic_error("PlanStep::startQ on a step that does not move");
}
Joint6 PlanStep::endQ() const {
  if (kind == StepKind::JointMotion) return trajectory.end();
  if (kind == StepKind::LinearMove) return linear.q.back();
  throw std::logic_error("PlanStep::endQ on a step that does not move");
}

double Plan::estimatedDuration() const {
  double t = 0.0;
  for (const auto& s : steps) t += s.duration_s;
  return t;
}

namespace {

json vec(const Joint6& q) { return json::array({q[0], q[1], q[2], q[3], q[4], q[5]}); }
json poseJson(const core::Pose& T) {
  const Eigen::Quaterniond q(T.linear());
  return {{"position", {T.translation().x(), T.translation().y(), T.translation().z()}},
          {"quaternion_xyzw", {q.x(), q.y(), q.z(), q.w()}}};
}

[[noreturn]] void bad(const std::string& path, const std::string& why) {
  throw std::invalid_argument("plan field " + path + ": " + why);
}
const json& field(const json& j, const std::string& key, const std::string& path) {
  if (!j.is_object()) bad(path, "must be an object");
  auto it = j.find(key);
  if (it == j.end()) bad(path + "." + key, "is missing");
  return *it;
}
double num(const json& j, const std::string& path) {
  if (!j.is_number()) bad(path, "must be a number");
  const double v = j.get<double>();
  if (!std::isfinite(v)) bad(path, "must be finite");
  return v;
}
std::string str(const json& j, const std::string& path) {
  if (!j.is_string()) bad(path, "must be a string");
  return j.get<std::string>();
}
Joint6 joints(const json& j, const std::string& path) {
  if (!j.is_array() || j.size() != 6) bad(path, "must be an array of 6 numbers");
  Joint6 q;
  for (int i = 0; i < 6; ++i) q[i] = num(j[static_cast<size_t>(i)], path + "[" + std::to_string(i) + "]");
  return q;
}
core::Pose pose(const json& j, const std::string& path) {
  const json& p = field(j, "position", path);
  const json& q = field(j, "quaternion_xyzw", path);
  if (!p.is_array() || p.size() != 3) bad(path + ".position", "must be an array of 3 numbers");
  if (!q.is_array() || q.size() != 4) bad(path + ".quaternion_xyzw", "must be an array of 4 numbers");
  Eigen::Quaterniond quat(num(q[3], path + ".quaternion_xyzw[3]"), num(q[0], path + ".quaternion_xyzw[0]"),
                          num(q[1], path + ".quaternion_xyzw[1]"), num(q[2], path + ".quaternion_xyzw[2]"));
  if (std::abs(quat.norm() - 1.0) > 1e-6) bad(path + ".quaternion_xyzw", "must be a unit quaternion");
  core::Pose T = core::Pose::Identity();
  T.linear() = quat.normalized().toRotationMatrix();
  T.translation() = Eigen::Vector3d(num(p[0], path + ".position[0]"), num(p[1], path + ".position[1]"),
                                    num(p[2], path + ".position[2]"));
  return T;
}

}  // namespace

json toJson(const JointTrajectory& trajectory) {
  json segs = json::array();
  for (const auto& s : trajectory.segments()) {
    segs.push_back({{"q_from", vec(s.q_from)},
                    {"q_to", vec(s.q_to)},
                    {"t_start", s.t_start},
                    {"duration", s.duration},
                    {"t_accel", s.t_accel}});
  }
  return {{"segments", segs}};
}

JointTrajectory trajectoryFromJson(const json& j) {
  const json& segs = field(j, "segments", "trajectory");
  if (!segs.is_array()) bad("trajectory.segments", "must be an array");
  std::vector<TrajectorySegment> out;
  for (size_t i = 0; i < segs.size(); ++i) {
    const std::string p = "trajectory.segments[" + std::to_string(i) + "]";
    TrajectorySegment s;
    s.q_from = joints(field(segs[i], "q_from", p), p + ".q_from");
    s.q_to = joints(field(segs[i], "q_to", p), p + ".q_to");
    s.t_start = num(field(segs[i], "t_start", p), p + ".t_start");
    s.duration = num(field(segs[i], "duration", p), p + ".duration");
    s.t_accel = num(field(segs[i], "t_accel", p), p + ".t_accel");
    out.push_back(s);
  }
  try {
    return JointTrajectory(std::move(out));
  } catch (const std::invalid_argument& e) {
    bad("trajectory", e.what());
  }
}

json toJson(const Plan& plan) {
  json steps = json::array();
  for (const auto& s : plan.steps) {
    json js = {{"kind", stepKindName(s.kind)}, {"arm", s.arm}, {"part", s.part}, {"stage", s.stage}, {"label", s.label},
               {"duration_s", s.duration_s}};
    if (s.kind == StepKind::JointMotion) js["trajectory"] = toJson(s.trajectory);
    if (s.kind == StepKind::LinearMove) {
      json q = json::array();
      for (const auto& x : s.linear.q) q.push_back(vec(x));
      js["path"] = {{"t", s.linear.t}, {"q", q}};
    }
    if (s.kind == StepKind::GripperClose || s.kind == StepKind::GripperOpen) js["width_m"] = s.gripper_width_m;
    if (s.kind == StepKind::GripperClose) js["force_n"] = s.gripper_force_n;
    steps.push_back(std::move(js));
  }
  json stages = json::array();
  for (const auto& st : plan.stages)
    stages.push_back({{"name", st.name}, {"estimated_time_s", st.estimated_time_s}, {"steps", st.steps}});
  json grasps = json::array();
  for (const auto& g : plan.grasps)
    grasps.push_back({{"part", g.part},
                      {"arm", g.arm},
                      {"at", g.at},
                      {"T_part_tcp", poseJson(g.T_part_tcp)},
                      {"jaw_width_m", g.jaw_width_m}});
  const Eigen::Vector3d& v = plan.insertion_direction_world;
  return {{"assembly", plan.assembly},
          {"mating_part", plan.mating_part},
          {"assembly_part", plan.assembly_part},
          {"mating_arm", plan.mating_arm},
          {"assembly_arm", plan.assembly_arm},
          {"T_world_assembly_goal", poseJson(plan.T_world_assembly_goal)},
          {"T_world_mating_preassembly", poseJson(plan.T_world_mating_preassembly)},
          {"insertion_direction_world", {v.x(), v.y(), v.z()}},
          {"approach_distance_m", plan.approach_distance_m},
          {"insertion_depth_m", plan.insertion_depth_m},
          {"depth_tolerance_m", plan.depth_tolerance_m},
          {"handovers", plan.handovers},
          {"placements", plan.placements},
          {"best_handover_angle_deg", plan.best_handover_angle_rad < 0
                                          ? json(nullptr)
                                          : json(plan.best_handover_angle_rad * 180.0 / std::numbers::pi)},
          {"perpendicular_handover", plan.perpendicular_handover},
          {"warnings", plan.warnings},
          {"estimated_duration_s", plan.estimatedDuration()},
          {"stages", stages},
          {"grasps", grasps},
          {"steps", steps}};
}

Plan planFromJson(const json& j) {
  Plan plan;
  plan.assembly = str(field(j, "assembly", "plan"), "plan.assembly");
  plan.mating_part = str(field(j, "mating_part", "plan"), "plan.mating_part");
  plan.assembly_part = str(field(j, "assembly_part", "plan"), "plan.assembly_part");
  plan.mating_arm = str(field(j, "mating_arm", "plan"), "plan.mating_arm");
  plan.assembly_arm = str(field(j, "assembly_arm", "plan"), "plan.assembly_arm");
  plan.T_world_assembly_goal = pose(field(j, "T_world_assembly_goal", "plan"), "plan.T_world_assembly_goal");
  plan.T_world_mating_preassembly =
      pose(field(j, "T_world_mating_preassembly", "plan"), "plan.T_world_mating_preassembly");
  const json& v = field(j, "insertion_direction_world", "plan");
  if (!v.is_array() || v.size() != 3) bad("plan.insertion_direction_world", "must be an array of 3 numbers");
  plan.insertion_direction_world =
      Eigen::Vector3d(num(v[0], "plan.insertion_direction_world[0]"), num(v[1], "plan.insertion_direction_world[1]"),
                      num(v[2], "plan.insertion_direction_world[2]"));
  if (std::abs(plan.insertion_direction_world.norm() - 1.0) > 1e-6)
    bad("plan.insertion_direction_world", "must be a unit vector");
  plan.approach_distance_m = num(field(j, "approach_distance_m", "plan"), "plan.approach_distance_m");
  plan.insertion_depth_m = num(field(j, "insertion_depth_m", "plan"), "plan.insertion_depth_m");
  plan.depth_tolerance_m = num(field(j, "depth_tolerance_m", "plan"), "plan.depth_tolerance_m");
  const json& steps = field(j, "steps", "plan");
  if (!steps.is_array()) bad("plan.steps", "must be an array");
  for (size_t i = 0; i < steps.size(); ++i) {
    const std::string p = "plan.steps[" + std::to_string(i) + "]";
    const json& js = steps[i];
    PlanStep s;
    try {
      s.kind = stepKindFromName(str(field(js, "kind", p), p + ".kind"));
    } catch (const std::invalid_argument& e) {
      if (std::string(e.what()).rfind("plan field", 0) == 0) throw;
      bad(p + ".kind", e.what());
    }
    s.arm = str(field(js, "arm", p), p + ".arm");
    if (s.arm != "left" && s.arm != "right") bad(p + ".arm", "must be \"left\" or \"right\"");
    s.part = str(field(js, "part", p), p + ".part");
    s.stage = str(field(js, "stage", p), p + ".stage");
    s.label = str(field(js, "label", p), p + ".label");
    s.duration_s = num(field(js, "duration_s", p), p + ".duration_s");
    if (s.kind == StepKind::JointMotion) {
      try {
        s.trajectory = trajectoryFromJson(field(js, "trajectory", p));
      } catch (const std::invalid_argument& e) {
        bad(p + ".trajectory", e.what());
      }
      if (s.trajectory.empty()) bad(p + ".trajectory", "has no segments");
    }
    if (s.kind == StepKind::LinearMove) {
      const json& path = field(js, "path", p);
      const json& t = field(path, "t", p + ".path");
      const json& q = field(path, "q", p + ".path");
      if (!t.is_array() || !q.is_array() || t.size() != q.size() || t.empty())
        bad(p + ".path", "t and q must be arrays of equal, non-zero length");
      for (size_t k = 0; k < t.size(); ++k) {
        const double tk = num(t[k], p + ".path.t[" + std::to_string(k) + "]");
        if (k == 0 ? tk != 0.0 : !(tk > s.linear.t.back()))
          bad(p + ".path.t[" + std::to_string(k) + "]", "times must start at 0 and increase");
        s.linear.t.push_back(tk);
        s.linear.q.push_back(joints(q[k], p + ".path.q[" + std::to_string(k) + "]"));
      }
    }
    if (s.kind == StepKind::GripperClose || s.kind == StepKind::GripperOpen) {
      s.gripper_width_m = num(field(js, "width_m", p), p + ".width_m");
      if (s.gripper_width_m < 0.0 || s.gripper_width_m > 0.085) bad(p + ".width_m", "must lie in [0, 0.085] m");
    }
    if (s.kind == StepKind::GripperClose) s.gripper_force_n = num(field(js, "force_n", p), p + ".force_n");
    plan.steps.push_back(std::move(s));
  }
  if (auto it = j.find("handovers"); it != j.end() && it->is_number_integer()) plan.handovers = it->get<int>();
  if (auto it = j.find("placements"); it != j.end() && it->is_number_integer()) plan.placements = it->get<int>();
  if (auto it = j.find("best_handover_angle_deg"); it != j.end() && it->is_number())
    plan.best_handover_angle_rad = it->get<double>() * std::numbers::pi / 180.0;
  if (auto it = j.find("perpendicular_handover"); it != j.end() && it->is_boolean())
    plan.perpendicular_handover = it->get<bool>();
  if (auto it = j.find("warnings"); it != j.end() && it->is_array()) {
    for (const auto& w : *it)
      if (w.is_string()) plan.warnings.push_back(w.get<std::string>());
  }
  if (auto it = j.find("stages"); it != j.end() && it->is_array()) {
    for (const auto& st : *it) {
      if (st.is_object() && st.contains("name") && st["name"].is_string())
        plan.stages.push_back({st["name"].get<std::string>(), st.value("estimated_time_s", 0.0), st.value("steps", 0)});
    }
  }
  return plan;
}

}  // namespace twinsert::planning
