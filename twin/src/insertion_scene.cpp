#include "twinsert/twin/insertion_scene.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "twinsert/twin/builtin_parts.hpp"
#include "twinsert/twin/part_spec.hpp"

namespace twinsert::twin {

using core::Pose;

Eigen::Vector3d InsertionTask::insertionDirectionWorld() const {
  return (T_world_assembly.linear() * insertion_direction_assembly).normalized();
}

Pose InsertionTask::preAssemblyTcpPose() const {
  const Pose T_assembly_mating_pre =
      Pose(Eigen::Translation3d(-insertion_direction_assembly * pre_assembly_offset_m)) * T_assembly_mating_assembled;
  return T_world_assembly * T_assembly_mating_pre * T_mating_tcp;
}

namespace {

// Signed distance of q from the closed polygon `poly` (negative inside).
double signedDistance(const std::vector<Eigen::Vector2d>& poly, const Eigen::Vector2d& q) {
  double best = std::numeric_limits<double>::infinity();
  bool inside = false;
  for (size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
    const Eigen::Vector2d& a = poly[j];
    const Eigen::Vector2d& b = poly[i];
    const Eigen::Vector2d ab = b - a;
    const double len2 = ab.squaredNorm();
    const double u = len2 > 0 ? std::clamp((q - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
    best = std::min(best, (a + u * ab - q).norm());
    if ((a.y() > q.y()) != (b.y() > q.y()) && q.x() < a.x() + (q.y() - a.y()) * ab.x() / ab.y()) inside = !inside;
  }
  return inside ? -best : best;
}

// Engaged axial range of one feature: its extent less the chamfer at its entry end.
std::pair<double, double> wallRange(const core::PartFeature& f) {
  double lo = std::min(f.axial_min, f.axial_max), hi = std::max(f.axial_min, f.axial_max);
  if (std::abs(f.entry - hi) < 1e-9)
    hi -= f.chamfer;
  else if (std::abs(f.entry - lo) < 1e-9)
    lo += f.chamfer;
  return {lo, hi};
}

}  // namespace

std::vector<FitCheck> fitChecksFromAssembly(const core::AssemblyModel& a) {
  std::vector<FitCheck> fits;
  for (const core::FeaturePair& pair : a.pairs) {
    const core::PartFeature* fm = a.mating.feature(pair.mating_feature);
    const core::PartFeature* fa = a.assembly.feature(pair.assembly_feature);
    if (fm == nullptr || fa == nullptr || fm->profile.size() < 3 || fa->profile.size() < 3) continue;
    if (fm->role == fa->role) continue;  // not a peg in a hole
    FitCheck f;
    f.peg_on_mating = fm->role == "peg";
    const core::PartFeature& peg = f.peg_on_mating ? *fm : *fa;
    const core::PartFeature& hole = f.peg_on_mating ? *fa : *fm;
    f.name = peg.name + "/" + hole.name;
    f.T_part_peg = peg.T_part_feature;
    f.T_part_hole = hole.T_part_feature;
    f.peg_profile = peg.profile;
    f.hole_profile = hole.profile;
    const auto [plo, phi] = wallRange(peg);
    const auto [hlo, hhi] = wallRange(hole);
    f.z_min = std::max(plo, hlo);
    f.z_max = std::min(phi, hhi);
    f.radial_clearance_m = 0.5 * pair.diametral_clearance;
    if (f.z_max > f.z_min) fits.push_back(std::move(f));
  }
  return fits;
}

InsertionTask squarePegTask(const core::CellDescription& cell) {
  SquarePegHole d;
  d.peg_length = 0.050;
  d.hole_depth = 0.015;
  InsertionTask t;
  t.name = "square_peg";
  t.mating = makeSquarePeg("peg", d);
  t.assembly = makeSquareHoleBlock("block", d);
  t.T_world_assembly = Pose(Eigen::Translation3d(0.36, -0.24, cell.table.topHeight()));
  // Peg frame at the tip, block frame at its bottom: assembled, the tip sits on the hole floor.
  t.T_assembly_mating_assembled = Pose(Eigen::Translation3d(0, 0, d.floor_thickness));
  t.insertion_direction_assembly = -Eigen::Vector3d::UnitZ();
  t.insertion_depth_m = d.hole_depth;
  t.pre_assembly_offset_m = d.hole_depth + 0.005;
  t.depth_tolerance_m = 0.0005;
  // A square peg can sit off-centre by the radial clearance along both sides: the diagonal.
  t.lateral_tolerance_m = std::sqrt(2.0) * d.radial_clearance + 1e-4;
  // The fit: both feature frames on the hole's entry plane, z down into the hole; the peg's last
  // millimetre (its chamfer) is left out of the engaged length.
  FitCheck fit;
  fit.name = "peg/hole";
  fit.peg_on_mating = true;
  const Pose flip(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()));
  fit.T_part_hole = Pose(Eigen::Translation3d(0, 0, d.blockHeight())) * flip;
  fit.T_part_peg = Pose(Eigen::Translation3d(0, 0, d.hole_depth)) * flip;
  const double a = 0.5 * d.peg_side, b = 0.5 * d.holeSide();
  fit.peg_profile = {{-a, -a}, {a, -a}, {a, a}, {-a, a}};
  fit.hole_profile = {{-b, -b}, {b, -b}, {b, b}, {-b, b}};
  fit.z_min = 0.0;
  fit.z_max = d.hole_depth - d.peg_chamfer;
  fit.radial_clearance_m = d.radial_clearance;
  t.fits = {fit};
  // TCP 42 mm above the tip, pointing down the peg, fingers across it.
  t.T_mating_tcp = Pose(Eigen::Translation3d(0, 0, 0.042)) * Pose(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()));
  t.grasp_width_m = d.peg_side;
  return t;
}

HandReach handReach(const core::ArmDescription& desc) {
  HandReach hand;
  for (const auto& j : desc.model->joints()) {
    if (j.name != desc.finger_joint) continue;
    const auto& links = desc.model->links();
    const core::Link& finger = links[static_cast<size_t>(j.child_link)];
    if (!finger.collisions.empty())
      hand.finger_tip_m =
          0.5 * finger.collisions.front().box_size.z() + finger.collisions.front().T_link_geometry.translation().z();
    double bottom = -std::numeric_limits<double>::infinity();
    for (const auto& c : links[static_cast<size_t>(j.parent_link)].collisions)
      bottom = std::max(bottom, c.T_link_geometry.translation().z() + 0.5 * c.box_size.z());
    if (std::isfinite(bottom))
      hand.palm_gap_m = j.T_parent_joint.translation().z() - bottom;  // finger joint at the TCP
  }
  return hand;
}

InsertionTask taskFromAssembly(const core::CellDescription& cell, const core::AssemblyModel& a,
                               const std::string& arm) {
  InsertionTask t;
  t.name = a.name;
  t.arm = arm;
  t.mating = partSpecFromModel(a.mating, false);
  t.assembly = partSpecFromModel(a.assembly, true);
  const Eigen::Vector3d assembly_min = core::meshBounds(a.assembly.mesh).first;
  t.T_world_assembly = Pose(Eigen::Translation3d(0.36, -0.24, cell.table.topHeight() - assembly_min.z()));
  t.T_assembly_mating_assembled = a.T_assembly_mating;
  t.insertion_direction_assembly = a.insertion_direction.normalized();
  t.insertion_depth_m = a.insertion_depth;
  t.pre_assembly_offset_m = a.pre_assembly_offset;
  t.depth_tolerance_m = a.mating.success_tolerance.axial > 0 ? a.mating.success_tolerance.axial : 0.0005;
  t.lateral_tolerance_m =
      a.mating.success_tolerance.lateral > 0 ? a.mating.success_tolerance.lateral : a.max_diametral_clearance;
  t.fits = fitChecksFromAssembly(a);

  // The grasp, in the mating part's frame whose insertion axis is the mating frame's z.
  const Pose& T_pm = a.mating.T_part_mating;
  const Eigen::Vector3d ex = T_pm.linear().col(0), ey = T_pm.linear().col(1), ez = T_pm.linear().col(2);
  const double face = ez.dot(T_pm.translation());
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e9), hi = -lo;
  for (const Eigen::Vector3d& p : a.mating.mesh.vertices) {
    if (ez.dot(p) > face + 1e-9) continue;  // the pegs in front of the mating face are not gripped
    const Eigen::Vector3d c(ex.dot(p), ey.dot(p), ez.dot(p));
    lo = lo.cwiseMin(c);
    hi = hi.cwiseMax(c);
  }
  if (!(hi.x() >= lo.x()))
    throw std::invalid_argument("assembly '" + a.name + "': mating part has no body behind its face");
  const bool across_x = (hi.x() - lo.x()) < (hi.y() - lo.y());
  const Eigen::Vector3d closing = across_x ? ex : ey;
  t.grasp_width_m = across_x ? hi.x() - lo.x() : hi.y() - lo.y();
  const core::ArmDescription& desc = cell.arm(arm);
  if (t.grasp_width_m > desc.jaw_max_width - 0.002) {
    throw std::invalid_argument("assembly '" + a.name + "': mating part body is " +
                                std::to_string(t.grasp_width_m * 1e3) + " mm wide, more than the jaw takes");
  }
  // Pads as far forward as they can go: 1 mm behind the mating face, and 1.5 mm clear of the
  // counterpart when fully inserted (a plug whose body enters a recess is held behind it), with
  // the palm clear of the part's back (the rule of the twin's assembly tests and the planner's
  // hand clearance).
  const HandReach hand = handReach(desc);
  const double finger_tip = hand.finger_tip_m, palm_gap = hand.palm_gap_m;
  double counter_front = std::numeric_limits<double>::infinity();  // nearest counterpart point ahead of the hand
  const Pose T_mating_assembly = a.T_assembly_mating.inverse();
  const double reach = 0.015;  // finger thickness and jaw travel around the gripped body
  for (const Eigen::Vector3d& q : a.assembly.mesh.vertices) {
    const Eigen::Vector3d p = T_mating_assembly * q;
    const Eigen::Vector3d c(ex.dot(p), ey.dot(p), ez.dot(p));
    if (c.x() < lo.x() - reach || c.x() > hi.x() + reach || c.y() < lo.y() - reach || c.y() > hi.y() + reach) continue;
    counter_front = std::min(counter_front, c.z());
  }
  const double clear_front = std::min(face - 0.001, counter_front - 0.0015);
  // The palm sits palm_gap behind the TCP: it must stay 1 mm behind the part's back.
  const double tip_front = palm_gap > 0.0 ? std::max(clear_front, lo.z() - palm_gap + 0.001 + finger_tip) : clear_front;
  if (tip_front > clear_front + 1e-9 || tip_front - lo.z() < 0.003) {
    throw std::invalid_argument("assembly '" + a.name + "': no axial grasp keeps the fingers " +
                                "clear of the counterpart (" + std::to_string((face - counter_front) * 1e3) +
                                " mm of the mating body enters it, " + std::to_string((face - lo.z()) * 1e3) +
                                " mm of body behind the face)");
  }
  Pose T = Pose::Identity();
  T.linear().col(0) = closing.cross(ez);
  T.linear().col(1) = closing;
  T.linear().col(2) = ez;
  const Eigen::Vector2d centre = 0.5 * (lo.head<2>() + hi.head<2>());
  T.translation() = ex * centre.x() + ey * centre.y() + ez * (tip_front - finger_tip);
  t.T_mating_tcp = T;
  return t;
}

InsertionScene setUpInsertionScene(TwinCell& cell, const InsertionTask& task, const SceneErrors& e) {
  InsertionScene scene;
  scene.arm = cell.armIndex(task.arm);
  if (scene.arm < 0) throw std::invalid_argument("task arm '" + task.arm + "' is not in the cell");
  const core::ArmDescription& desc = cell.cellDescription().arm(task.arm);

  // True pose of the assembly part: the nominal one moved in the plane, turned about the hole axis
  // and tilted, all about the hole's entry point.
  const Eigen::Vector3d v = task.insertionDirectionWorld();
  const Eigen::Vector3d e1 = v.unitOrthogonal(), e2 = v.cross(e1);
  const Eigen::Vector3d entry = task.T_world_assembly * (task.T_assembly_mating_assembled.translation() -
                                                         task.insertion_direction_assembly * task.insertion_depth_m);
  const Eigen::Matrix3d R = (Eigen::AngleAxisd(e.hole_yaw_rad, v) * Eigen::AngleAxisd(e.hole_tilt_rad.x(), e1) *
                             Eigen::AngleAxisd(e.hole_tilt_rad.y(), e2))
                                .toRotationMatrix();
  Pose T_err = Pose::Identity();
  T_err.linear() = R;
  T_err.translation() = entry - R * entry + e1 * e.hole_offset_m.x() + e2 * e.hole_offset_m.y();
  scene.T_world_assembly_true = T_err * task.T_world_assembly;
  scene.assembly_body = cell.addPart(task.assembly, scene.T_world_assembly_true);

  const std::vector<core::Joint6> q = desc.kinematics().solveTcp(task.preAssemblyTcpPose(), desc.home_q);
  if (q.empty()) throw std::runtime_error("task '" + task.name + "': pre-assembly pose unreachable");
  cell.resetArm(scene.arm, q.front());

  // The part between the open fingers with the grasp offset, then close: the grasp forms where the
  // part actually is.
  core::driveGripper(cell, scene.arm, {std::min(task.grasp_width_m + 0.002, desc.jaw_max_width), 0.15, 60.0}, 2.0);
  const Pose offset = Eigen::Translation3d(e.grasp_offset_m.x(), 0.0, e.grasp_offset_m.y()) *
                      Eigen::AngleAxisd(e.grasp_turn_approach_rad, Eigen::Vector3d::UnitZ()) *
                      Eigen::AngleAxisd(e.grasp_turn_closing_rad, Eigen::Vector3d::UnitY());
  scene.mating_body = cell.addPart(task.mating, cell.trueTcpPose(scene.arm) * offset * task.T_mating_tcp.inverse());
  scene.grasped =
      core::driveGripper(cell, scene.arm, {0.0, 0.15, 60.0}, 1.0) == core::GripperStatus::StoppedOnObjectClosing;
  for (int i = 0; i < static_cast<int>(0.2 / cell.controlPeriod()); ++i) cell.waitForNextCycle();
  core::ArmCommand zero;
  zero.zero_wrist_sensor = true;
  if (!cell.write(scene.arm, zero).ok()) throw std::runtime_error("sensor zeroing rejected");
  cell.waitForNextCycle();
  return scene;
}

InsertionTruth evaluateInsertion(const InsertionTask& task, const Pose& T_rel) {
  const Eigen::Vector3d d = T_rel.translation() - task.T_assembly_mating_assembled.translation();
  const Eigen::Vector3d& dir = task.insertion_direction_assembly;
  InsertionTruth t;
  t.depth_short_m = -d.dot(dir);
  t.lateral_error_m = (d - d.dot(dir) * dir).norm();
  t.depth_ok = t.depth_short_m <= task.depth_tolerance_m + task.fit_allowance_m;
  t.inserted_strict = t.depth_ok && t.lateral_error_m <= task.lateral_tolerance_m;
  if (task.fits.empty()) {
    t.fit_excess_m = t.lateral_error_m - task.lateral_tolerance_m;
    t.fit_ok = t.lateral_error_m <= task.lateral_tolerance_m;
  } else {
    // Both parts in the assembly part's frame: the assembly part at the identity, the mating part
    // at its true relative pose.
    t.fit_excess_m = -std::numeric_limits<double>::infinity();
    for (const FitCheck& f : task.fits) {
      const Pose T_peg = f.peg_on_mating ? T_rel * f.T_part_peg : f.T_part_peg;
      const Pose T_hole = f.peg_on_mating ? f.T_part_hole : T_rel * f.T_part_hole;
      const Pose T_hole_peg = T_hole.inverse() * T_peg;
      for (const double z : {f.z_min, f.z_max}) {
        for (const Eigen::Vector2d& q : f.peg_profile) {
          const Eigen::Vector3d p = T_hole_peg * Eigen::Vector3d(q.x(), q.y(), z);
          const double e = signedDistance(f.hole_profile, p.head<2>());
          if (e > t.fit_excess_m) {
            t.fit_excess_m = e;
            t.worst_fit = f.name;
          }
        }
      }
    }
    t.fit_ok = t.fit_excess_m <= task.fit_allowance_m;
  }
  t.inserted = t.depth_ok && t.fit_ok;
  return t;
}

InsertionTruth insertionTruth(const TwinCell& cell, const InsertionTask& task, const InsertionScene& scene) {
  const Pose T_rel = cell.truePartPose(scene.assembly_body).inverse() * cell.truePartPose(scene.mating_body);
  InsertionTruth t = evaluateInsertion(task, T_rel);
  for (const ContactInfo& c : cell.contacts()) {
    if ((c.body_a == task.mating.name && c.body_b == task.assembly.name) ||
        (c.body_a == task.assembly.name && c.body_b == task.mating.name))
      t.contact_penetration_m = std::max(t.contact_penetration_m, -c.distance_m);
  }
  t.inside_but_for_penetration =
      t.depth_ok && !t.fit_ok && t.fit_excess_m <= task.fit_allowance_m + t.contact_penetration_m;
  return t;
}

}  // namespace twinsert::twin
