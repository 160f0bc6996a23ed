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
#include <tuple>

#include "feature_contact.hpp"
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
// The feature model's hole-edge contacts give more (rj45 misaligned: 0.14 mm; docs/twin.md, limits).
constexpr double kMaxPenetrationFeatures = 2e-4;
constexpr double kMaxAlignedForce = 20.0;

// World-axis bounds of a part at T_world_part.
Eigen::AlignedBox3d worldBounds(const core::PartModel& m, const Pose& T_world_part) {
  Eigen::AlignedBox3d box;
  for (const auto& g : m.compound)
    for (const auto& p : detail::pieceHullPoints(g)) box.extend(T_world_part * p);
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

// Every assembly on the compound reference model (the default) and on the feature contact model.
class TwinAssembly : public ::testing::TestWithParam<std::tuple<std::string, ContactModel>> {
 protected:
  static const std::string& name() { return std::get<0>(GetParam()); }
  static TwinConfig config() {
    TwinConfig c;
    c.contact_model = std::get<1>(GetParam());
    return c;
  }
  static double maxPenetration() {
    return std::get<1>(GetParam()) == ContactModel::Features ? kMaxPenetrationFeatures : kMaxPenetration;
  }
  static const char* modelName() { return std::get<1>(GetParam()) == ContactModel::Features ? "features" : "compound"; }
};

TEST_P(TwinAssembly, AlignedInsertionReachesFullDepthWithLowForce) {
  AssemblyScene s(name(), Eigen::Vector3d::Zero(), config());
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
      "[figures] %s %s aligned: gap %.3f mm of depth %.1f mm (tol %.2f), lateral %.3f mm (tol %.2f), angle %.3f deg "
      "(tol %.2f), peak axial %.2f N, final %.2f N, max penetration %.4f mm, %zu+%zu pieces, sim %.1f s\n",
      name().c_str(), modelName(), e.gap * 1e3, depth * 1e3, tol.axial * 1e3, e.lateral * 1e3, tol.lateral * 1e3,
      e.angle * 180 / std::numbers::pi, tol.angle * 180 / std::numbers::pi, peak, s.axialForce(),
      s.cell->maxPenetrationSinceReset() * 1e3, s.model.mating.compound.size(), s.model.assembly.compound.size(),
      s.cell->time());
  EXPECT_TRUE(done);
  EXPECT_LT(std::abs(e.gap), tol.axial);
  EXPECT_LT(e.lateral, tol.lateral);
  EXPECT_LT(e.angle, tol.angle);
  EXPECT_LT(peak, kMaxAlignedForce);
  EXPECT_LT(s.cell->maxPenetrationSinceReset(), maxPenetration());
}

TEST_P(TwinAssembly, MisalignedPartDoesNotEnterAndForceRisesToThePush) {
  const core::AssemblyModel m = core::loadAssembly(std::string(TWINSERT_ASSETS_DIR "/parts/") + name());
  // Beyond the capture range: the widest clearance on both sides plus the largest chamfer pair,
  // along world x (the TCP's shear axis).
  const double offset = m.max_diametral_clearance + largestPairChamfer(m);
  const Eigen::Vector3d off(offset, 0.0, 0.0);
  AssemblyScene s(name(), off, config());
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
      "[figures] %s %s misaligned by %.2f mm: gap %.3f mm (depth %.1f mm), force %.2f N of %.1f N, "
      "max penetration %.4f mm (%.4f mm at the end), sim %.1f s\n",
      name().c_str(), modelName(), offset * 1e3, e.gap * 1e3, depth * 1e3, measured, f_cmd,
      s.cell->maxPenetrationSinceReset() * 1e3, s.cell->currentMaxPenetration() * 1e3, s.cell->time());
  // On the rim, not in: it may sink into an entry chamfer it overhangs (pins on bore chamfers).
  EXPECT_GT(e.gap, depth - largestChamfer(s.model));
  EXPECT_NEAR(measured, f_cmd, 0.05 * f_cmd);
  EXPECT_GT(s.cell->contactNormalForce(s.model.mating.name, s.model.assembly.name), 0.9 * f_cmd);
  EXPECT_LT(s.cell->maxPenetrationSinceReset(), maxPenetration());
}

// Side by side, feature model against the compound reference: the aligned stroke of every
// assembly, to 0.5 mm short of the seat, gives the same depth and force curves. Both slide freely
// through the clearance: a feature model that made contact where the true solids do not (a wrong
// distance, a tile, a rim filter) would show as force here.
TEST(TwinAssemblySideBySide, AlignedInsertionCurvesAgreeWithTheReferenceModel) {
  for (const std::string& name : core::listAssemblies(TWINSERT_ASSETS_DIR "/parts")) {
    std::vector<std::vector<std::pair<double, double>>> curves;  // per model: (depth, axial force) per cycle
    for (const ContactModel model : {ContactModel::Features, ContactModel::Compound}) {
      TwinConfig cfg;
      cfg.contact_model = model;
      AssemblyScene s(name, Eigen::Vector3d::Zero(), cfg);
      ASSERT_EQ(s.grasp(), core::GripperStatus::StoppedOnObjectClosing) << name;
      s.drv->hold(0.1);
      s.drv->zeroSensor();
      const double depth = s.model.insertion_depth;
      s.drv->moveTo(s.tcpAtGap(depth + 0.0005), 0.02);
      auto& curve = curves.emplace_back();
      s.drv->moveTo(s.tcpAtGap(0.0005), 0.015, [&] {
        curve.emplace_back(depth - s.error().gap, s.axialForce());
        return false;
      });
    }
    ASSERT_EQ(curves[0].size(), curves[1].size()) << name;
    double worst_depth = 0.0, worst_force = 0.0;
    for (size_t i = 0; i < curves[0].size(); ++i) {
      worst_depth = std::max(worst_depth, std::abs(curves[0][i].first - curves[1][i].first));
      worst_force = std::max(worst_force, std::abs(curves[0][i].second - curves[1][i].second));
    }
    std::printf(
        "[figures] %s aligned stroke, features vs compound: depth within %.4f mm, axial force within %.3f N over %zu "
        "cycles\n",
        name.c_str(), worst_depth * 1e3, worst_force, curves[0].size());
    EXPECT_LT(worst_depth, 1e-4) << name;
    EXPECT_LT(worst_force, 1.0) << name;
  }
}

// The vacuum tube (6.0 mm in 6.2 mm) pressed sideways at half depth rests with its axis the true
// radial clearance, 0.1 mm, off the bore's, plus the wall penetration the contact allows. The
// reference's 32 staves are chords 15 µm inside the circle, rounded by their margins. The feature
// model's peg-side-on-rim contact (a hole edge sampled against the peg) is softer than its tip
// contacts (docs/twin.md, "Contact models", limits): the bound here is what it does now.
TEST(TwinAssemblySideBySide, RoundPegPressedOnItsWallSitsAtTheClearance) {
  for (const ContactModel model : {ContactModel::Features, ContactModel::Compound}) {
    TwinConfig cfg;
    cfg.contact_model = model;
    AssemblyScene s("vacuum_tube", Eigen::Vector3d::Zero(), cfg);
    ASSERT_EQ(s.grasp(), core::GripperStatus::StoppedOnObjectClosing);
    s.drv->hold(0.1);
    const double depth = s.model.insertion_depth;
    s.drv->moveTo(s.tcpAtGap(depth + 0.0005), 0.02);
    s.drv->moveTo(s.tcpAtGap(0.5 * depth), 0.01);
    // 0.25 mm sideways: the grasp's shear spring presses the tube on the wall with a few newtons.
    s.drv->moveTo(s.tcpAtGap(0.5 * depth, Eigen::Vector3d(0.00025, 0.0, 0.0)), 0.002);
    s.drv->hold(0.5);
    s.cell->resetMaxPenetration();
    s.drv->hold(0.3);
    // The tube's axis against the bore's, at the bore's entry and at the tube's tip.
    const core::PartFeature* tube = s.model.mating.feature("tube");
    const core::PartFeature* bore = s.model.assembly.feature("bore");
    ASSERT_TRUE(tube && bore);
    const Pose T_bore_tube = (s.cell->truePartPose(s.fixed) * bore->T_part_feature).inverse() *
                             (s.cell->truePartPose(s.moving) * tube->T_part_feature);
    double worst = 0.0;
    for (const double z_tube : {tube->entry, tube->entry - 0.5 * depth}) {
      const Eigen::Vector3d p = T_bore_tube * Eigen::Vector3d(0.0, 0.0, z_tube);
      worst = std::max(worst, p.head<2>().norm());
    }
    const double clearance = 0.5 * (bore->dimensions.at("diameter") - tube->dimensions.at("diameter"));
    const double force = s.cell->contactNormalForce(s.model.mating.name, s.model.assembly.name);
    std::printf(
        "[figures] vacuum tube pressed on its wall (%s): axis %.4f mm off (radial clearance %.4f mm), "
        "penetration %.4f mm in the steady push, %.2f N on the wall\n",
        model == ContactModel::Features ? "features" : "compound", worst * 1e3, clearance * 1e3,
        s.cell->maxPenetrationSinceReset() * 1e3, force);
    EXPECT_GT(force, 1.0);
    const double allowed = model == ContactModel::Features ? 6e-5 : 2.5e-5;
    EXPECT_GT(worst, clearance - 2e-5);
    EXPECT_LT(worst, clearance + allowed);
    EXPECT_LT(s.cell->maxPenetrationSinceReset(), allowed);
  }
}

// A tilted round peg wedges in two-point contact where the geometry says: the tube tilted by theta
// touches both sides of the bore once it is about l = (D - d cos theta) / sin theta deep (Whitney's
// two-point contact; the chamfers and the walls' compliance shift it), the tip on one wall and the
// bore's rim on the other, their normals opposed. On the reference model: the feature model's rim
// contact gives way instead (docs/twin.md, "Contact models", limits).
TEST(TwinAssemblySideBySide, TiltedPegMakesTwoPointContactNearTheGeometricDepth) {
  const double theta = 1.5 * std::numbers::pi / 180.0;
  TwinConfig cfg;
  cfg.contact_model = ContactModel::Compound;
  AssemblyScene s("vacuum_tube", Eigen::Vector3d::Zero(), cfg);
  ASSERT_EQ(s.grasp(), core::GripperStatus::StoppedOnObjectClosing);
  s.drv->hold(0.1);
  const core::PartFeature* tube = s.model.mating.feature("tube");
  const core::PartFeature* bore = s.model.assembly.feature("bore");
  ASSERT_TRUE(tube && bore);
  const double D = bore->dimensions.at("diameter"), d = tube->dimensions.at("diameter");
  const double depth = s.model.insertion_depth;
  // Tilted about world x through the tip centre of the tube as it would sit aligned.
  auto tilted = [&](double gap) {
    const Pose aligned = s.tcpAtGap(gap);
    const Eigen::Vector3d entry = (s.cell->truePartPose(s.fixed) * bore->T_part_feature).translation();
    const Eigen::Vector3d tip = entry - s.dir_world * (gap - depth);
    const Eigen::Matrix3d R = Eigen::AngleAxisd(theta, Eigen::Vector3d::UnitX()).toRotationMatrix();
    Pose T = aligned;
    T.linear() = R * aligned.linear();
    T.translation() = tip + R * (aligned.translation() - tip);
    return T;
  };
  s.drv->moveTo(tilted(depth + 0.0005), 0.02);
  double two_point_depth = -1.0, tilt = theta;
  s.drv->moveTo(tilted(0.0), 0.002, [&] {
    Eigen::Vector3d first = Eigen::Vector3d::Zero();
    for (const ContactInfo& c : s.cell->contacts()) {
      if (c.normal_force_n < 0.05) continue;
      const Eigen::Vector3d lateral = c.normal_on_b_world - c.normal_on_b_world.dot(s.dir_world) * s.dir_world;
      if (lateral.norm() < 0.5) continue;
      if (first.isZero()) {
        first = lateral.normalized();
      } else if (first.dot(lateral.normalized()) < -0.9) {
        two_point_depth = depth - s.error().gap;
        tilt = s.error().angle;
        return true;
      }
    }
    return false;
  });
  // At the tilt the tube really has then (the grasp's rotational compliance gives a little). The
  // contacts are the bore's chamfer foot and the tube's chamfer top: l is the axial distance between
  // them. l changes by 1 / sin(theta), 38 mm per mm of clearance: the depth measures the clearance the
  // walls really leave, D_eff = d cos(theta) + l sin(theta).
  const double chamfers = bore->chamfer + tube->chamfer;
  const double expected = (D - d * std::cos(tilt)) / std::sin(tilt) + chamfers;
  const double D_eff = d * std::cos(tilt) + (two_point_depth - chamfers) * std::sin(tilt);
  std::printf(
      "[figures] tube commanded %.2f deg, tilted %.3f deg: two-point contact at %.3f mm deep (geometry %.3f mm): "
      "the walls leave %.4f mm of the bore's %.4f mm\n",
      theta * 180 / std::numbers::pi, tilt * 180 / std::numbers::pi, two_point_depth * 1e3, expected * 1e3, D_eff * 1e3,
      D * 1e3);
  ASSERT_GT(two_point_depth, 0.0) << "no two-point contact before full depth";
  EXPECT_NEAR(D_eff, D, 6e-5);
}

INSTANTIATE_TEST_SUITE_P(PartLibrary, TwinAssembly,
                         ::testing::Combine(::testing::ValuesIn(core::listAssemblies(TWINSERT_ASSETS_DIR "/parts")),
                                            ::testing::Values(ContactModel::Features, ContactModel::Compound)),
                         [](const ::testing::TestParamInfo<TwinAssembly::ParamType>& i) {
                           return std::get<0>(i.param) +
                                  (std::get<1>(i.param) == ContactModel::Features ? "_features" : "_compound");
                         });

}  // namespace
}  // namespace twinsert::twin
