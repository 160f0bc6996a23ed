#include "json_views.hpp"

#include <Eigen/Geometry>

#include "server_impl.hpp"
#include "twinsert/compliance/parameters.hpp"
#include "twinsert/server/insert_request.hpp"

namespace twinsert::server {

namespace {

const char* gripperStatusName(core::GripperStatus s) {
  switch (s) {
    case core::GripperStatus::Moving:
      return "moving";
    case core::GripperStatus::StoppedOnObjectOpening:
      return "stopped_opening";
    case core::GripperStatus::StoppedOnObjectClosing:
      return "holding";
    case core::GripperStatus::AtTarget:
      return "at_target";
  }
  return "unknown";
}

}  // namespace

Json vec(const Eigen::Ref<const Eigen::VectorXd>& v) { return std::vector<double>(v.data(), v.data() + v.size()); }

Json poseJson(const core::Pose& T) {
  const Eigen::Quaterniond q(T.linear());
  return Json{{"p", vec(T.translation())}, {"q", {q.x(), q.y(), q.z(), q.w()}}};
}

Json Server::Impl::cellState() const {
  const CellSnapshot s = loop->snapshot();
  // From the job store, not the loop's snapshot, so that it agrees with job.status.
  const std::string active_job = jobs->runningJobId();
  Json arms = Json::object();
  for (std::size_t i = 0; i < s.arms.size(); ++i) {
    const core::ArmState& a = s.arms[i];
    arms[cell.arms[i].name] =
        Json{{"q", vec(a.q)},
             {"qd", vec(a.qd)},
             {"q_target", vec(a.q_target)},
             {"tcp", poseJson(a.T_world_tcp)},
             {"wrench", vec(a.wrench_sensor)},
             {"gripper", {{"width_m", a.gripper_width_m}, {"status", gripperStatusName(a.gripper_status)}}},
             {"robot_mode", static_cast<int>(a.robot_mode)},
             {"safety_mode", static_cast<int>(a.safety_mode)}};
  }
  Json out{{"time_s", s.time_s},
           {"cycle", s.cycle},
           {"missed_cycles", s.missed_cycles},
           {"max_cycle_work_s", s.max_cycle_work_s},
           {"active_job", active_job.empty() ? Json(nullptr) : Json(active_job)},
           {"arms", arms}};
  if (s.extra.is_object())
    for (const auto& [key, value] : s.extra.items()) out[key] = value;
  if (s.has_ground_truth) {
    Json parts = Json::object();
    for (const auto& p : s.parts) parts[p.name] = poseJson(p.T_world_part);
    out["parts"] = parts;
  }
  return out;
}

Json Server::Impl::describe() const {
  Json arms = Json::array();
  for (std::size_t i = 0; i < cell.arms.size(); ++i) {
    const core::ArmDescription& a = cell.arms[i];
    const core::ArmLimits& l = limits[i];
    arms.push_back(Json{{"name", a.name},
                        {"joints", a.arm_joints},
                        {"home_q", vec(a.home_q)},
                        {"limits",
                         {{"q_lower", vec(l.q_lower)},
                          {"q_upper", vec(l.q_upper)},
                          {"qd_max", vec(l.qd_max)},
                          {"gripper_width_max_m", l.gripper_width_max_m},
                          {"gripper_speed_mps", {l.gripper_speed_min_mps, l.gripper_speed_max_mps}},
                          {"gripper_force_n", {l.gripper_force_min_n, l.gripper_force_max_n}}}},
                        {"frames",
                         {{"T_world_base", poseJson(a.T_world_base)},
                          {"T_flange_tcp", poseJson(a.T_flange_tcp)},
                          {"T_flange_sensor", poseJson(a.T_flange_sensor)}}}});
  }
  Json fixtures = Json::array();
  for (const auto& f : cell.fixtures)
    fixtures.push_back(Json{{"name", f.name}, {"pose", poseJson(f.T_world_box)}, {"size", vec(f.size)}});
  return Json{{"name", cell.name},
              {"backend", backend->kind()},
              {"control_period_s", loop->controlPeriod()},
              {"arms", arms},
              {"connections", backend->connections()},
              {"table", {{"top", poseJson(cell.table.T_world_top)}, {"size", vec(cell.table.size)}}},
              {"fixtures", fixtures},
              {"parts", backend->partNames()},
              {"assemblies", listAssemblyNames(options.parts_dir)},
              {"strategies", compliance::strategyNames()},
              {"insertion_parameters", insertionParametersToJson({})}};
}

}  // namespace twinsert::server
