#include "grasp_selection.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "job_planner.hpp"

namespace twinsert::planning::detail {

using core::Pose;

// The insertion grasps of the mating part (see AssemblyPlanner::Impl). Variants: across either side of the body that
// the jaw spans, and with the pad tips set back 1, 6, 12 or 18 mm behind the mating face (a plug whose body enters a
// recess of its socket needs the fingers further back), as long as the pads still hold a good length of the body.
std::vector<Grasp> axialGrasps(const core::PartModel& part, const GripperModel& gripper) {
  std::vector<Grasp> out;
  const Pose& T_pm = part.T_part_mating;
  const Eigen::Vector3d ex = T_pm.linear().col(0), ey = T_pm.linear().col(1), ez = T_pm.linear().col(2);
  const double face = ez.dot(T_pm.translation());
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e9), hi = -lo;
  for (const Eigen::Vector3d& p : part.mesh.vertices) {
    if (ez.dot(p) > face + 1e-9) continue;  // the pegs in front of the mating face are not gripped
    const Eigen::Vector3d c(ex.dot(p), ey.dot(p), ez.dot(p));
    lo = lo.cwiseMin(c);
    hi = hi.cwiseMax(c);
  }
  if (!(hi.x() >= lo.x())) return out;
  const double body = face - lo.z();
  const double pad_length = gripper.pad().z_max - gripper.pad().z_min;
  const bool x_narrower = (hi.x() - lo.x()) < (hi.y() - lo.y());
  for (const bool across_x : {x_narrower, !x_narrower}) {
    const Eigen::Vector3d closing = across_x ? ex : ey;
    const double width = across_x ? hi.x() - lo.x() : hi.y() - lo.y();
    if (width > gripper.maxJawWidth() - 0.004) continue;
    for (const double setback : {0.001, 0.006, 0.012, 0.018}) {
      if (setback > 0.002) {
        const double held = std::min(pad_length, body - setback);
        if (held < std::min(0.008, 0.5 * body)) break;
      }
      Grasp g;
      g.jaw_width = width;
      g.approach_width = std::min(g.jaw_width + 0.02, gripper.maxJawWidth());
      Pose T = Pose::Identity();
      T.linear().col(0) = closing.cross(ez);
      T.linear().col(1) = closing;
      T.linear().col(2) = ez;
      const Eigen::Vector2d centre = 0.5 * (lo.head<2>() + hi.head<2>());
      T.translation() = ex * centre.x() + ey * centre.y() + ez * (face - setback - gripper.pad().z_max);
      if (handCollidesWithPart(part.mesh, gripper, T, g.jaw_width + 0.0006)) continue;
      g.T_part_tcp = T;
      g.score = 1.0 - 0.01 * static_cast<double>(out.size());
      out.push_back(g);
    }
  }
  // Small connectors: the nose grasps, from the far end (the hand comes against the insertion
  // direction and holds the nose in front of the mating face, fingertips 1–8 mm short of the
  // body). They never serve the goal (the socket is there) but leave the body free for the axial
  // grasp of the other hand: on a 12–16 mm plug two hands across each other collide, two hands
  // head-on along its axis do not.
  Eigen::Vector3d flo = Eigen::Vector3d::Constant(1e9), fhi = -flo;
  for (const Eigen::Vector3d& p : part.mesh.vertices) {
    if (ez.dot(p) < face + 1e-9) continue;
    const Eigen::Vector3d c(ex.dot(p), ey.dot(p), ez.dot(p));
    flo = flo.cwiseMin(c);
    fhi = fhi.cwiseMax(c);
  }
  const double body_extent = std::max(hi.x() - lo.x(), hi.y() - lo.y());
  const double nose = fhi.z() - face;
  if (!(fhi.x() >= flo.x()) || body_extent > 0.02 || nose < 0.008) return out;
  const bool fx_narrower = (fhi.x() - flo.x()) < (fhi.y() - flo.y());
  for (const bool across_x : {fx_narrower, !fx_narrower}) {
    const Eigen::Vector3d closing = across_x ? ex : ey;
    const double width = across_x ? fhi.x() - flo.x() : fhi.y() - flo.y();
    if (width > gripper.maxJawWidth() - 0.004) continue;
    for (const double setback : {0.001, 0.004, 0.008}) {
      if (nose - setback < 0.006) break;
      Grasp g;
      g.jaw_width = width;
      g.approach_width = std::min(g.jaw_width + 0.02, gripper.maxJawWidth());
      Pose T = Pose::Identity();
      T.linear().col(0) = closing.cross(-ez);
      T.linear().col(1) = closing;
      T.linear().col(2) = -ez;
      const Eigen::Vector2d centre = 0.5 * (flo.head<2>() + fhi.head<2>());
      T.translation() = ex * centre.x() + ey * centre.y() + ez * (face + setback + gripper.pad().z_max);
      if (handCollidesWithPart(part.mesh, gripper, T, g.jaw_width + 0.0006)) continue;
      g.T_part_tcp = T;
      g.score = 1.0 - 0.01 * static_cast<double>(out.size());
      out.push_back(g);
    }
  }
  return out;
}

// For a reorientation: a small block handed over across opposite faces needs each hand to hold
// only its own end, but the sampled grasps of a small part reach deep (their pads would overlap).
// Variants of grasps `from` backed off along the approach by 4 and 8 mm, kept while the pads still
// hold 6 mm of the part and still close on it at the same width (free at the jaw width, touching
// 1 mm narrower).
std::vector<Grasp> shallowGrasps(const core::PartModel& part, const GripperModel& gripper,
                                 const std::vector<Grasp>& grasps, const std::vector<int>& from) {
  std::vector<Grasp> out;
  for (int i : from) {
    const Grasp& g = grasps[static_cast<size_t>(i)];
    const Pose T_tcp_part = g.T_part_tcp.inverse();
    double near = std::numeric_limits<double>::infinity();  // the part's side facing the palm
    for (const Eigen::Vector3d& v : part.mesh.vertices) near = std::min(near, (T_tcp_part * v).z());
    for (const double setback : {0.004, 0.008}) {
      if (gripper.pad().z_max - (near + setback) < 0.006) break;
      Grasp v = g;
      v.T_part_tcp.translation() -= setback * g.T_part_tcp.linear().col(2);
      if (handCollidesWithPart(part.mesh, gripper, v.T_part_tcp, g.jaw_width + 0.0006) ||
          !handCollidesWithPart(part.mesh, gripper, v.T_part_tcp, g.jaw_width - 0.001))
        continue;
      out.push_back(v);
    }
  }
  return out;
}

// Greedy diverse subset: best-scoring first, skipping grasps that are near-copies of one taken
// (approach and closing axes within 25° and TCP within 1 cm), so the graph sees many hand poses.
std::vector<int> diverseGrasps(const std::vector<Grasp>& grasps, const std::vector<int>& candidates, int count) {
  std::vector<int> taken;
  const double cos_limit = std::cos(25.0 * kPi / 180.0);
  for (int i : candidates) {
    if (static_cast<int>(taken.size()) >= count) break;
    const Pose& T = grasps[static_cast<size_t>(i)].T_part_tcp;
    bool near_copy = false;
    for (int j : taken) {
      const Pose& U = grasps[static_cast<size_t>(j)].T_part_tcp;
      if (T.linear().col(2).dot(U.linear().col(2)) > cos_limit &&
          std::abs(T.linear().col(1).dot(U.linear().col(1))) > cos_limit &&
          (T.translation() - U.translation()).norm() < 0.01) {
        near_copy = true;
        break;
      }
    }
    if (!near_copy) taken.push_back(i);
  }
  return taken;
}

// The placements the graph uses: the most stable ones on which some grasp is usable (a flat part
// lying on its widest face may leave the fingers no room above the table).
std::vector<int> usefulPlacements(const std::vector<StablePlacement>& placements, int count) {
  std::vector<int> out;
  for (int p = 0; p < static_cast<int>(placements.size()) && static_cast<int>(out.size()) < count; ++p)
    if (!placements[static_cast<size_t>(p)].usable_grasps.empty()) out.push_back(p);
  return out;
}

// The graph's grasps: a diverse set over all grasps, plus diverse sets of those usable on the
// table at the initial pose and in each placement used, so table poses are never left without.
std::vector<int> graphGrasps(const std::vector<Grasp>& grasps, const std::vector<StablePlacement>& placements,
                             const std::vector<int>& usable_initial, const std::vector<int>& reach_goal, int count,
                             int max_placements) {
  std::vector<int> all(grasps.size());
  for (size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int>(i);
  std::vector<int> out = diverseGrasps(grasps, all, count);
  auto add = [&](std::vector<int> more) { out.insert(out.end(), more.begin(), more.end()); };
  std::vector<int> ui = usable_initial;
  std::sort(ui.begin(), ui.end());  // best score first: grasps are ordered by score
  add(diverseGrasps(grasps, ui, std::max(4, count / 2)));
  add(diverseGrasps(grasps, reach_goal, std::max(4, count / 2)));
  for (int p : usefulPlacements(placements, max_placements)) {
    std::vector<int> u = placements[static_cast<size_t>(p)].usable_grasps;
    std::sort(u.begin(), u.end());
    add(diverseGrasps(grasps, u, std::max(4, count / 4)));
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

std::vector<int> withAxial(std::vector<int> grasps, const std::vector<int>& axial) {
  grasps.insert(grasps.end(), axial.begin(), axial.end());
  std::sort(grasps.begin(), grasps.end());
  grasps.erase(std::unique(grasps.begin(), grasps.end()), grasps.end());
  return grasps;
}

}  // namespace twinsert::planning::detail
