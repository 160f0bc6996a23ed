// Plan serialisation: JSON round trip without loss, and errors that name the field at fault.
#include <gtest/gtest.h>

#include "twinsert/planning/plan.hpp"

namespace twinsert::planning {
namespace {

Plan samplePlan() {
  Plan p;
  p.assembly = "manifold";
  p.mating_part = "manifold_mating";
  p.assembly_part = "manifold_assembly";
  p.mating_arm = "right";
  p.assembly_arm = "left";
  p.T_world_assembly_goal.translation() = Eigen::Vector3d(0.36, 0.0, 1.16);
  p.T_world_mating_preassembly.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  p.approach_distance_m = 0.005;
  p.insertion_depth_m = 0.012;
  ArmJointLimits lim;
  lim.lower = core::Joint6::Constant(-6.28);
  lim.upper = core::Joint6::Constant(6.28);
  lim.max_velocity = core::Joint6::Constant(3.14);
  lim.max_acceleration = core::Joint6::Constant(3.0);
  PlanStep m;
  m.kind = StepKind::JointMotion;
  m.arm = "left";
  m.stage = "mating: pick-up";
  m.label = "to above";
  core::Joint6 a = core::Joint6::Zero(), b = core::Joint6::Constant(0.5), c = core::Joint6::Constant(-0.2);
  m.trajectory = timeParameterize({a, b, c}, lim);
  m.duration_s = m.trajectory.duration();
  PlanStep l;
  l.kind = StepKind::LinearMove;
  l.arm = "right";
  l.linear.t = {0.0, 0.1, 0.25};
  l.linear.q = {a, b, c};
  PlanStep g;
  g.kind = StepKind::GripperClose;
  g.arm = "right";
  g.gripper_width_m = 0.02;
  g.gripper_force_n = 60.0;
  p.steps = {m, l, g};
  p.stages = {{"mating: pick-up", 1.0, 3}};
  return p;
}

TEST(PlanJson, RoundTripIsExact) {
  const Plan p = samplePlan();
  const nlohmann::json j = toJson(p);
  const Plan q = planFromJson(nlohmann::json::parse(j.dump()));
  // Everything but the poses is exact; poses go through a quaternion and back (1e-16 rounding).
  nlohmann::json a = toJson(q), b = j;
  for (auto* x : {&a, &b}) {
    x->erase("T_world_assembly_goal");
    x->erase("T_world_mating_preassembly");
  }
  EXPECT_EQ(a.dump(), b.dump());
  EXPECT_TRUE(q.T_world_assembly_goal.isApprox(p.T_world_assembly_goal, 1e-12));
  ASSERT_EQ(q.steps.size(), 3u);
  for (double t : {0.0, 0.3, 0.77, 1.5}) {
    EXPECT_TRUE(q.steps[0].positionAt(t).isApprox(p.steps[0].positionAt(t), 1e-15)) << t;
  }
  EXPECT_TRUE(q.steps[1].positionAt(0.05).isApprox(core::Joint6::Constant(0.25)));
  EXPECT_TRUE(q.T_world_mating_preassembly.isApprox(p.T_world_mating_preassembly, 1e-12));
}

TEST(PlanJson, ErrorsNameTheField) {
  nlohmann::json j = toJson(samplePlan());
  j["steps"][1]["path"]["t"][2] = 0.05;
  try {
    planFromJson(j);
    FAIL() << "accepted decreasing times";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("plan.steps[1].path.t[2]"), std::string::npos) << e.what();
  }
  j = toJson(samplePlan());
  j["steps"][0]["arm"] = "middle";
  EXPECT_THROW(planFromJson(j), std::invalid_argument);
  j = toJson(samplePlan());
  j["steps"][2]["kind"] = "teleport";
  try {
    planFromJson(j);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("teleport"), std::string::npos) << e.what();
  }
  j = toJson(samplePlan());
  j["steps"][0]["trajectory"]["segments"][1]["q_from"][0] = 9.0;  // not where segment 0 ends
  EXPECT_THROW(planFromJson(j), std::invalid_argument);
  j = toJson(samplePlan());
  j.erase("mating_arm");
  EXPECT_THROW(planFromJson(j), std::invalid_argument);
}

}  // namespace
}  // namespace twinsert::planning
