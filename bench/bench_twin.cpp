// Bullet twin throughput: one control cycle (8 physics steps at 1 kHz for the CB3 125 Hz period)
// per iteration. Counter real_time_factor = simulated seconds per wall-clock second.
// Goal (issue 4): ≥ 20× real time on one core during contact.
#include <benchmark/benchmark.h>

#include "twin_test_util.hpp"
#include "twinsert/core/part_model.hpp"
#include "twinsert/twin/builtin_parts.hpp"
#include "twinsert/twin/insertion_scene.hpp"
#include "twinsert/twin/part_spec.hpp"

namespace {

using twinsert::core::Pose;
using twinsert::twin::ContactModel;
using twinsert::twin::SquarePegHole;
using twinsert::twin::TwinCell;
using twinsert::twin::TwinConfig;
using twinsert::twin::testing::ArmDriver;
using twinsert::twin::testing::downPose;

// Argument "compound" 0: the feature contact model; 1: the compound reference model (the default).
TwinConfig configFor(const benchmark::State& state) {
  TwinConfig c;
  c.contact_model = state.range(0) == 0 ? ContactModel::Features : ContactModel::Compound;
  return c;
}

void reportRealTimeFactor(benchmark::State& state, double period) {
  state.counters["real_time_factor"] =
      benchmark::Counter(static_cast<double>(state.iterations()) * period, benchmark::Counter::kIsRate);
}

// The timed loop of the contact benchmarks: a slow ±0.5 mm stroke along `axis` (world) about the
// TCP's present pose keeps the held part's contacts sliding.
void strokeAlong(benchmark::State& state, ArmDriver& drv, const Eigen::Vector3d& axis) {
  const Pose base = drv.kinematics().tcpInWorld(drv.commanded());
  long i = 0;
  for (auto _ : state) {
    Pose T = base;
    T.translation() += axis * (0.0005 * std::sin(static_cast<double>(i++) * 0.05));
    drv.servo(drv.solve(T, drv.commanded()));
  }
}

void BM_TwinStep_Idle(benchmark::State& state) {
  TwinCell cell(twinsert::twin::testing::loadTestCell());
  for (auto _ : state) cell.waitForNextCycle();
  reportRealTimeFactor(state, cell.controlPeriod());
}
BENCHMARK(BM_TwinStep_Idle)->Unit(benchmark::kMicrosecond);

// Both arms hold a part; the right one presses its peg into the hole against a wall (lateral
// offset inside the clearance), so contacts and the grasp constraint are live every step.
void BM_TwinStep_Insertion(benchmark::State& state) {
  TwinCell cell(twinsert::twin::testing::loadTestCell());
  const double z0 = cell.cellDescription().table.topHeight();
  SquarePegHole d;
  d.peg_length = 0.05;
  d.hole_depth = 0.015;
  const Eigen::Vector3d peg_xy(0.30, -0.30, 0.0), hole_xy(0.36, -0.24, 0.0), box_xy(0.30, 0.30, 0.0);
  const int peg =
      cell.addPart(twinsert::twin::makeSquarePeg("peg", d), Pose(Eigen::Translation3d(peg_xy.x(), peg_xy.y(), z0)));
  cell.addPart(twinsert::twin::makeSquareHoleBlock("block", d),
               Pose(Eigen::Translation3d(hole_xy.x(), hole_xy.y(), z0)));
  cell.addPart(twinsert::twin::makeBoxPart("box", {0.02, 0.02, 0.04}, 0.05),
               Pose(Eigen::Translation3d(box_xy.x(), box_xy.y(), z0 + 0.02)));
  const double grasp_h = 0.042;
  std::vector<std::unique_ptr<ArmDriver>> drivers;
  for (const char* name : {"left", "right"}) {
    const int arm = cell.armIndex(name);
    const auto& desc = cell.cellDescription().arm(name);
    const Eigen::Vector3d xy = arm == cell.armIndex("right") ? peg_xy : box_xy;
    ArmDriver probe(cell, arm, desc);
    cell.resetArm(arm, probe.solve(downPose(xy + Eigen::Vector3d(0, 0, z0 + grasp_h + 0.05)), desc.home_q));
    drivers.push_back(std::make_unique<ArmDriver>(cell, arm, desc));
    ArmDriver& drv = *drivers.back();
    drv.gripper(0.03, 0.1);
    drv.moveTo(downPose(xy + Eigen::Vector3d(0, 0, z0 + grasp_h)), 0.05);
    drv.gripper(0.0, 0.05, 60.0);
    drv.moveTo(downPose(xy + Eigen::Vector3d(0, 0, z0 + grasp_h + 0.04)), 0.05);
  }
  ArmDriver& right = *drivers[1];
  const double top = z0 + d.blockHeight();
  right.moveTo(downPose(hole_xy + Eigen::Vector3d(0, 0, top + 0.005 + grasp_h)), 0.05);
  // Halfway in, then 0.4 mm sideways: the peg rubs a wall (clearance 0.5 mm).
  right.moveTo(downPose(hole_xy + Eigen::Vector3d(0, 0, top - 0.007 + grasp_h)), 0.01);
  right.moveTo(downPose(hole_xy + Eigen::Vector3d(0.0008, 0, top - 0.007 + grasp_h)), 0.005);
  if (!cell.heldPart(right.arm()) || cell.contactNormalForce("peg", "block") <= 0.0) {
    state.SkipWithError("set-up failed: the peg is not held in contact with the block");
    return;
  }
  strokeAlong(state, right, Eigen::Vector3d::UnitZ());
  benchmark::DoNotOptimize(cell.truePartPose(peg));
  state.counters["contacts"] = static_cast<double>(cell.contacts().size());
  reportRealTimeFactor(state, cell.controlPeriod());
}
BENCHMARK(BM_TwinStep_Insertion)->Unit(benchmark::kMicrosecond);

// The right arm holds the manifold connector (16 pieces) half inserted into its counterpart (352
// pieces), pressed 0.05 mm sideways against the pegs' walls (0.1 mm radial clearance), with a slow
// axial stroke so the contacts slide.
void BM_TwinStep_ManifoldInsertion(benchmark::State& state) {
  const twinsert::core::AssemblyModel m = twinsert::core::loadAssembly(TWINSERT_ASSETS_DIR "/parts/manifold");
  TwinCell cell(twinsert::twin::testing::loadTestCell(), configFor(state));
  const int arm = cell.armIndex("right");
  const auto& desc = cell.cellDescription().arm("right");
  Pose T_world_assembly(Eigen::Translation3d(0.36, -0.24, cell.cellDescription().table.topHeight()));
  cell.addPart(twinsert::twin::partSpecFromModel(m.assembly, true), T_world_assembly);
  // Grasp across the 38 mm side, TCP 20 mm above the mating plate's top when assembled.
  const Pose T_world_full = T_world_assembly * m.T_assembly_mating;
  const Pose T_world_tcp_full = downPose(T_world_full.translation() + Eigen::Vector3d(0, 0, 0.020));
  const Pose T_tcp_part = T_world_tcp_full.inverse() * T_world_full;
  auto tcpAt = [&](double gap, double side) {
    Pose T = T_world_tcp_full;
    T.translation() += Eigen::Vector3d(side, 0.0, gap);
    return T;
  };
  ArmDriver probe(cell, arm, desc);
  cell.resetArm(arm, probe.solve(tcpAt(m.pre_assembly_offset, 0.0), desc.home_q));
  ArmDriver drv(cell, arm, desc);
  drv.gripper(0.0386, 0.15);
  const int part = cell.addPart(twinsert::twin::partSpecFromModel(m.mating, false), cell.trueTcpPose(arm) * T_tcp_part);
  drv.gripper(0.0, 0.15, 60.0, 0.5);
  drv.moveTo(tcpAt(0.5 * m.insertion_depth, 0.0), 0.02);
  drv.moveTo(tcpAt(0.5 * m.insertion_depth, 0.00005), 0.005);
  drv.hold(0.1);
  if (!cell.heldPart(arm) || cell.contactNormalForce(m.mating.name, m.assembly.name) <= 0.0) {
    state.SkipWithError("set-up failed: the connector is not held in contact with its counterpart");
    return;
  }
  strokeAlong(state, drv, Eigen::Vector3d::UnitZ());
  benchmark::DoNotOptimize(cell.truePartPose(part));
  state.counters["contacts"] = static_cast<double>(cell.contacts().size());
  reportRealTimeFactor(state, cell.controlPeriod());
}
BENCHMARK(BM_TwinStep_ManifoldInsertion)->ArgName("compound")->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

// The D-sub 25 plug (25 pins and the D shell, 70 pieces) half inserted into its socket (445
// pieces), from the insertion scene the trials use, moved sideways until it presses a wall (0.15 mm
// radial clearance of the shell, 0.1 mm of the pins), with the same slow axial stroke.
void BM_TwinStep_Dsub25Insertion(benchmark::State& state) {
  const twinsert::core::AssemblyModel m = twinsert::core::loadAssembly(TWINSERT_ASSETS_DIR "/parts/dsub25");
  TwinCell cell(twinsert::twin::testing::loadTestCell(), configFor(state));
  const twinsert::twin::InsertionTask task = twinsert::twin::taskFromAssembly(cell.cellDescription(), m);
  const twinsert::twin::InsertionScene scene = twinsert::twin::setUpInsertionScene(cell, task, {});
  ArmDriver drv(cell, scene.arm, cell.cellDescription().arm(task.arm));
  const Eigen::Vector3d down = task.insertionDirectionWorld();
  const Eigen::Vector3d side = down.unitOrthogonal();
  Pose half = task.preAssemblyTcpPose();
  half.translation() += down * (task.approachDistance() + 0.5 * task.insertion_depth_m);
  drv.moveTo(half, 0.02);
  // Sideways in 0.05 mm steps until the plug presses a wall (where depends on the grasp's settling).
  for (int k = 0; k < 8 && cell.contactNormalForce(m.mating.name, m.assembly.name) <= 0.0; ++k) {
    half.translation() += side * 0.00005;
    drv.moveTo(half, 0.005);
    drv.hold(0.1);
  }
  if (!cell.heldPart(scene.arm) || cell.contactNormalForce(m.mating.name, m.assembly.name) <= 0.0) {
    state.SkipWithError("set-up failed: the plug is not held in contact with its socket");
    return;
  }
  strokeAlong(state, drv, -down);
  state.counters["contacts"] = static_cast<double>(cell.contacts().size());
  reportRealTimeFactor(state, cell.controlPeriod());
}
BENCHMARK(BM_TwinStep_Dsub25Insertion)->ArgName("compound")->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
