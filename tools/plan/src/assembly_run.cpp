#include "twinsert/tools/assembly_run.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>

#include "twinsert/planning/collision_world.hpp"
#include "twinsert/twin/part_spec.hpp"

namespace twinsert::tools {

namespace {
// Pose of the mating part relative to where it sits when assembled, in the assembly part's frame:
// axial (along the insertion direction; positive = short of full insertion), lateral, angle.
void relativeError(const core::AssemblyModel& A, const core::Pose& T_world_assembly, const core::Pose& T_world_mating,
                   double preassembly_offset, double& axial, double& lateral, double& angle) {
  const core::Pose T_rel = T_world_assembly.inverse() * T_world_mating;
  const core::Pose T_goal = A.preAssemblyPose(preassembly_offset);
  const Eigen::Vector3d d = T_rel.translation() - T_goal.translation();
  const Eigen::Vector3d v = A.insertion_direction.normalized();
  axial = -d.dot(v);
  lateral = (d - d.dot(v) * v).norm();
  angle = Eigen::AngleAxisd(T_goal.linear().transpose() * T_rel.linear()).angle();
}

bool debugOn() {
  const char* e = std::getenv("TWINSERT_RUN_DEBUG");
  return e && *e && std::string(e) != "0";
}

std::string fmt(const Eigen::Vector3d& v, double scale = 1000.0) {
  char b[96];
  std::snprintf(b, sizeof b, "(%.3f %.3f %.3f)", v.x() * scale, v.y() * scale, v.z() * scale);
  return b;
}

// Contacts summed per body pair, those that involve one of the parts.
void dumpContacts(const twin::TwinCell& twin, const char* tag) {
  std::map<std::pair<std::string, std::string>, std::pair<int, double>> sum;
  double worst = 0.0;
  for (const auto& c : twin.contacts()) {
    auto k = c.body_a < c.body_b ? std::make_pair(c.body_a, c.body_b) : std::make_pair(c.body_b, c.body_a);
    auto& e = sum[k];
    ++e.first;
    e.second += c.normal_force_n;
    worst = std::min(worst, c.distance_m);
  }
  std::fprintf(stderr, "  [%s] contacts:", tag);
  for (const auto& [k, v] : sum)
    std::fprintf(stderr, " {%s|%s n=%d F=%.2f}", k.first.c_str(), k.second.c_str(), v.first, v.second);
  std::fprintf(stderr, " deepest %.4f mm\n", -worst * 1000);
}
}  // namespace

double matingHandClearance(const core::CellDescription& cell, const core::AssemblyModel& A, const planning::Plan& plan,
                           double max_distance) {
  const int arm = cell.armIndex(plan.mating_arm);
  if (arm < 0) return -1.0;
  const core::ArmDescription& desc = cell.arms[static_cast<size_t>(arm)];
  // The mating arm's configuration at pre-assembly: the end of its last motion.
  const planning::PlanStep* last = nullptr;
  for (const auto& s : plan.steps)
    if (s.arm == plan.mating_arm && s.moves()) last = &s;
  if (!last) return -1.0;
  const core::Joint6 q_pre = last->endQ();
  const core::ArmKinematics kin = desc.kinematics();
  core::Pose T_in = kin.tcpInWorld(q_pre);
  T_in.translation() +=
      plan.insertion_direction_world.normalized() * (plan.approach_distance_m + plan.insertion_depth_m);
  const std::vector<core::Joint6> sols = kin.solveTcp(T_in, q_pre);
  if (sols.empty() || (sols.front() - q_pre).cwiseAbs().maxCoeff() > 0.5) return -1.0;
  double jaw = 0.0;
  for (const auto& g : plan.grasps)
    if (g.part == plan.mating_part && g.arm == plan.mating_arm) jaw = g.jaw_width_m;  // the last: the goal grasp
  planning::CollisionWorld world(cell);
  const std::string ghost = "assembly@goal";
  world.addPart(ghost, A.assembly.compound, plan.T_world_assembly_goal);
  world.setArmJoints(plan.mating_arm, sols.front());
  world.setJawWidth(plan.mating_arm, jaw);
  // The other arm holds the assembly part: only the mating arm against the part counts.
  const std::string mine = plan.mating_arm + "/";
  for (const std::string& o : world.objectNames()) {
    if (o == ghost || o.rfind(mine, 0) == 0) continue;
    for (const std::string& o2 : world.objectNames())
      if (o2 != o) world.allowCollision(o, o2);
  }
  for (const std::string& o : world.objectNames())
    if (o.rfind(mine, 0) == 0)
      for (const std::string& o2 : world.objectNames())
        if (o2 != ghost && o2 != o) world.allowCollision(o, o2);
  const planning::DistanceResult d = world.minimumDistance(max_distance);
  if (debugOn() && d.found)
    std::fprintf(stderr, "[dbg] hand clearance %.3f mm (%s | %s)\n", d.distance * 1e3, d.object_a.c_str(),
                 d.object_b.c_str());
  return d.found ? d.distance : max_distance;
}

AssemblyRunResult runAssemblyOnTwin(const core::CellDescription& cell, const core::AssemblyModel& A,
                                    const planning::AssemblyPlanner& planner, const AssemblyRunOptions& options) {
  const auto wall0 = std::chrono::steady_clock::now();
  AssemblyRunResult out;
  twin::TwinConfig tc = options.twin;
  tc.seed = options.seed;
  twin::TwinCell twin(cell, tc);
  const planning::TablePoses poses = planning::sampleTablePoses(planner, cell, options.seed);
  const int mating = twin.addPart(twin::partSpecFromModel(A.mating, false), poses.T_world_mating, true);
  const int assembly = twin.addPart(twin::partSpecFromModel(A.assembly, false), poses.T_world_assembly, true);
  for (int i = 0; i < 25; ++i) twin.waitForNextCycle();  // let the parts settle on the table

  planning::AssemblyPlanRequest req;
  req.T_world_mating_initial = twin.truePartPose(mating);
  req.T_world_assembly_initial = twin.truePartPose(assembly);
  planning::AssemblyPlannerOptions po = options.planner;
  po.seed = options.seed;
  out.plan = planner.plan(req, po);
  if (options.min_hand_clearance_m > 0.0 && out.plan.success) {
    out.hand_clearance_m = matingHandClearance(cell, A, out.plan.plan);
    // Other planner seeds first (the hand's goal grasp is drawn among the sampled graph grasps),
    // then the same with the mating arm swapped.
    for (int k = 1; k <= options.clearance_replans && out.hand_clearance_m < options.min_hand_clearance_m; ++k) {
      planning::AssemblyPlannerOptions pk = po;
      pk.seed = po.seed + 1000003ULL * static_cast<std::uint64_t>(k);
      if (k > options.clearance_replans / 2 && po.mating_arm.empty())
        pk.mating_arm = out.plan.plan.mating_arm == "left" ? "right" : "left";
      planning::AssemblyPlanResult r = planner.plan(req, pk);
      ++out.clearance_replans;
      if (!r.success) continue;
      const double c = matingHandClearance(cell, A, r.plan);
      if (c > out.hand_clearance_m) {
        out.plan = std::move(r);
        out.hand_clearance_m = c;
      }
    }
  }
  auto finish = [&]() {
    out.simulated_time_s = twin.time();
    out.wall_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
    return out;
  };
  if (!out.plan.success) {
    out.failure = "planning: " + out.plan.failure_reason;
    return finish();
  }
  const planning::Plan& plan = out.plan.plan;
  planning::PlanExecutor exec(plan, twin);
  const double limit_s = twin.time() + plan.estimatedDuration() * 1.5 + 60.0;
  while (!exec.finished() && twin.time() < limit_s) {
    exec.step(twin);
    twin.waitForNextCycle();
  }
  out.execution = exec.result();
  if (!exec.finished()) {
    out.failure = "execution: did not finish in simulated time";
    return finish();
  }
  if (!out.execution.success) {
    out.failure = "execution: " + out.execution.failure_reason;
    return finish();
  }
  out.executed = out.execution.reached_insertion;
  relativeError(A, twin.truePartPose(assembly), twin.truePartPose(mating), A.pre_assembly_offset,
                out.preassembly_axial_error_m, out.preassembly_lateral_error_m, out.preassembly_angle_error_rad);
  if (!options.insert || !out.executed) return finish();

  const int arm = cell.armIndex(plan.mating_arm);
  const int other_arm = cell.armIndex(plan.assembly_arm);
  const core::ArmDescription& desc = cell.arms[static_cast<size_t>(arm)];
  const bool dbg = debugOn();
  const core::Pose T_tcp_sensor_dbg = desc.T_flange_tcp.inverse() * desc.T_flange_sensor;
  auto snapshot = [&](const std::string& tag) {
    if (!dbg) return;
    double ax = 0, la = 0, an = 0;
    relativeError(A, twin.truePartPose(assembly), twin.truePartPose(mating), 0.0, ax, la, an);
    std::fprintf(stderr, "[dbg %s] t=%.3f short=%.3f mm lat=%.3f mm ang=%.3f deg\n", tag.c_str(), twin.time(), ax * 1e3,
                 la * 1e3, an * 180 / M_PI);
    std::fprintf(stderr, "  mating part %s  assembly part %s (mm)\n",
                 fmt(twin.truePartPose(mating).translation()).c_str(),
                 fmt(twin.truePartPose(assembly).translation()).c_str());
    for (int a : {arm, other_arm}) {
      const core::ArmState st = twin.read(a);
      const Eigen::Matrix3d R = st.T_world_tcp.linear() * T_tcp_sensor_dbg.linear();
      const Eigen::Matrix3d Rt = twin.trueTcpPose(a).linear() * T_tcp_sensor_dbg.linear();
      const auto held = twin.heldPart(a);
      std::fprintf(
          stderr,
          "  arm %d%s: tcp true %s nominal %s held %d slips %ld F_read_world %s F_true_world %s M_read %s |qd| %.4f\n",
          a, a == arm ? "(mating)" : "(assembly)", fmt(twin.trueTcpPose(a).translation()).c_str(),
          fmt(st.T_world_tcp.translation()).c_str(), held ? *held : -1, twin.graspSlipEvents(a),
          fmt(R * st.wrench_sensor.head<3>(), 1.0).c_str(), fmt(Rt * twin.trueWristWrench(a).head<3>(), 1.0).c_str(),
          fmt(R * st.wrench_sensor.tail<3>(), 1.0).c_str(), st.qd.norm());
      // The part in the TCP frame: drift of the grasp.
      const int part = a == arm ? mating : assembly;
      std::fprintf(stderr, "    part in tcp (true) %s\n",
                   fmt((twin.trueTcpPose(a).inverse() * twin.truePartPose(part)).translation()).c_str());
    }
    dumpContacts(twin, tag.c_str());
    // Where the fingers touch the assembly part, in its frame and in the mating part's frame.
    const core::Pose Ta = twin.truePartPose(assembly), Tm = twin.truePartPose(mating);
    int shown = 0;
    for (const auto& c : twin.contacts()) {
      if (c.body_a.find("finger") == std::string::npos && c.body_b.find("finger") == std::string::npos) continue;
      if (shown++ >= 4) break;
      std::fprintf(stderr, "    %s|%s d=%.4f mm F=%.2f at(assembly) %s at(mating) %s n(assembly) %s\n",
                   c.body_a.c_str(), c.body_b.c_str(), c.distance_m * 1e3, c.normal_force_n,
                   fmt(Ta.inverse() * c.point_on_b_world).c_str(), fmt(Tm.inverse() * c.point_on_b_world).c_str(),
                   fmt(Ta.linear().transpose() * c.normal_on_b_world, 1.0).c_str());
    }
  };
  if (dbg) {
    const core::Pose T_pt = twin.truePartPose(mating).inverse() * twin.trueTcpPose(arm);
    const Eigen::Quaterniond q(T_pt.linear());
    std::fprintf(stderr,
                 "[dbg] mating grasp: tcp in part %s mm, q xyzw (%.4f %.4f %.4f %.4f), tcp z in part %s, tcp y %s\n",
                 fmt(T_pt.translation()).c_str(), q.x(), q.y(), q.z(), q.w(), fmt(T_pt.linear().col(2), 1.0).c_str(),
                 fmt(T_pt.linear().col(1), 1.0).c_str());
    const core::Pose T_at = twin.truePartPose(assembly).inverse() * twin.trueTcpPose(other_arm);
    std::fprintf(stderr, "[dbg] assembly grasp: tcp in part %s mm, tcp z %s, tcp y %s\n",
                 fmt(T_at.translation()).c_str(), fmt(T_at.linear().col(2), 1.0).c_str(),
                 fmt(T_at.linear().col(1), 1.0).c_str());
  }
  snapshot("before-zero");
  compliance::InsertionGoal goal;
  goal.insertion_direction_world = plan.insertion_direction_world;
  goal.approach_distance_m = plan.approach_distance_m;
  goal.insertion_depth_m = plan.insertion_depth_m;
  goal.depth_tolerance_m = plan.depth_tolerance_m;
  // The executor finishes when the last trajectory's time is up; the servo still lags it by a few
  // cycles (the arm moves ~0.3 mm more). Let both arms come to rest and the sensor filter settle
  // (30 Hz low-pass, 100 Hz samples) before zeroing, so neither the tool's inertia nor a partial
  // reading is zeroed in.
  {
    const double settle_limit = twin.time() + 1.0;
    int still = 0;
    while (twin.time() < settle_limit && still < 10) {
      const bool rest = twin.read(arm).qd.norm() < 1e-4 && twin.read(other_arm).qd.norm() < 1e-4;
      still = rest ? still + 1 : 0;
      twin.waitForNextCycle();
    }
  }
  snapshot("settled");
  // Zero the wrist sensor with the part held and before contact, as on the real cell.
  core::ArmCommand zero;
  zero.zero_wrist_sensor = true;
  (void)twin.write(arm, zero);
  twin.waitForNextCycle();
  compliance::InsertionController ctl(desc.kinematics(), desc.T_flange_tcp.inverse() * desc.T_flange_sensor,
                                      options.insertion, goal, twin.controlPeriod());
  snapshot("after-zero");
  ctl.start(twin.read(arm));
  const double ins_limit = twin.time() + 120.0;
  long cyc = 0;
  compliance::Phase last_phase = ctl.phase();
  while (!ctl.finished() && twin.time() < ins_limit) {
    const core::WriteResult w = twin.write(arm, ctl.step(twin.read(arm)));
    if (!w.ok()) break;
    twin.waitForNextCycle();
    ++cyc;
    if (dbg && (cyc % 25 == 0 || ctl.phase() != last_phase))
      snapshot(std::string(compliance::phaseName(ctl.phase())) + " c" + std::to_string(cyc));
    last_phase = ctl.phase();
  }
  snapshot("end");
  if (dbg) {
    std::ofstream f("/tmp/assembly_insertion_trace.csv");
    compliance::writeTraceCsv(ctl.trace(), f);
  }
  out.insertion = ctl.result();
  double axial = 0, lateral = 0, angle = 0;
  relativeError(A, twin.truePartPose(assembly), twin.truePartPose(mating), 0.0, axial, lateral, angle);
  out.final_depth_short_m = axial;
  out.final_lateral_error_m = lateral;
  const auto& tol = A.mating.success_tolerance;
  out.inserted = axial <= std::max(tol.axial, 5e-4) && lateral <= std::max(tol.lateral, 5e-4);
  if (!out.insertion.success)
    out.failure = "insertion: " + out.insertion.message;
  else if (!out.inserted)
    out.failure = "insertion: the controller reported success but the ground truth disagrees";
  return finish();
}

}  // namespace twinsert::tools
