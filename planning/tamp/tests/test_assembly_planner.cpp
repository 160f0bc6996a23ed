// Assembly planner (regrasp graph + motions) on the real cell and the manifold connector.
//
// The plans are checked independently of the planner: each plan is replayed step by step in a
// fresh CollisionWorld holding both parts at their initial poses (a part is attached to a hand when
// a GripperClose step of that hand concerns it, with the TCP-relative pose at that moment, and
// detached on a GripperOpen of the hand holding it), and every motion is sampled finely: each
// JointMotion segment with CollisionWorld::checkArmSegment at 0.01 rad (half the planner's step)
// plus every 0.01 s of the trajectory, each LinearMove at every state and every 0.01 s between.
//
// Allowed contacts in the replay (everything else must be free):
//  - an attached part with the gripper links of the hand holding it (CollisionWorld's default on
//    attach): the fingers touch the part by design;
//  - the held part with the table, during LinearMove steps only (lifting a part off the table and
//    setting it down start and end with it resting on the top). JointMotion steps get no allowance.
// A part resting on the table is a still object and is never checked against it (by design of the
// collision world).
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <functional>
#include <map>
#include <memory>
#include <numbers>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "twinsert/core/cell.hpp"
#include "twinsert/core/part_model.hpp"
#include "twinsert/planning/assembly_planner.hpp"
#include "twinsert/planning/collision_world.hpp"
#include "twinsert/planning/gripper_model.hpp"
#include "twinsert/planning/motion.hpp"
#include "twinsert/planning/plan.hpp"

namespace twinsert::planning {
namespace {

using core::Joint6;
using core::Pose;
constexpr double kPi = std::numbers::pi;

const core::CellDescription& cell() {
  static const core::CellDescription c = core::loadCell(TWINSERT_ASSETS_DIR "/cells/dual_ur3.json");
  return c;
}
const core::AssemblyModel& manifold() {
  static const core::AssemblyModel a = core::loadAssembly(TWINSERT_ASSETS_DIR "/parts/manifold");
  return a;
}
// Shared by every test (grasps come from the default on-disk cache).
const AssemblyPlanner& planner() {
  static const AssemblyPlanner p(cell(), manifold());
  return p;
}
// The other assemblies, loaded on first use.
const AssemblyPlanner& plannerFor(const std::string& assembly) {
  if (assembly == "manifold") return planner();
  static std::map<std::string, std::unique_ptr<core::AssemblyModel>> models;
  static std::map<std::string, std::unique_ptr<AssemblyPlanner>> planners;
  auto it = planners.find(assembly);
  if (it == planners.end()) {
    models[assembly] = std::make_unique<core::AssemblyModel>(
        core::loadAssembly(std::string(TWINSERT_ASSETS_DIR "/parts/") + assembly));
    it = planners.emplace(assembly, std::make_unique<AssemblyPlanner>(cell(), *models[assembly])).first;
  }
  return *it->second;
}

AssemblyPlanRequest requestFor(const AssemblyPlanner& p, std::uint64_t seed) {
  const TablePoses poses = sampleTablePoses(p, cell(), seed);
  AssemblyPlanRequest req;
  req.T_world_mating_initial = poses.T_world_mating;
  req.T_world_assembly_initial = poses.T_world_assembly;
  return req;
}

AssemblyPlanRequest requestFor(std::uint64_t seed) {
  const TablePoses poses = sampleTablePoses(planner(), cell(), seed);
  AssemblyPlanRequest req;
  req.T_world_mating_initial = poses.T_world_mating;
  req.T_world_assembly_initial = poses.T_world_assembly;
  return req;
}

double poseError(const Pose& a, const Pose& b) {
  const double dp = (a.translation() - b.translation()).norm();
  const double dr = (a.linear() - b.linear()).cwiseAbs().maxCoeff();
  return std::max(dp, dr);
}

// Replays a plan in a fresh world and returns every problem found (empty = valid).
struct ReplayReport {
  std::vector<std::string> problems;
  std::vector<double> mating_handover_angles;  // closing-axis angles of the mating part's handovers
  bool assembly_part_changed_hands = false;
  Pose final_mating_tcp = Pose::Identity();
  Pose final_mating_part = Pose::Identity();
  int motions_checked = 0;
};

ReplayReport replay(const Plan& plan, const AssemblyPlanRequest& req, const core::AssemblyModel& A = manifold()) {
  ReplayReport rep;
  const core::CellDescription& c = cell();
  const GripperModel gripper = GripperModel::fromRobotModel(*c.arm("left").model);
  CollisionWorld world(c);
  world.addPart(A.mating.name, A.mating.compound, req.T_world_mating_initial);
  world.addPart(A.assembly.name, A.assembly.compound, req.T_world_assembly_initial);
  const std::vector<std::string> arms{"left", "right"};
  std::map<std::string, Joint6> q;
  std::map<std::string, ArmJointLimits> limits;
  std::map<std::string, core::ArmKinematics> kin;
  for (const std::string& arm : arms) {
    q[arm] = c.arm(arm).home_q;
    world.setArmJoints(arm, q[arm]);
    world.setJawWidth(arm, c.arm(arm).jaw_max_width);
    limits.emplace(arm, armJointLimits(c.arm(arm)));
    kin.emplace(arm, c.arm(arm).kinematics());
  }
  // Held part per arm, and the closing axis (TCP y) of its grasp in the part frame.
  std::map<std::string, std::string> held;
  std::map<std::string, Eigen::Vector3d> closing_in_part;
  auto jaw = [&](const std::string& arm, double pad_width) {
    return std::clamp(2.0 * gripper.fingerOpeningForJaw(pad_width), 0.0, c.arm(arm).jaw_max_width);
  };
  auto problem = [&](size_t i, const PlanStep& s, const std::string& what) {
    std::ostringstream o;
    o << "step " << i << " (" << stepKindName(s.kind) << " " << s.arm << ", " << s.stage << ": " << s.label
      << "): " << what;
    rep.problems.push_back(o.str());
  };
  auto withinLimits = [&](const std::string& arm, const Joint6& qq) {
    const ArmJointLimits& l = limits.at(arm);
    for (int j = 0; j < 6; ++j)
      if (qq[j] < l.lower[j] - 1e-9 || qq[j] > l.upper[j] + 1e-9) return false;
    return true;
  };
  auto checkState = [&](size_t i, const PlanStep& s, const Joint6& qq, double t) -> bool {
    if (!withinLimits(s.arm, qq)) {
      problem(i, s, "out of joint limits at t = " + std::to_string(t));
      return false;
    }
    world.setArmJoints(s.arm, qq);
    if (world.inCollision()) {
      const auto pairs = world.collidingPairs();
      problem(i, s,
              "collision at t = " + std::to_string(t) + ": " +
                  (pairs.empty() ? std::string("?") : pairs[0].object_a + " with " + pairs[0].object_b));
      return false;
    }
    return true;
  };

  // Joint motions keep the planner's clearance on every configuration (certified continuously):
  // 3 mm, or a quarter of what the motion's ends have where that is less (motion.hpp), with 10%
  // for the replay world's rebuilt poses. Table seed 7003's manifold transit passed 0.49 mm from a
  // part and ended in a protective stop (issue 19).
  auto keepsClearance = [&](size_t i, const PlanStep& s) {
    std::vector<Joint6> path;
    for (const TrajectorySegment& seg : s.trajectory.segments()) path.push_back(seg.q_from);
    path.push_back(s.trajectory.end());
    double ends = 1.0;
    for (const Joint6& qq : {path.front(), path.back()}) {
      world.setArmJoints(s.arm, qq);
      const DistanceResult d = world.armClearance(s.arm, 1.0);
      if (d.found) ends = std::min(ends, d.distance);
    }
    const double required = 0.9 * std::min(0.003, 0.25 * ends);
    if (required < 1e-4) return true;  // ends in contact: the planner keeps no clearance there
    const ClearanceCertificate cert = certifyClearance(world, s.arm, path, required);
    if (!cert.certified)
      problem(i, s, "keeps less than " + std::to_string(required * 1e3) + " mm clearance: " + cert.failure_reason);
    return cert.certified;
  };

  for (size_t i = 0; i < plan.steps.size(); ++i) {
    const PlanStep& s = plan.steps[i];
    if (s.arm != "left" && s.arm != "right") {
      problem(i, s, "unknown arm");
      continue;
    }
    if (!s.part.empty() && s.part == A.assembly.name && s.arm != plan.assembly_arm)
      rep.assembly_part_changed_hands = true;
    switch (s.kind) {
      case StepKind::GripperClose: {
        if (s.part != A.mating.name && s.part != A.assembly.name) {
          problem(i, s, "closes on no known part");
          break;
        }
        if (!held[s.arm].empty()) problem(i, s, "closes while holding " + held[s.arm]);
        const Pose T_tcp_part = world.tcpPose(s.arm).inverse() * world.partPose(s.part);
        const Eigen::Vector3d closing = T_tcp_part.inverse().linear() * Eigen::Vector3d::UnitY();
        // Another hand holds it: a handover.
        for (const std::string& other : arms) {
          if (other != s.arm && held[other] == s.part && s.part == A.mating.name) {
            const double cang = std::min(1.0, std::abs(closing.dot(closing_in_part[other])));
            rep.mating_handover_angles.push_back(std::acos(cang));
          }
        }
        world.setJawWidth(s.arm, jaw(s.arm, s.gripper_width_m));
        world.attachPart(s.part, s.arm, T_tcp_part);
        held[s.arm] = s.part;
        closing_in_part[s.arm] = closing;
        for (const std::string& other : arms)
          if (other != s.arm && held[other] == s.part) held[other].clear();
        break;
      }
      case StepKind::GripperOpen: {
        if (!held[s.arm].empty()) {
          const std::string part = held[s.arm];
          if (world.attachedArm(part) == s.arm) world.detachPart(part);
          held[s.arm].clear();
        } else {
          // A part that another hand took over stays with that hand.
          for (const std::string& p : {A.mating.name, A.assembly.name})
            if (world.attachedArm(p) == s.arm) world.detachPart(p);
        }
        world.setJawWidth(s.arm, jaw(s.arm, s.gripper_width_m));
        break;
      }
      case StepKind::JointMotion:
      case StepKind::LinearMove: {
        ++rep.motions_checked;
        const Joint6 q0 = s.startQ();
        if ((q0 - q[s.arm]).cwiseAbs().maxCoeff() > 1e-6) {
          problem(i, s, "does not start where the arm is");
          break;
        }
        world.setArmJoints(s.arm, q[s.arm]);
        const std::string& part = held[s.arm];
        const bool allow_table = s.kind == StepKind::LinearMove && !part.empty();
        if (allow_table) world.allowCollision(part, "table");
        const ArmJointLimits& l = limits.at(s.arm);
        bool ok = true;
        if (s.kind == StepKind::JointMotion) {
          for (const TrajectorySegment& seg : s.trajectory.segments()) {
            if (!ok) break;
            ok = checkState(i, s, seg.q_from, seg.t_start) && checkState(i, s, seg.q_to, seg.t_start + seg.duration);
            if (ok) {
              const SegmentCheckResult r = world.checkArmSegment(s.arm, seg.q_from, seg.q_to, 0.01);
              if (!r.collision_free) {
                problem(i, s, "segment in collision: " + r.pair.object_a + " with " + r.pair.object_b);
                ok = false;
              }
            }
          }
          if (ok) ok = keepsClearance(i, s);
          const double T = s.trajectory.duration();
          for (double t = 0.0; ok && t <= T + 1e-12; t += 0.01) {
            ok = checkState(i, s, s.trajectory.position(t), t);
            const Joint6 v = s.trajectory.velocity(t);
            for (int j = 0; ok && j < 6; ++j) {
              if (std::abs(v[j]) > l.max_velocity[j] * (1.0 + 1e-6)) {
                problem(i, s, "joint " + std::to_string(j + 1) + " too fast at t = " + std::to_string(t));
                ok = false;
              }
            }
          }
        } else {
          const TimedPath& p = s.linear;
          for (size_t k = 0; ok && k < p.q.size(); ++k) {
            ok = checkState(i, s, p.q[k], p.t[k]);
            if (ok && k + 1 < p.q.size()) {
              const double dt = p.t[k + 1] - p.t[k];
              if (!(dt > 0.0)) {
                problem(i, s, "times not increasing");
                ok = false;
              }
              for (int j = 0; ok && j < 6; ++j) {
                if (std::abs(p.q[k + 1][j] - p.q[k][j]) / dt > l.max_velocity[j] * (1.0 + 1e-6)) {
                  problem(i, s, "joint " + std::to_string(j + 1) + " too fast at state " + std::to_string(k));
                  ok = false;
                }
              }
            }
          }
          for (double t = 0.0; ok && t <= p.duration(); t += 0.01) ok = checkState(i, s, p.position(t), t);
        }
        if (allow_table) world.resetCollisionRule(part, "table");
        q[s.arm] = s.endQ();
        world.setArmJoints(s.arm, q[s.arm]);
        break;
      }
      case StepKind::Insertion:
        if (i + 1 != plan.steps.size()) problem(i, s, "insertion is not the last step");
        break;
    }
  }
  rep.final_mating_tcp = kin.at(plan.mating_arm).tcpInWorld(q[plan.mating_arm]);
  rep.final_mating_part = world.partPose(A.mating.name);
  if (world.attachedArm(A.mating.name) != plan.mating_arm)
    rep.problems.push_back("mating arm does not hold the mating part at the end");
  if (world.attachedArm(A.assembly.name) != plan.assembly_arm)
    rep.problems.push_back("assembly arm does not hold the assembly part at the end");
  return rep;
}

std::string joined(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += x + "\n";
  return s;
}

// Plans the job of `assembly` from the seeded table poses and checks the plan independently:
// replayed in a fresh world, the assembly part moved by its arm only, the mating part ending at
// the pre-assembly pose with its last grasp, and (when the plan claims one, or `require_perpendicular`)
// a perpendicular handover, as reported and as replayed.
void expectValidPlan(const std::string& assembly, std::uint64_t seed, bool require_perpendicular) {
  SCOPED_TRACE(assembly + " seed " + std::to_string(seed));
  const AssemblyPlanner& P = plannerFor(assembly);
  const core::AssemblyModel& A = P.assembly();
  const AssemblyPlanRequest req = requestFor(P, seed);
  AssemblyPlannerOptions opt;
  opt.seed = seed;
  const AssemblyPlanResult r = P.plan(req, opt);
  ASSERT_TRUE(r.success) << r.failure_reason;
  {
    const Plan& plan = r.plan;
    EXPECT_EQ(plan.mating_part, A.mating.name);
    EXPECT_EQ(plan.assembly_part, A.assembly.name);
    EXPECT_NE(plan.mating_arm, plan.assembly_arm);
    ASSERT_FALSE(plan.steps.empty());
    EXPECT_EQ(plan.steps.back().kind, StepKind::Insertion);

    const ReplayReport rep = replay(plan, req, A);
    EXPECT_TRUE(rep.problems.empty()) << joined(rep.problems);
    EXPECT_GT(rep.motions_checked, 5);

    // Perpendicular handover of the mating part, as reported and as replayed.
    if (require_perpendicular) {
      EXPECT_TRUE(plan.perpendicular_handover);
    }
    if (plan.perpendicular_handover) {
      EXPECT_GE(plan.best_handover_angle_rad, 75.0 * kPi / 180.0);
      EXPECT_GE(plan.handovers, 1);
      EXPECT_TRUE(plan.warnings.empty());
      EXPECT_FALSE(rep.mating_handover_angles.empty());
      if (!rep.mating_handover_angles.empty()) {
        EXPECT_GE(*std::max_element(rep.mating_handover_angles.begin(), rep.mating_handover_angles.end()),
                  75.0 * kPi / 180.0);
      }
    } else {
      EXPECT_FALSE(plan.warnings.empty());  // the relaxed constraint is reported
    }
    // The assembly part: only its arm moves it (pick-and-place regrasp only, no handover).
    EXPECT_FALSE(rep.assembly_part_changed_hands);
    for (const PlanStep& s : plan.steps) {
      if (s.part == plan.assembly_part) {
        EXPECT_EQ(s.arm, plan.assembly_arm) << s.label;
      }
    }
    for (const GraspUse& g : plan.grasps) {
      if (g.part == plan.assembly_part) {
        EXPECT_EQ(g.arm, plan.assembly_arm);
        EXPECT_EQ(g.at.rfind("handover", 0), std::string::npos) << g.at;
      }
    }
    // The mating hand ends at the planned pre-assembly pose with its last grasp.
    const GraspUse* last = nullptr;
    for (const GraspUse& g : plan.grasps)
      if (g.part == plan.mating_part) last = &g;
    ASSERT_NE(last, nullptr);
    EXPECT_EQ(last->arm, plan.mating_arm);
    EXPECT_LT(poseError(rep.final_mating_tcp, plan.T_world_mating_preassembly * last->T_part_tcp), 1e-6);
    EXPECT_LT(poseError(rep.final_mating_part, plan.T_world_mating_preassembly), 1e-6);
    // The pre-assembly pose is the assembled pose backed off along the insertion direction.
    const Pose T_assembled = plan.T_world_assembly_goal * A.T_assembly_mating;
    const Eigen::Vector3d back = T_assembled.translation() - plan.T_world_mating_preassembly.translation();
    EXPECT_GT(back.dot(plan.insertion_direction_world), 0.0);
    EXPECT_LT((back - back.dot(plan.insertion_direction_world) * plan.insertion_direction_world).norm(), 1e-6);
    EXPECT_GT(plan.estimatedDuration(), 0.0);
  }
}

// The paper's scenario on seeded random stable poses, each plan replayed and checked.
TEST(AssemblyPlanner, ManifoldFromRandomTablePosesPlansValidPerpendicularHandover) {
  for (std::uint64_t seed : {1u, 2u, 3u}) expectValidPlan("manifold", seed, true);
}

// The same independent replay for other assemblies (seeds that plan; see docs/planning.md for
// the success rates per assembly).
class AssemblyPlannerOther : public ::testing::TestWithParam<std::pair<std::string, std::uint64_t>> {};
TEST_P(AssemblyPlannerOther, PlansValidReplayedPlan) { expectValidPlan(GetParam().first, GetParam().second, false); }
INSTANTIATE_TEST_SUITE_P(AssemblyPlanner, AssemblyPlannerOther,
                         ::testing::Values(std::make_pair(std::string("power_plug"), std::uint64_t{1}),
                                           std::make_pair(std::string("dsub25"), std::uint64_t{2}),
                                           std::make_pair(std::string("usb_a"), std::uint64_t{4})),
                         [](const ::testing::TestParamInfo<AssemblyPlannerOther::ParamType>& param_info) {
                           return param_info.param.first + "_seed" + std::to_string(param_info.param.second);
                         });

// The replay check itself finds broken plans (so that its silence above means something).
TEST(AssemblyPlanner, ReplayCatchesBrokenPlans) {
  const AssemblyPlanRequest req = requestFor(1);
  AssemblyPlannerOptions opt;
  opt.seed = 1;
  const AssemblyPlanResult r = planner().plan(req, opt);
  ASSERT_TRUE(r.success) << r.failure_reason;
  ASSERT_TRUE(replay(r.plan, req).problems.empty());
  size_t first_motion = 0;
  while (first_motion < r.plan.steps.size() && r.plan.steps[first_motion].kind != StepKind::JointMotion) ++first_motion;
  ASSERT_LT(first_motion, r.plan.steps.size());
  {  // A motion dropped: the next one does not start where the arm is.
    Plan p = r.plan;
    p.steps.erase(p.steps.begin() + static_cast<long>(first_motion));
    const auto rep = replay(p, req);
    ASSERT_FALSE(rep.problems.empty());
    EXPECT_NE(joined(rep.problems).find("does not start where the arm is"), std::string::npos) << joined(rep.problems);
  }
  {  // A straight move timed 100 times too fast.
    Plan p = r.plan;
    for (PlanStep& s : p.steps)
      if (s.kind == StepKind::LinearMove)
        for (double& t : s.linear.t) t *= 0.01;
    EXPECT_NE(joined(replay(p, req).problems).find("too fast"), std::string::npos);
  }
  {  // A motion through a configuration in collision (found by seeded random search).
    Plan p = r.plan;
    PlanStep& s = p.steps[first_motion];
    CollisionWorld w(cell());
    const ArmJointLimits l = armJointLimits(cell().arm(s.arm));
    std::mt19937_64 rng(5);
    Joint6 bad = s.startQ();
    for (int k = 0; k < 10000; ++k) {
      for (int j = 0; j < 6; ++j)
        bad[j] = std::uniform_real_distribution<double>(std::max(l.lower[j], -kPi), std::min(l.upper[j], kPi))(rng);
      w.setArmJoints(s.arm, bad);
      if (w.inCollision()) break;
    }
    ASSERT_TRUE(w.inCollision());
    s.trajectory = timeParameterize({s.startQ(), bad, s.endQ()}, l);
    EXPECT_NE(joined(replay(p, req).problems).find("collision"), std::string::npos);
  }
  {  // Planned without motion clearance, table seed 7003's transit grazes the part it is about to
     // grasp (0.5 mm; executed, a protective stop): the replay must reject it.
    const AssemblyPlanRequest graze_req = requestFor(7003);
    AssemblyPlannerOptions graze = opt;
    graze.seed = 7003;
    graze.rrt.clearance_m = 0.0;
    const AssemblyPlanResult g = planner().plan(graze_req, graze);
    ASSERT_TRUE(g.success) << g.failure_reason;
    EXPECT_NE(joined(replay(g.plan, graze_req).problems).find("clearance"), std::string::npos);
    graze.rrt.clearance_m = 0.006;
    const AssemblyPlanResult kept = planner().plan(graze_req, graze);
    ASSERT_TRUE(kept.success) << kept.failure_reason;
    EXPECT_EQ(joined(replay(kept.plan, graze_req).problems), "");
  }
}

// A small block whose table pose has no grasp that reaches the goal (the RJ45 jack of table seed
// 7003 lies with its opening up: every grasp clear of the table holds it by the opening). The plan
// reorients it first, both hands free: picked, handed over in the air or set down and regrasped,
// and left resting on another face.
// The reorientation is tried only after every ordinary attempt has failed, so a plan that has it
// is one that failed without it.
TEST(AssemblyPlanner, ReorientsSmallAssemblyPartWhoseTablePoseCannotReachTheGoal) {
  const AssemblyPlanner& P = plannerFor("rj45");
  const core::AssemblyModel& A = P.assembly();
  const AssemblyPlanRequest req = requestFor(P, 7003);
  AssemblyPlannerOptions opt;
  opt.seed = 7003;
  const AssemblyPlanResult r = P.plan(req, opt);
  ASSERT_TRUE(r.success) << r.failure_reason;
  const Plan& plan = r.plan;
  ASSERT_FALSE(plan.stages.empty());
  EXPECT_EQ(plan.stages.front().name, "assembly: reorient 1");

  // Bookkeeping: the stages cover the steps in order; the reorientation comes first, and the
  // assembly part changes hands only there.
  size_t step = 0, reorient_steps = 0;
  for (const StageSummary& st : plan.stages) {
    double t = 0.0;
    for (int k = 0; k < st.steps; ++k, ++step) {
      ASSERT_LT(step, plan.steps.size());
      EXPECT_EQ(plan.steps[step].stage, st.name);
      t += plan.steps[step].duration_s;
    }
    EXPECT_NEAR(st.estimated_time_s, t, 1e-9) << st.name;
    if (st.name.rfind("assembly: reorient ", 0) == 0) {
      EXPECT_EQ(step, reorient_steps + static_cast<size_t>(st.steps)) << "reorientation stages come first";
      reorient_steps += static_cast<size_t>(st.steps);
    }
  }
  EXPECT_EQ(step, plan.steps.size());
  ASSERT_GT(reorient_steps, 0u);
  int assembly_handovers = 0;
  std::map<std::string, std::string> holding;  // arm -> part
  for (size_t i = 0; i < plan.steps.size(); ++i) {
    const PlanStep& s = plan.steps[i];
    if (s.kind == StepKind::GripperClose) {
      for (const auto& [arm, part] : holding)
        if (arm != s.arm && part == s.part && part == A.assembly.name) {
          ++assembly_handovers;
          EXPECT_LT(i, reorient_steps) << "the assembly part changes hands only while it is reoriented";
        }
      holding[s.arm] = s.part;
    } else if (s.kind == StepKind::GripperOpen) {
      holding.erase(s.arm);
    }
  }
  EXPECT_GE(plan.handovers, assembly_handovers + 1);  // and the mating part's
  EXPECT_GE(plan.placements, 1);                      // at least the set-down in the new placement
  // Both hands are back at their start, empty, when the mating part is picked.
  std::map<std::string, Joint6> q_end;
  for (size_t i = 0; i < reorient_steps; ++i)
    if (plan.steps[i].moves()) q_end[plan.steps[i].arm] = plan.steps[i].endQ();
  for (const auto& [arm, q] : q_end) EXPECT_LT((q - cell().arm(arm).home_q).cwiseAbs().maxCoeff(), 1e-6) << arm;
  EXPECT_EQ(plan.steps[reorient_steps - 1].kind, StepKind::JointMotion);

  // Every motion collision-free and within limits, replayed in a fresh world; each grasp where
  // the part is; the mating part at pre-assembly and the assembly part in its hand at the end.
  const ReplayReport rep = replay(plan, req, A);
  EXPECT_TRUE(rep.problems.empty()) << joined(rep.problems);
  EXPECT_LT(poseError(rep.final_mating_part, plan.T_world_mating_preassembly), 1e-6);
  EXPECT_EQ(plan.steps.back().kind, StepKind::Insertion);
}

// Without floating poses no hand can take the tube socket from the other (and one hand cannot turn
// it over on the table): the reorientation is tried and the reason says that it failed too.
// Power plug, table seed 9446: the mating part lies on a face that leaves few grasps clear of the
// table, near-copies of each other, and the graph's diverse subset kept one, which no arm reaches
// (issue 19: the first planning failure of 600 whole jobs on seeds 9401-9450). Every clear grasp is
// then tried at the initial pose.
TEST(AssemblyPlanner, APartWithFewGraspsClearOfTheTableIsStillTaken) {
  const AssemblyPlanner& P = plannerFor("power_plug");
  AssemblyPlannerOptions opt;
  opt.seed = 9446;
  std::vector<std::string> lines;
  opt.log = [&](std::string_view line) { lines.emplace_back(line); };
  const AssemblyPlanResult r = P.plan(requestFor(P, 9446), opt);
  ASSERT_TRUE(r.success) << r.failure_reason;
  EXPECT_TRUE(std::any_of(lines.begin(), lines.end(), [](const std::string& l) {
    return l.find("more grasps clear of the table tried there") != std::string::npos;
  }));
  const ReplayReport rep = replay(r.plan, requestFor(P, 9446), P.assembly());
  EXPECT_TRUE(rep.problems.empty()) << joined(rep.problems);
}

TEST(AssemblyPlanner, FailedReorientationIsReported) {
  const AssemblyPlanner& P = plannerFor("vacuum_tube");
  AssemblyPlannerOptions opt;
  opt.seed = 7001;
  opt.handover_poses = 0;
  const AssemblyPlanResult r = P.plan(requestFor(P, 7001), opt);
  ASSERT_FALSE(r.success);
  EXPECT_NE(r.failure_reason.find("; even after reorienting vacuum_tube_assembly: into stable placement "),
            std::string::npos)
      << r.failure_reason;
  EXPECT_TRUE(r.plan.steps.empty());
  EXPECT_EQ(planFailureName(r.failure), "no_grasp_sequence") << r.failure_reason;
}

TEST(AssemblyPlanner, ACancelledOrOverBudgetPlanSaysSo) {
  const AssemblyPlanRequest req = requestFor(4);
  AssemblyPlannerOptions opt;
  const std::atomic<bool> cancel{true};
  opt.cancel = &cancel;
  const AssemblyPlanResult c = planner().plan(req, opt);
  ASSERT_FALSE(c.success);
  EXPECT_EQ(c.failure, PlanFailure::Cancelled);
  EXPECT_EQ(c.failure_reason, "planning cancelled");
  opt.cancel = nullptr;
  opt.time_budget_s = 1e-4;
  const AssemblyPlanResult t = planner().plan(req, opt);
  ASSERT_FALSE(t.success);
  EXPECT_EQ(planFailureName(t.failure), "out_of_time") << t.failure_reason;
  EXPECT_NE(t.failure_reason.find("time budget"), std::string::npos) << t.failure_reason;
}

TEST(AssemblyPlanner, SameSeedGivesIdenticalPlan) {
  const AssemblyPlanRequest req = requestFor(4);
  AssemblyPlannerOptions opt;
  opt.seed = 4;
  const AssemblyPlanResult a = planner().plan(req, opt);
  const AssemblyPlanResult b = planner().plan(req, opt);
  ASSERT_TRUE(a.success) << a.failure_reason;
  ASSERT_TRUE(b.success) << b.failure_reason;
  EXPECT_EQ(toJson(a.plan).dump(), toJson(b.plan).dump());
  // The diagnostics go to the log callback when one is set, and change nothing.
  std::vector<std::string> lines;
  opt.log = [&](std::string_view line) { lines.emplace_back(line); };
  const AssemblyPlanResult c = planner().plan(req, opt);
  ASSERT_TRUE(c.success) << c.failure_reason;
  EXPECT_EQ(toJson(a.plan).dump(), toJson(c.plan).dump());
  ASSERT_FALSE(lines.empty());
  EXPECT_EQ(lines.front().rfind("[plan] manifold", 0), 0u) << lines.front();
  // And the table poses themselves are seeded.
  const TablePoses p = sampleTablePoses(planner(), cell(), 4), q = sampleTablePoses(planner(), cell(), 4);
  EXPECT_LT(poseError(p.T_world_mating, q.T_world_mating), 1e-15);
  EXPECT_LT(poseError(p.T_world_assembly, q.T_world_assembly), 1e-15);
}

// Infeasible jobs end with success = false, a reason naming the problem, within the budget.
void expectInfeasible(const AssemblyPlanRequest& req, const std::string& reason_part, PlanFailure kind,
                      double budget_s = 4.0) {
  AssemblyPlannerOptions opt;
  opt.time_budget_s = budget_s;
  const auto t0 = std::chrono::steady_clock::now();
  const AssemblyPlanResult r = planner().plan(req, opt);
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_FALSE(r.success);
  EXPECT_FALSE(r.failure_reason.empty());
  EXPECT_NE(r.failure_reason.find(reason_part), std::string::npos) << r.failure_reason;
  EXPECT_EQ(planFailureName(r.failure), planFailureName(kind)) << r.failure_reason;
  EXPECT_LE(elapsed, budget_s + opt.rrt.time_budget_s + opt.rrt.simplify_budget_s + 0.5);
  EXPECT_LE(r.stats.total_time_s, elapsed + 1e-6);
}

TEST(AssemblyPlanner, UnreachableGoalFails) {
  AssemblyPlanRequest req = requestFor(1);
  Pose goal = planner().defaultAssemblyGoal("right");
  goal.translation() = Eigen::Vector3d(2.0, 0.0, 1.2);
  req.T_world_assembly_goal = goal;
  expectInfeasible(req, "goal", PlanFailure::GoalOutOfReach);
}

TEST(AssemblyPlanner, GoalInsideTorsoOrTableFails) {
  for (const Eigen::Vector3d& p : {Eigen::Vector3d(-0.1, 0.0, 1.3), Eigen::Vector3d(0.35, 0.0, 0.98)}) {
    SCOPED_TRACE(p.transpose());
    AssemblyPlanRequest req = requestFor(1);
    Pose goal = planner().defaultAssemblyGoal("right");
    goal.translation() = p;
    req.T_world_assembly_goal = goal;
    expectInfeasible(req, "goal", PlanFailure::GoalOutOfReach);
  }
}

TEST(AssemblyPlanner, PartOutOfReachAtItsInitialPoseFails) {
  {
    AssemblyPlanRequest req = requestFor(1);
    req.T_world_mating_initial.translation() += Eigen::Vector3d(1.5, 0.0, 0.0);  // far beyond the table
    expectInfeasible(req, "initial", PlanFailure::PartOutOfReach);
    AssemblyPlannerOptions opt;
    const AssemblyPlanResult r = planner().plan(req, opt);
    EXPECT_NE(r.failure_reason.find(manifold().mating.name), std::string::npos) << r.failure_reason;
  }
  {
    AssemblyPlanRequest req = requestFor(1);
    req.T_world_assembly_initial.translation() += Eigen::Vector3d(0.0, 0.0, -0.6);  // under the table
    expectInfeasible(req, "initial", PlanFailure::PartOutOfReach);
  }
}

TEST(AssemblyPlanner, BadOptionsThrowNamingTheOption) {
  struct Case {
    std::string name;
    std::function<void(AssemblyPlannerOptions&)> set;
  };
  const std::vector<Case> cases{
      {"time_budget_s", [](AssemblyPlannerOptions& o) { o.time_budget_s = 0.0; }},
      {"time_budget_s", [](AssemblyPlannerOptions& o) { o.time_budget_s = std::nan(""); }},
      {"perpendicular_tolerance_rad", [](AssemblyPlannerOptions& o) { o.perpendicular_tolerance_rad = 1.0; }},
      {"mating_arm", [](AssemblyPlannerOptions& o) { o.mating_arm = "middle"; }},
      {"graph_grasps", [](AssemblyPlannerOptions& o) { o.graph_grasps = 0; }},
      {"handover_poses", [](AssemblyPlannerOptions& o) { o.handover_poses = -1; }},
      {"placement_positions", [](AssemblyPlannerOptions& o) { o.placement_positions = 100; }},
      {"max_placements", [](AssemblyPlannerOptions& o) { o.max_placements = -2; }},
      {"approach_distance_m", [](AssemblyPlannerOptions& o) { o.approach_distance_m = 0.0; }},
      {"lift_distance_m", [](AssemblyPlannerOptions& o) { o.lift_distance_m = 1.0; }},
      {"staging_offset_m", [](AssemblyPlannerOptions& o) { o.staging_offset_m = -0.1; }},
      {"linear_speed_mps", [](AssemblyPlannerOptions& o) { o.linear_speed_mps = 0.0; }},
      {"velocity_scale", [](AssemblyPlannerOptions& o) { o.velocity_scale = 1.5; }},
      {"acceleration_scale", [](AssemblyPlannerOptions& o) { o.acceleration_scale = 0.0; }},
      {"max_acceleration", [](AssemblyPlannerOptions& o) { o.max_acceleration = -1.0; }},
      {"gripper_force_n", [](AssemblyPlannerOptions& o) { o.gripper_force_n = 1.0; }},
      {"max_rebuilds", [](AssemblyPlannerOptions& o) { o.max_rebuilds = -1; }},
      {"rrt.time_budget_s", [](AssemblyPlannerOptions& o) { o.rrt.time_budget_s = 0.0; }},
      {"rrt.range_rad", [](AssemblyPlannerOptions& o) { o.rrt.range_rad = -0.1; }},
  };
  EXPECT_NO_THROW(checkOptions(AssemblyPlannerOptions{}));
  const AssemblyPlanRequest req = requestFor(1);
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    AssemblyPlannerOptions o;
    c.set(o);
    try {
      checkOptions(o);
      ADD_FAILURE() << "no exception";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(c.name), std::string::npos) << e.what();
    }
    EXPECT_THROW((void)planner().plan(req, o), std::invalid_argument);
  }
}

}  // namespace
}  // namespace twinsert::planning
