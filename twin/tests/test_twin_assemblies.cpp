// Insertion validation of the twin on the part library's assemblies (assets/parts): for each, the
// assembly part is fixed on the table in front of the right arm, the mating part is held in the
// gripper, and a straight force-guarded move along the insertion axis inserts it (aligned) or lands
// it beside the entry (misaligned). Ground truth is the relative pose of the two parts against
// T_assembly_mating. Figures are printed so the report can quote them.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <limits>
#include <numbers>

#include "twin_test_util.hpp"
#include "twinsert/core/part_model.hpp"
#include "twinsert/twin/insertion_scene.hpp"
#include "twinsert/twin/part_spec.hpp"

namespace twinsert::twin {
namespace {

using core::Pose;
using testing::ArmDriver;
using testing::loadTestCell;

constexpr double kMaxPenetration = 1e-4;  // 0.1 mm
constexpr double kMaxAlignedForce = 20.0;

// Vertices of a collision piece in its owner's frame (enough to bound it; cylinders by their
// bounding box).
std::vector<Eigen::Vector3d> pieceVertices(const core::CollisionGeometry& g) {
  std::vector<Eigen::Vector3d> local;
  switch (g.type) {
    case core::GeometryType::ConvexHull:
      local = g.hull_points;
      break;
    case core::GeometryType::Mesh:
      if (g.mesh) local.assign(g.mesh->vertices.begin(), g.mesh->vertices.end());
      break;
    default: {
      const Eigen::Vector3d half =
          g.type == core::GeometryType::Box
              ? Eigen::Vector3d(0.5 * g.box_size)
              : Eigen::Vector3d(g.radius, g.radius, g.type == core::GeometryType::Sphere ? g.radius : 0.5 * g.length);
      for (int i = 0; i < 8; ++i)
        local.emplace_back((i & 1 ? 1 : -1) * half.x(), (i & 2 ? 1 : -1) * half.y(), (i & 4 ? 1 : -1) * half.z());
    }
  }
  for (auto& p : local) p = g.T_link_geometry * p;
  return local;
}

// World-axis bounds of a part at T_world_part.
Eigen::AlignedBox3d worldBounds(const core::PartModel& m, const Pose& T_world_part) {
  Eigen::AlignedBox3d box;
  for (const auto& g : m.compound)
    for (const auto& p : pieceVertices(g)) box.extend(T_world_part * p);
  return box;
}

// How far the mating part is from full insertion, in the assembly frame.
struct InsertionError {
  double gap = 0.0;  // remaining travel along the insertion direction (negative: past full depth)
  double lateral = 0.0;
  double angle = 0.0;
};

struct AssemblyScene {
  core::AssemblyModel model;
  std::unique_ptr<TwinCell> cell;
  std::unique_ptr<ArmDriver> drv;
  int arm = -1, fixed = -1, moving = -1;
  Pose T_world_assembly = Pose::Identity();
  Pose T_tcp_part = Pose::Identity();  // the grasp the scene is built with
  Eigen::Vector3d dir_world = -Eigen::Vector3d::UnitZ();
  double grip_width = 0.0;

  // Fixed part on the table at xy, the TCP at the pre-assembly pose shifted by `offset` (world,
  // orthogonal to the insertion axis), the mating part grasped there.
  AssemblyScene(const std::string& name, const Eigen::Vector3d& offset, const TwinConfig& cfg = {}) {
    model = core::loadAssembly(std::string(TWINSERT_ASSETS_DIR "/parts/") + name);
    cell = std::make_unique<TwinCell>(loadTestCell(), cfg);
    arm = cell->armIndex("right");
    const core::ArmDescription& desc = cell->cellDescription().arm("right");
    const double z0 = cell->cellDescription().table.topHeight();
    // Insertion straight down: turn the assembly frame so its insertion direction is world −z.
    T_world_assembly.linear() =
        Eigen::Quaterniond::FromTwoVectors(model.insertion_direction, -Eigen::Vector3d::UnitZ()).toRotationMatrix();
    const Eigen::AlignedBox3d fixed_box = worldBounds(model.assembly, T_world_assembly);
    T_world_assembly.translation() = Eigen::Vector3d(0.36, -0.24, z0 - fixed_box.min().z());
    fixed = cell->addPart(partSpecFromModel(model.assembly, true), T_world_assembly);

    // The grasp: fingers across the narrow side, pads as low as they can go while staying clear of
    // the counterpart's top when fully inserted, below the palm.
    const Pose T_world_full = T_world_assembly * model.T_assembly_mating;
    const Eigen::AlignedBox3d part = worldBounds(model.mating, T_world_full);
    const Eigen::AlignedBox3d counter = worldBounds(model.assembly, T_world_assembly);
    const bool close_along_x = part.sizes().x() < part.sizes().y();
    grip_width = close_along_x ? part.sizes().x() : part.sizes().y();
    const HandReach hand = handReach(desc);
    const double pad = hand.finger_tip_m, palm = hand.palm_gap_m;
    double tcp_z = counter.max().z() + 0.0015 + pad;
    tcp_z = std::max(tcp_z, part.max().z() - palm + 0.001);
    pad_overlap = part.max().z() - (tcp_z - pad);
    Pose T_world_tcp = testing::downPose(Eigen::Vector3d(part.center().x(), part.center().y(), tcp_z));
    // downPose closes along world y; turn it a quarter about the approach axis to close along x.
    if (close_along_x)
      T_world_tcp.linear() = Eigen::AngleAxisd(0.5 * std::numbers::pi, Eigen::Vector3d::UnitZ()) * T_world_tcp.linear();
    T_tcp_part = T_world_tcp.inverse() * T_world_full;

    const Pose T_world_pre = T_world_assembly * model.preAssemblyPose();
    Pose T_tcp_pre = T_world_pre * T_tcp_part.inverse();
    T_tcp_pre.translation() += offset;
    ArmDriver probe(*cell, arm, desc);
    q_pre = probe.solve(T_tcp_pre, desc.home_q);  // throws when out of reach
    q_full = probe.solve(T_world_full * T_tcp_part.inverse(), q_pre);
    cell->resetArm(arm, q_pre);
    drv = std::make_unique<ArmDriver>(*cell, arm, desc);
  }

  // Opens just wider than the part, puts the part between the pads and closes: the grasp forms
  // where the part is when both pads touch it (it falls for a few milliseconds before that).
  core::GripperStatus grasp() {
    drv->gripper(grip_width + 0.0006, 0.15);
    moving = cell->addPart(partSpecFromModel(model.mating, false), cell->trueTcpPose(arm) * T_tcp_part);
    return drv->gripper(0.0, 0.15, 60.0, 0.5);
  }

  InsertionError error() const {
    const Pose rel = cell->truePartPose(fixed).inverse() * cell->truePartPose(moving);
    const Eigen::Vector3d d = rel.translation() - model.T_assembly_mating.translation();
    const Eigen::Vector3d& u = model.insertion_direction;
    InsertionError e;
    e.gap = -d.dot(u);
    e.lateral = (d - d.dot(u) * u).norm();
    e.angle = Eigen::AngleAxisd(model.T_assembly_mating.linear().transpose() * rel.linear()).angle();
    return e;
  }

  // Wrist force in world axes from the sensor and the robot's kinematics; axial: the push back
  // against the insertion direction.
  Eigen::Vector3d forceWorld() const {
    const core::ArmState s = cell->read(arm);
    const core::ArmDescription& d = cell->cellDescription().arm("right");
    const Pose T_world_sensor = s.T_world_tcp * d.T_flange_tcp.inverse() * d.T_flange_sensor;
    return T_world_sensor.linear() * s.wrench_sensor.head<3>();
  }
  double axialForce() const { return -forceWorld().dot(dir_world); }

  // The TCP pose that puts the part `gap` short of full insertion with the grasp it really has.
  Pose tcpAtGap(double gap, const Eigen::Vector3d& offset = Eigen::Vector3d::Zero()) const {
    const Pose actual_grasp = cell->trueTcpPose(arm).inverse() * cell->truePartPose(moving);
    Pose T = cell->truePartPose(fixed) * model.T_assembly_mating * actual_grasp.inverse();
    T.translation() += offset - gap * dir_world;
    return T;
  }

  // Admittance push along the insertion direction until the measured axial force holds at f_cmd;
  // returns its mean over the last 0.3 s.
  double push(double f_cmd, double seconds) {
    const double T = cell->controlPeriod();
    const double gain = 0.05 / cell->config().grasp.k[2];
    Pose target = drv->kinematics().tcpInWorld(drv->commanded());
    double sum = 0.0;
    int count = 0;
    const int n = static_cast<int>(seconds / T);
    for (int i = 0; i < n; ++i) {
      const double step = std::clamp(gain * (f_cmd - axialForce()), -0.002 * T, 0.002 * T);
      target.translation() += step * dir_world;
      drv->servo(drv->solve(target, drv->commanded()));
      if (i >= n - static_cast<int>(0.3 / T)) {
        sum += axialForce();
        ++count;
      }
    }
    return sum / count;
  }

  core::Joint6 q_pre, q_full;
  double pad_overlap = 0.0;
};

// Entry capture range: the chamfers of a pair add up (a chamfered peg on a chamfered hole).
double largestPairChamfer(const core::AssemblyModel& m) {
  double c = 0.0;
  for (const auto& p : m.pairs) {
    const core::PartFeature* a = m.mating.feature(p.mating_feature);
    const core::PartFeature* b = m.assembly.feature(p.assembly_feature);
    c = std::max(c, (a ? a->chamfer : 0.0) + (b ? b->chamfer : 0.0));
  }
  return c;
}

double largestChamfer(const core::AssemblyModel& m) {
  double c = 0.0;
  for (const auto* part : {&m.mating, &m.assembly})
    for (const auto& f : part->features) c = std::max(c, f.chamfer);
  return c;
}

class TwinAssembly : public ::testing::TestWithParam<std::string> {};

TEST_P(TwinAssembly, AlignedInsertionReachesFullDepthWithLowForce) {
  AssemblyScene s(GetParam(), Eigen::Vector3d::Zero());
  ASSERT_GT(s.pad_overlap, 0.002) << "pads cannot reach the part clear of the counterpart";
  ASSERT_EQ(s.grasp(), core::GripperStatus::StoppedOnObjectClosing);
  ASSERT_EQ(s.cell->heldPart(s.arm), std::optional<int>(s.moving));
  s.drv->hold(0.1);
  s.drv->zeroSensor();
  s.cell->resetMaxPenetration();
  const double depth = s.model.insertion_depth;
  // Free approach to 1 mm before first entry, then in to full depth and 0.1 mm beyond (pressing
  // home against the seat through the grasp compliance), guarded against a jam.
  s.drv->moveTo(s.tcpAtGap(depth + 0.0005), 0.02);
  double peak = 0.0;
  const bool done = s.drv->moveTo(s.tcpAtGap(-0.0001), 0.015, [&] {
    peak = std::max(peak, s.axialForce());
    return peak > 25.0;
  });
  s.drv->hold(0.15);  // the servo's lag (10 Hz bandwidth) runs out
  const InsertionError e = s.error();
  const core::SuccessTolerance& tol = s.model.mating.success_tolerance;
  std::printf(
      "[figures] %s aligned: gap %.3f mm of depth %.1f mm (tol %.2f), lateral %.3f mm (tol %.2f), angle %.3f deg "
      "(tol %.2f), peak axial %.2f N, final %.2f N, max penetration %.4f mm, %zu+%zu pieces, sim %.1f s\n",
      GetParam().c_str(), e.gap * 1e3, depth * 1e3, tol.axial * 1e3, e.lateral * 1e3, tol.lateral * 1e3,
      e.angle * 180 / std::numbers::pi, tol.angle * 180 / std::numbers::pi, peak, s.axialForce(),
      s.cell->maxPenetrationSinceReset() * 1e3, s.model.mating.compound.size(), s.model.assembly.compound.size(),
      s.cell->time());
  EXPECT_TRUE(done);
  EXPECT_LT(std::abs(e.gap), tol.axial);
  EXPECT_LT(e.lateral, tol.lateral);
  EXPECT_LT(e.angle, tol.angle);
  EXPECT_LT(peak, kMaxAlignedForce);
  EXPECT_LT(s.cell->maxPenetrationSinceReset(), kMaxPenetration);
}

TEST_P(TwinAssembly, MisalignedPartDoesNotEnterAndForceRisesToThePush) {
  const core::AssemblyModel m = core::loadAssembly(std::string(TWINSERT_ASSETS_DIR "/parts/") + GetParam());
  // Beyond the capture range: the widest clearance on both sides plus the largest chamfer pair,
  // along world x (the TCP's shear axis).
  const double offset = m.max_diametral_clearance + largestPairChamfer(m);
  const Eigen::Vector3d off(offset, 0.0, 0.0);
  AssemblyScene s(GetParam(), off);
  ASSERT_GT(s.pad_overlap, 0.002);
  ASSERT_EQ(s.grasp(), core::GripperStatus::StoppedOnObjectClosing);
  s.drv->hold(0.1);
  s.drv->zeroSensor();
  s.cell->resetMaxPenetration();
  const double depth = s.model.insertion_depth;
  s.drv->moveTo(s.tcpAtGap(depth + 0.0005, off), 0.02);
  s.drv->moveTo(s.tcpAtGap(depth - 0.003, off), 0.005, [&] { return s.axialForce() > 3.0; });
  const double f_cmd = 15.0;
  const double measured = s.push(f_cmd, 0.8);
  const InsertionError e = s.error();
  std::printf(
      "[figures] %s misaligned by %.2f mm: gap %.3f mm (depth %.1f mm), force %.2f N of %.1f N, "
      "max penetration %.4f mm, sim %.1f s\n",
      GetParam().c_str(), offset * 1e3, e.gap * 1e3, depth * 1e3, measured, f_cmd,
      s.cell->maxPenetrationSinceReset() * 1e3, s.cell->time());
  // On the rim, not in: it may sink into an entry chamfer it overhangs (pins on bore chamfers).
  EXPECT_GT(e.gap, depth - largestChamfer(s.model));
  EXPECT_NEAR(measured, f_cmd, 0.05 * f_cmd);
  EXPECT_GT(s.cell->contactNormalForce(s.model.mating.name, s.model.assembly.name), 0.9 * f_cmd);
  EXPECT_LT(s.cell->maxPenetrationSinceReset(), kMaxPenetration);
}

INSTANTIATE_TEST_SUITE_P(PartLibrary, TwinAssembly,
                         ::testing::ValuesIn(core::listAssemblies(TWINSERT_ASSETS_DIR "/parts")),
                         [](const ::testing::TestParamInfo<std::string>& i) { return i.param; });

}  // namespace
}  // namespace twinsert::twin
