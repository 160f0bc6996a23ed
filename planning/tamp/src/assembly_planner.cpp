#include "twinsert/planning/assembly_planner.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iterator>
#include <limits>
#include <map>
#include <numbers>
#include <queue>
#include <random>
#include <set>
#include <sstream>
#include <stdexcept>
#include <unordered_map>

#include "twinsert/planning/collision_world.hpp"

namespace twinsert::planning {

using core::Joint6;
using core::Pose;

namespace {

using Clock = std::chrono::steady_clock;
constexpr double kPi = std::numbers::pi;
constexpr int kArmCount = 2;
constexpr const char* kArmNames[kArmCount] = {"left", "right"};
// The links that touch a held part: the palm and the fingers (the collision world allows them
// with a part attached to their own arm; handovers need the other hand's too).
constexpr const char* kGripperLinks[] = {"gripper_base_link", "left_finger_link", "right_finger_link"};
// Estimated times of gripper actions (2F-85 at 0.1 m/s over the approach clearance, plus settling).
constexpr double kCloseTime = 0.5;
constexpr double kOpenTime = 0.4;
// Extra stable placements per graph build on which a goal grasp is usable (see solvePart).
constexpr int kGoalPlacements = 3;

double secondsSince(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// Rest-to-rest time of one joint over |d| with speed v and acceleration a (trapezoid or triangle).
double trapezoidTime(double d, double v, double a) {
  d = std::abs(d);
  if (d <= 0.0) return 0.0;
  if (d <= v * v / a) return 2.0 * std::sqrt(d / a);
  return d / v + v / a;
}

std::uint64_t mix(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

Pose translated(const Pose& T, const Eigen::Vector3d& d_world) {
  Pose out = T;
  out.translation() += d_world;
  return out;
}

// TCP backed off along its own approach axis (z) by d.
Pose backedOff(const Pose& T_world_tcp, double d) { return translated(T_world_tcp, -d * T_world_tcp.linear().col(2)); }

struct PartData {
  const core::PartModel* model = nullptr;
  std::vector<Grasp> grasps;      // the analysed set, best first
  std::vector<int> graph_grasps;  // indices into grasps: a diverse subset
  std::vector<StablePlacement> placements;
  double radius = 0.0;            // bounding radius about the part origin, m
  std::vector<int> axial_grasps;  // mating part: the insertion grasps, always in the graph
};

// See its use in AssemblyPlanner::Impl. Variants: across either side of the body that the jaw
// spans, and with the pad tips set back 1, 6, 12 or 18 mm behind the mating face (a plug whose body
// enters a recess of its socket needs the fingers further back), as long as the pads still hold
// a good length of the body.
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

enum class PoseKind { Initial, Handover, Placement, Goal };

struct PartPose {
  PoseKind kind = PoseKind::Initial;
  Pose T_world_part = Pose::Identity();
  std::string name;    // "initial", "handover 2", "placement 5", "goal"
  int placement = -1;  // stable placement of a table pose (a goal with one rests on the table)
  bool onTable() const {
    return kind == PoseKind::Initial || kind == PoseKind::Placement || (kind == PoseKind::Goal && placement >= 0);
  }
};

// A grasp of one arm at one part pose, with its configurations.
struct Node {
  int pose = 0, grasp = 0, arm = 0;  // grasp: index into PartData::grasps
  Joint6 q_grasp = Joint6::Zero();   // TCP at the grasp
  Joint6 q_pre = Joint6::Zero();     // approach/retreat pose 70 mm back along the hand
  Joint6 q_lift = Joint6::Zero();    // table poses: lifted 70 mm up
  bool valid = true;
  // Mating goal: straight descent from the staging pose to pre-assembly, and the configuration at
  // full insertion (the compliant phase ends there).
  std::vector<Joint6> descent;
  Joint6 q_inserted = Joint6::Zero();
};

// Everything one part's search needs: its poses, the arms that may move it, who waits where.
struct PartProblem {
  bool mating = true;
  std::string part_name;
  const PartData* data = nullptr;
  std::vector<int> arms;  // arms allowed to hold the part
  std::vector<int> goal_arms;
  bool handover = true;
  bool require_perpendicular = false;
  std::array<Joint6, kArmCount> rest{};  // where an arm not holding the part waits
  Pose T_world_initial = Pose::Identity();
  Pose T_world_goal = Pose::Identity();  // mating: the staging pose
  // Mating only: the pre-assembly and assembled poses below the staging pose.
  Pose T_world_preassembly = Pose::Identity();
  Pose T_world_assembled = Pose::Identity();
  // Assembly only: the mating arm holding its part at the staging pose, and its descent; -1: the
  // other part rests on the table at T_world_other_part.
  int other_arm = -1;
  int other_grasp = -1;
  const Node* other_goal = nullptr;
  // Other part resting on the table at this pose (an obstacle to avoid with placements).
  Pose T_world_other_part = Pose::Identity();
  double other_radius = 0.0;
  std::uint64_t salt = 0;  // varies the sampled poses between the attempts of one job
  // Reorientation: the goal is the part resting in this stable placement (at its initial spot or
  // at sampled table positions), released, the hand back at rest; -1: held at T_world_goal.
  int goal_placement = -1;
};

struct PartPlanOutcome {
  bool success = false;
  std::string failure_reason;
  std::vector<PlanStep> steps;
  std::vector<GraspUse> grasps;
  Node goal;                                     // the goal node reached
  Pose T_world_goal_reached = Pose::Identity();  // where the part is at that node
  int handovers = 0, placements = 0;
  double best_handover_angle = -1.0;
  bool initial_blocked = false;  // no arm of the problem takes the part at its initial pose
};

}  // namespace

void checkOptions(const AssemblyPlannerOptions& o) {
  auto fail = [](const std::string& what) { throw std::invalid_argument("assembly planner option " + what); };
  if (!(o.time_budget_s > 0.0) || !std::isfinite(o.time_budget_s)) fail("time_budget_s must be > 0");
  if (!(o.perpendicular_tolerance_rad >= 0.0 && o.perpendicular_tolerance_rad < kPi / 4))
    fail("perpendicular_tolerance_rad must lie in [0, pi/4)");
  if (!o.mating_arm.empty() && o.mating_arm != "left" && o.mating_arm != "right")
    fail("mating_arm must be \"left\", \"right\" or empty, not \"" + o.mating_arm + "\"");
  if (o.graph_grasps < 1 || o.graph_grasps > 600) fail("graph_grasps must lie in [1, 600]");
  if (o.handover_poses < 0 || o.handover_poses > 64) fail("handover_poses must lie in [0, 64]");
  if (o.placement_positions < 0 || o.placement_positions > 32) fail("placement_positions must lie in [0, 32]");
  if (o.max_placements < 0 || o.max_placements > 32) fail("max_placements must lie in [0, 32]");
  if (!(o.approach_distance_m >= 0.02 && o.approach_distance_m <= 0.2))
    fail("approach_distance_m must lie in [0.02, 0.2]");
  if (!(o.lift_distance_m >= 0.02 && o.lift_distance_m <= 0.2)) fail("lift_distance_m must lie in [0.02, 0.2]");
  if (!(o.staging_offset_m >= 0.0 && o.staging_offset_m <= 0.2)) fail("staging_offset_m must lie in [0, 0.2]");
  if (!(o.linear_speed_mps > 0.0 && o.linear_speed_mps <= 0.5)) fail("linear_speed_mps must lie in (0, 0.5]");
  if (!(o.linear_accel_mps2 > 0.0 && o.linear_accel_mps2 <= 5.0)) fail("linear_accel_mps2 must lie in (0, 5]");
  if (!(o.velocity_scale > 0.0 && o.velocity_scale <= 1.0)) fail("velocity_scale must lie in (0, 1]");
  if (!(o.acceleration_scale > 0.0 && o.acceleration_scale <= 1.0)) fail("acceleration_scale must lie in (0, 1]");
  if (!(o.max_acceleration > 0.0 && o.max_acceleration <= 20.0)) fail("max_acceleration must lie in (0, 20]");
  if (!(o.gripper_speed_mps >= 0.02 && o.gripper_speed_mps <= 0.15)) fail("gripper_speed_mps must lie in [0.02, 0.15]");
  if (!(o.gripper_force_n >= 20.0 && o.gripper_force_n <= 235.0)) fail("gripper_force_n must lie in [20, 235]");
  if (o.max_rebuilds < 0 || o.max_rebuilds > 100) fail("max_rebuilds must lie in [0, 100]");
  if (!(o.hand_clearance_m >= 0.0 && o.hand_clearance_m <= 0.01)) fail("hand_clearance_m must lie in [0, 0.01]");
  if (!(o.rrt.time_budget_s > 0.0)) fail("rrt.time_budget_s must be > 0");
  if (!(o.rrt.range_rad > 0.0)) fail("rrt.range_rad must be > 0");
  if (!(o.rrt.check_step_rad > 0.0 && o.rrt.check_step_rad <= 0.1)) fail("rrt.check_step_rad must lie in (0, 0.1]");
  if (!(o.rrt.clearance_m >= 0.0 && o.rrt.clearance_m <= 0.05)) fail("rrt.clearance_m must lie in [0, 0.05]");
}

struct AssemblyPlanner::Impl {
  core::CellDescription cell;
  core::AssemblyModel assembly;
  GripperModel gripper;
  PartData mating, assembly_part;
  std::array<core::ArmKinematics, kArmCount> kinematics;
  std::array<Joint6, kArmCount> home{};
  CollisionWorld base_world;
  double grasp_analysis_s = 0.0;

  Impl(const core::CellDescription& c, const core::AssemblyModel& a, const GraspCache& cache);
  static core::ArmKinematics kin(const core::CellDescription& c, const char* arm) {
    if (c.armIndex(arm) < 0)
      throw std::invalid_argument(std::string("assembly planner: the cell has no arm \"") + arm + "\"");
    return c.arm(arm).kinematics();
  }
};

AssemblyPlanner::Impl::Impl(const core::CellDescription& c, const core::AssemblyModel& a, const GraspCache& cache)
    : cell(c),
      assembly(a),
      gripper(GripperModel::fromRobotModel(*c.arm(kArmNames[0]).model)),
      kinematics{kin(c, kArmNames[0]), kin(c, kArmNames[1])},
      base_world(c) {
  const auto t0 = Clock::now();
  for (int i = 0; i < kArmCount; ++i) home[static_cast<size_t>(i)] = cell.arm(kArmNames[i]).home_q;
  auto analyse = [&](const core::PartModel& part, PartData& out) {
    out.model = &part;
    AntipodalGraspParams params;
    params.center_of_mass = part.mass.center_of_mass;
    out.grasps = cache.graspsFor(part.mesh, gripper, params);
    if (out.grasps.empty()) throw std::invalid_argument("assembly planner: part " + part.name + " has no grasps");
    PlacementParams pp;
    pp.center_of_mass = part.mass.center_of_mass;
    out.placements = stablePlacements(part.mesh, out.grasps, gripper, pp);
    for (const auto& v : part.mesh.vertices) out.radius = std::max(out.radius, v.norm());
  };
  analyse(assembly.mating, mating);
  // The grasp a person would use for insertion: along the insertion axis, across the body's
  // narrower side, fingertips 1 mm behind the mating face, so the hand stays clear of the
  // counterpart at full depth. Small connectors (USB, RJ45) often have no sampled grasp that does.
  if (const std::vector<Grasp> axial = axialGrasps(assembly.mating, gripper); !axial.empty()) {
    for (const Grasp& g : axial) {
      mating.grasps.push_back(g);
      mating.axial_grasps.push_back(static_cast<int>(mating.grasps.size()) - 1);
    }
    PlacementParams pp;
    pp.center_of_mass = assembly.mating.mass.center_of_mass;
    mating.placements = stablePlacements(assembly.mating.mesh, mating.grasps, gripper, pp);
  }
  analyse(assembly.assembly, assembly_part);
  grasp_analysis_s = secondsSince(t0);
}

AssemblyPlanner::AssemblyPlanner(const core::CellDescription& cell, const core::AssemblyModel& assembly,
                                 const GraspCache& cache)
    : impl_(std::make_unique<Impl>(cell, assembly, cache)) {}
AssemblyPlanner::~AssemblyPlanner() = default;

const core::AssemblyModel& AssemblyPlanner::assembly() const { return impl_->assembly; }
const std::vector<StablePlacement>& AssemblyPlanner::placements(bool mating) const {
  return mating ? impl_->mating.placements : impl_->assembly_part.placements;
}
const std::vector<Grasp>& AssemblyPlanner::grasps(bool mating) const {
  return mating ? impl_->mating.grasps : impl_->assembly_part.grasps;
}

Pose AssemblyPlanner::defaultAssemblyGoal(const std::string& mating_arm, int turn) const {
  // The parts meet between the hands in front of the torso, the insertion horizontal from the
  // mating hand's side towards the assembly hand's: each hand then grasps its part from its own side
  // and neither reaches over the other. `turn` rotates the goal by quarter turns about the
  // insertion axis (the fit does not care; reachability does).
  const Eigen::Vector3d v = impl_->assembly.insertion_direction.normalized();
  const Eigen::Vector3d v_world(0.0, mating_arm == "left" ? -1.0 : 1.0, 0.0);
  Pose T = Pose::Identity();
  T.linear() = Eigen::AngleAxisd(turn * kPi / 2, v_world).toRotationMatrix() *
               Eigen::Quaterniond::FromTwoVectors(v, v_world).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.36, 0.0, 1.20);
  return T;
}

namespace {

// One plan's working state: the collision world, limits, timing, and the search of one part.
class JobPlanner {
 public:
  JobPlanner(const AssemblyPlanner::Impl& impl, const AssemblyPlannerOptions& options, Clock::time_point deadline,
             PlanningStats& stats)
      : impl_(impl), opt_(options), deadline_(deadline), stats_(stats), world_(impl.base_world.clone()) {
    for (int a = 0; a < kArmCount; ++a) {
      limits_[static_cast<size_t>(a)] = armJointLimits(impl.cell.arm(kArmNames[a]), options.max_acceleration);
    }
    world_.addPart(impl.assembly.mating.name, impl.assembly.mating.compound, Pose::Identity());
    world_.addPart(impl.assembly.assembly.name, impl.assembly.assembly.compound, Pose::Identity());
  }

  CollisionWorld& world() { return world_; }
  bool cancelled() const { return opt_.cancel != nullptr && opt_.cancel->load(); }
  bool timeLeft() const { return Clock::now() < deadline_ && !cancelled(); }
  double remaining() const { return std::chrono::duration<double>(deadline_ - Clock::now()).count(); }

  double jawFor(double pad_width) const { return 2.0 * impl_.gripper.fingerOpeningForJaw(pad_width); }
  void setJaw(int arm, double pad_width) {
    const double w = std::clamp(jawFor(pad_width), 0.0, impl_.cell.arm(kArmNames[arm]).jaw_max_width);
    world_.setJawWidth(kArmNames[arm], w);
  }
  void setArm(int arm, const Joint6& q) { world_.setArmJoints(kArmNames[arm], q); }

  void allowHand(const std::string& part, int arm, bool allow) {
    for (const char* link : kGripperLinks) {
      const std::string obj = std::string(kArmNames[arm]) + "/" + link;
      if (allow)
        world_.allowCollision(part, obj);
      else
        world_.resetCollisionRule(part, obj);
    }
  }

  double moveTime(int arm, const Joint6& a, const Joint6& b) const {
    const ArmJointLimits& l = limits_[static_cast<size_t>(arm)];
    double t = 0.0;
    for (int j = 0; j < 6; ++j) {
      t = std::max(t, trapezoidTime(b[j] - a[j], l.max_velocity[j] * opt_.velocity_scale,
                                    l.max_acceleration[j] * opt_.acceleration_scale));
    }
    return t;
  }
  double linearTime(double d) const { return trapezoidTime(d, opt_.linear_speed_mps, opt_.linear_accel_mps2); }

  // The IK solution for T nearest seed that is free in the world as it is set (the arm's other
  // state restored afterwards); nothing if none.
  std::optional<Joint6> freeIk(int arm, const Pose& T_world_tcp, const Joint6& seed, bool* reachable) {
    std::array<Joint6, core::UrKinematics::kMaxSolutions> sols;
    const int n = impl_.kinematics[static_cast<size_t>(arm)].solveTcp(T_world_tcp, seed, sols);
    if (reachable) *reachable = n > 0;
    for (int i = 0; i < n; ++i) {
      setArm(arm, sols[static_cast<size_t>(i)]);
      if (!world_.inCollision()) return sols[static_cast<size_t>(i)];
    }
    return std::nullopt;
  }
  // The IK solution nearest seed, collision free, and close to seed on every joint (a straight move
  // between them stays on one IK branch).
  std::optional<Joint6> nearIk(int arm, const Pose& T_world_tcp, const Joint6& seed) {
    std::array<Joint6, core::UrKinematics::kMaxSolutions> sols;
    const int n = impl_.kinematics[static_cast<size_t>(arm)].solveTcp(T_world_tcp, seed, sols);
    if (n == 0) return std::nullopt;
    if ((sols[0] - seed).cwiseAbs().maxCoeff() > 1.0) return std::nullopt;
    setArm(arm, sols[0]);
    if (world_.inCollision()) return std::nullopt;
    return sols[0];
  }

  // ---- Plan step builders.
  static PlanStep step(StepKind kind, int arm, const std::string& part, const std::string& stage,
                       const std::string& label) {
    PlanStep s;
    s.kind = kind;
    s.arm = kArmNames[arm];
    s.part = part;
    s.stage = stage;
    s.label = label;
    return s;
  }
  PlanStep jointStep(int arm, const std::vector<Joint6>& path, const std::string& part, const std::string& stage,
                     const std::string& label) const {
    PlanStep s = step(StepKind::JointMotion, arm, part, stage, label);
    s.trajectory =
        timeParameterize(path, limits_[static_cast<size_t>(arm)], opt_.velocity_scale, opt_.acceleration_scale);
    s.duration_s = s.trajectory.duration();
    return s;
  }
  PlanStep linearStep(int arm, const std::vector<Joint6>& path, const std::string& part, const std::string& stage,
                      const std::string& label) const {
    PlanStep s = step(StepKind::LinearMove, arm, part, stage, label);
    s.linear = timeLinearPath(path, impl_.kinematics[static_cast<size_t>(arm)], limits_[static_cast<size_t>(arm)],
                              opt_.linear_speed_mps, opt_.linear_accel_mps2);
    s.duration_s = s.linear.duration();
    return s;
  }
  PlanStep gripperStep(int arm, bool close, double width, const std::string& part, const std::string& stage,
                       const std::string& label) const {
    PlanStep s = step(close ? StepKind::GripperClose : StepKind::GripperOpen, arm, part, stage, label);
    s.gripper_width_m = width;
    s.gripper_force_n = close ? opt_.gripper_force_n : 0.0;
    s.duration_s = close ? kCloseTime : kOpenTime;
    return s;
  }

  // RRT-connect between two configurations in the world as set; a seed per motion that depends on
  // the job seed and the motion's identity only (not the search history).
  bool motion(int arm, const Joint6& a, const Joint6& b, std::uint64_t key, std::vector<Joint6>& path,
              std::string& why) {
    RrtConnectOptions o = opt_.rrt;
    o.seed = mix(opt_.seed ^ mix(key));
    o.time_budget_s = std::max(0.01, std::min(o.time_budget_s, remaining()));
    o.cancel = opt_.cancel;
    const auto t0 = Clock::now();
    MotionPlanResult r = planArmMotion(world_, kArmNames[arm], a, b, limits_[static_cast<size_t>(arm)], o);
    stats_.motion_time_s += secondsSince(t0);
    ++stats_.motions_planned;
    if (!r.success) {
      why = std::string(kArmNames[arm]) + " arm motion: " + r.failure_reason;
      return false;
    }
    path = std::move(r.path);
    return true;
  }
  bool linear(int arm, const Joint6& q0, const Pose& T_goal, std::vector<Joint6>& path, std::string& why) {
    const auto t0 = Clock::now();
    LinearMoveResult r = planLinearMove(impl_.kinematics[static_cast<size_t>(arm)], q0, T_goal,
                                        limits_[static_cast<size_t>(arm)], &world_, kArmNames[arm]);
    stats_.motion_time_s += secondsSince(t0);
    if (!r.success) {
      why = std::string(kArmNames[arm]) + " arm straight move: " + r.failure_reason;
      return false;
    }
    path = std::move(r.path);
    return true;
  }

  PartPlanOutcome solvePart(const PartProblem& problem);

  // Grasps (best first) with which `arm` reaches the part at T_world_part at all (IK only): the
  // goal's candidates, so that the graph holds grasps that can end the job.
  std::vector<int> reachingGrasps(const PartData& D, const Pose& T_world_part, int arm) const {
    std::vector<int> out;
    std::array<Joint6, core::UrKinematics::kMaxSolutions> sols;
    for (int i = 0; i < static_cast<int>(D.grasps.size()); ++i) {
      if (impl_.kinematics[static_cast<size_t>(arm)].solveTcp(
              T_world_part * D.grasps[static_cast<size_t>(i)].T_part_tcp, impl_.home[static_cast<size_t>(arm)], sols) >
          0)
        out.push_back(i);
    }
    return out;
  }

  const AssemblyPlanner::Impl& impl_;
  const AssemblyPlannerOptions& opt_;
  Clock::time_point deadline_;
  PlanningStats& stats_;
  CollisionWorld world_;
  std::array<ArmJointLimits, kArmCount> limits_{};
};

// ---- Graph of one part.
struct Graph {
  std::vector<PartPose> poses;
  std::vector<Node> nodes;
  std::vector<std::vector<int>> nodes_at_pose;
  std::map<std::pair<int, int>, std::vector<int>> nodes_of_grasp;  // (grasp, arm) -> nodes
  std::unordered_map<std::uint64_t, bool> handover_ok;             // pair checks, memoised
  std::set<std::pair<int, int>> deleted;                           // edges (from, to); -1 = start
  std::map<std::pair<int, int>, std::vector<PlanStep>> realized;   // validated edges' steps
};

enum class EdgeKind { Start, Transfer, Transit, Handover };

struct SearchPath {
  std::vector<int> nodes;  // first: a node at the initial pose
  bool found = false;
};

std::uint64_t pairKey(int a, int b) { return (static_cast<std::uint64_t>(a) << 32) | static_cast<std::uint32_t>(b); }

PartPlanOutcome JobPlanner::solvePart(const PartProblem& P) {
  PartPlanOutcome out;
  const PartData& D = *P.data;
  const std::string& part = P.part_name;
  const std::string other_part = P.mating ? impl_.assembly.assembly.name : impl_.assembly.mating.name;
  const double table_z = impl_.cell.table.topHeight();
  std::mt19937_64 rng(mix(opt_.seed ^ (P.mating ? 0x11 : 0x22) ^ (P.salt << 8)));
  std::string last_failure, motion_failure;

  // World for this part: the other part where it is (on the table, or held at staging).
  auto setOtherPart = [&]() {
    if (P.other_arm < 0) {
      if (world_.attachedArm(other_part)) world_.detachPart(other_part);
      world_.setPartPose(other_part, P.T_world_other_part);
    } else {
      setArm(P.other_arm, P.other_goal->q_grasp);
      const Grasp& og = impl_.mating.grasps[static_cast<size_t>(P.other_grasp)];
      setJaw(P.other_arm, og.jaw_width);
      world_.attachPart(other_part, kArmNames[P.other_arm], og.T_part_tcp.inverse());
    }
  };
  // Arms not involved wait at rest.
  auto restArms = [&]() {
    for (int a = 0; a < kArmCount; ++a) {
      if (a == P.other_arm) continue;
      setArm(a, P.rest[static_cast<size_t>(a)]);
      setJaw(a, impl_.cell.arm(kArmNames[a]).jaw_max_width);
    }
  };
  auto partFree = [&](const Pose& T) {
    if (world_.attachedArm(part)) world_.detachPart(part);
    world_.setPartPose(part, T);
  };
  auto partHeld = [&](int arm, const Grasp& g) { world_.attachPart(part, kArmNames[arm], g.T_part_tcp.inverse()); };

  for (int build = 0; build <= opt_.max_rebuilds && timeLeft(); ++build) {
    if (build > 0) ++stats_.rebuilds;
    const auto tg = Clock::now();
    Graph G;
    // ---- Part poses.
    G.poses.push_back({PoseKind::Initial, P.T_world_initial, "initial", -1});
    int handover_count = 0;
    const int directed_handovers = opt_.handover_poses > 0 ? std::max(1, opt_.handover_poses / 2) : 0;
    if (P.handover) {
      std::uniform_real_distribution<double> u(-1.0, 1.0);
      for (int h = 0; h < opt_.handover_poses; ++h) {
        Eigen::Quaterniond q(std::normal_distribution<double>(0, 1)(rng), std::normal_distribution<double>(0, 1)(rng),
                             std::normal_distribution<double>(0, 1)(rng), std::normal_distribution<double>(0, 1)(rng));
        q.normalize();
        Pose T = Pose::Identity();
        T.linear() = q.toRotationMatrix();
        // Part centre in front of the torso, between the hands.
        const Eigen::Vector3d c(0.36 + 0.04 * u(rng), 0.05 * u(rng), 1.30 + 0.05 * u(rng));
        T.translation() = c - T.linear() * D.model->mass.center_of_mass;
        G.poses.push_back({PoseKind::Handover, T, "handover " + std::to_string(++handover_count), -1});
      }
    }
    int placement_count = 0, goal_count = 0;
    // Stable placement pl with its centre of mass over p (on the top) at a yaw; 0.5 mm above the
    // top: the part is set down, not pushed into the table.
    auto tablePose = [&](int pl, const Eigen::Vector3d& p, double yaw) {
      Pose T_world_table = Pose::Identity();
      T_world_table.translation() = p;
      T_world_table.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
      return translated(T_world_table * D.placements[static_cast<size_t>(pl)].T_table_part,
                        Eigen::Vector3d(0, 0, 0.0005));
    };
    std::uniform_real_distribution<double> uyaw(-kPi, kPi);
    // `positions` table poses of stable placement pl, each at a random position and yaw; on the
    // given arm's side of the table (-1: the part's only arm, or either side); away from the other
    // part when it rests on the table. Goal poses for a reorientation are made the same way.
    auto addPlacementPoses = [&](int pl, int positions, int arm_side, PoseKind kind = PoseKind::Placement) {
      std::uniform_real_distribution<double> ux(0.22, 0.40), uy(0.06, 0.28);
      int added = 0;
      for (int i = 0; i < positions; ++i) {
        for (int attempt = 0; attempt < 20; ++attempt) {
          const int arm = arm_side >= 0 ? arm_side : (P.arms.size() == 1 ? P.arms[0] : -1);
          const double side = arm >= 0 ? (arm == 0 ? 1.0 : -1.0) : (rng() & 1 ? 1.0 : -1.0);
          const Eigen::Vector3d p(ux(rng), side * uy(rng), table_z);
          if (P.other_arm < 0 && (Eigen::Vector2d(p.x(), p.y()) - P.T_world_other_part.translation().head<2>()).norm() <
                                     D.radius + P.other_radius + 0.03)
            continue;
          const Pose T = tablePose(pl, p, uyaw(rng));
          if (kind == PoseKind::Goal)
            G.poses.push_back({kind, T, "reoriented placement " + std::to_string(++goal_count), pl});
          else
            G.poses.push_back({kind, T, "placement " + std::to_string(++placement_count), pl});
          ++added;
          break;
        }
      }
      return added;
    };
    for (int pl : usefulPlacements(D.placements, opt_.max_placements))
      addPlacementPoses(pl, opt_.placement_positions, -1);
    if (P.goal_placement >= 0) {
      // At the part's own spot (free once it is lifted) in four yaws, and at sampled positions.
      Eigen::Vector3d spot = P.T_world_initial * D.model->mass.center_of_mass;
      spot.z() = table_z;
      const double yaw = uyaw(rng);
      for (int k = 0; k < 4; ++k)
        G.poses.push_back({PoseKind::Goal, tablePose(P.goal_placement, spot, yaw + k * kPi / 2),
                           "reoriented placement " + std::to_string(++goal_count), P.goal_placement});
      addPlacementPoses(P.goal_placement, opt_.placement_positions, -1, PoseKind::Goal);
    } else {
      G.poses.push_back({PoseKind::Goal, P.T_world_goal, "goal", -1});
    }
    auto isGoal = [&](int pose) { return G.poses[static_cast<size_t>(pose)].kind == PoseKind::Goal; };

    // ---- Nodes: IK-feasible, collision-free grasps at each pose (the graph's grasps, plus those
    // that link the placements added below).
    std::vector<int> graph_grasps = D.graph_grasps;
    setOtherPart();
    restArms();
    std::array<int, 4> initial_counts{0, 0, 0, 0};  // tried, unreachable, in collision, table
    std::array<int, 4> goal_counts{0, 0, 0, 0};
    std::optional<std::string> ghost;
    auto buildNodes = [&](int first_pose, int end_pose = -1) {
      if (end_pose < 0) end_pose = static_cast<int>(G.poses.size());
      for (int pi = first_pose; pi < end_pose && timeLeft(); ++pi) {
        const PartPose& pp = G.poses[static_cast<size_t>(pi)];
        std::vector<int> usable;
        if (pp.onTable()) {
          const Pose T_table_part = impl_.cell.table.T_world_top.inverse() * pp.T_world_part;
          // In the table frame (top at z = 0), the part at its true height.
          usable = graspsClearOfTable(T_table_part, D.grasps, impl_.gripper, 0.002);
          std::sort(usable.begin(), usable.end());
        }
        if (pp.kind == PoseKind::Goal && P.mating) {
          // The assembly part at its goal, as a ghost: the mating hand must clear it at full insertion.
          ghost = impl_.assembly.assembly.name + "@goal";
          world_.addPart(*ghost, impl_.assembly.assembly.compound,
                         P.T_world_assembled * impl_.assembly.T_assembly_mating.inverse());
          world_.allowCollision(*ghost, part);
        }
        const std::vector<int>& arms = pp.kind == PoseKind::Goal ? P.goal_arms : P.arms;
        for (int gi : graph_grasps) {
          const Grasp& g = D.grasps[static_cast<size_t>(gi)];
          if (pp.onTable() && !std::binary_search(usable.begin(), usable.end(), gi)) {
            if (pp.kind == PoseKind::Initial) ++initial_counts[3];
            continue;
          }
          for (int arm : arms) {
            restArms();
            if (!P.mating) setOtherPart();
            const Pose T_tcp = pp.T_world_part * g.T_part_tcp;
            Node n;
            n.pose = pi;
            n.grasp = gi;
            n.arm = arm;
            auto& counts = pp.kind == PoseKind::Goal ? goal_counts : initial_counts;
            const bool count = pp.kind == PoseKind::Initial || pp.kind == PoseKind::Goal;
            if (count) ++counts[0];
            bool reachable = false;
            std::optional<Joint6> q;
            if (pp.onTable()) {
              // At the grasp with the jaw open for the approach, the part free between the fingers.
              partFree(pp.T_world_part);
              setJaw(arm, g.approach_width);
              allowHand(part, arm, true);
              q = freeIk(arm, T_tcp, impl_.home[static_cast<size_t>(arm)], &reachable);
              allowHand(part, arm, false);
              if (q) {
                n.q_grasp = *q;
                auto pre = nearIk(arm, backedOff(T_tcp, opt_.approach_distance_m), n.q_grasp);
                if (!pre)
                  q.reset();
                else
                  n.q_pre = *pre;
              }
              if (q) {
                setArm(arm, n.q_grasp);
                setJaw(arm, g.jaw_width);
                partHeld(arm, g);
                auto lift = nearIk(arm, translated(T_tcp, Eigen::Vector3d(0, 0, opt_.lift_distance_m)), n.q_grasp);
                partFree(pp.T_world_part);
                if (!lift)
                  q.reset();
                else
                  n.q_lift = *lift;
              }
            } else {
              // Held in the air: the part in the hand (it follows each IK candidate); the approach
              // pose clear of the part standing still.
              setJaw(arm, g.jaw_width);
              partHeld(arm, g);
              q = freeIk(arm, T_tcp, impl_.home[static_cast<size_t>(arm)], &reachable);
              if (q && pp.kind == PoseKind::Handover) {
                n.q_grasp = *q;
                setArm(arm, n.q_grasp);
                partFree(pp.T_world_part);
                setJaw(arm, g.approach_width);
                auto pre = nearIk(arm, backedOff(T_tcp, opt_.approach_distance_m), n.q_grasp);
                if (!pre)
                  q.reset();
                else
                  n.q_pre = *pre;
              } else if (q) {
                n.q_grasp = *q;
              }
              if (q && pp.kind == PoseKind::Goal && P.mating) {
                // Straight descent to pre-assembly and on to full insertion, the hand clear of the ghost.
                setArm(arm, n.q_grasp);
                setJaw(arm, g.jaw_width);
                partHeld(arm, g);
                std::string why;
                std::vector<Joint6> descent, insert;
                if (linear(arm, n.q_grasp, P.T_world_preassembly * g.T_part_tcp, descent, why) &&
                    linear(arm, descent.back(), P.T_world_assembled * g.T_part_tcp, insert, why)) {
                  // Overlap-free is not enough: the hand must clear the counterpart (the ghost; its
                  // pair with the held part is allowed) by hand_clearance_m at full insertion.
                  setArm(arm, insert.back());
                  const DistanceResult d = world_.minimumDistance(std::max(opt_.hand_clearance_m, 1e-6));
                  if (opt_.hand_clearance_m > 0.0 && d.found && (d.object_a == *ghost || d.object_b == *ghost)) {
                    q.reset();
                  } else {
                    n.descent = std::move(descent);
                    n.q_inserted = insert.back();
                  }
                } else {
                  q.reset();
                }
              }
              if (q && pp.kind == PoseKind::Goal && !P.mating) {
                // The mating arm descends and inserts next to this hand: check its way down.
                setArm(arm, n.q_grasp);
                setJaw(arm, g.jaw_width);
                partHeld(arm, g);
                world_.allowCollision(part, other_part);
                std::vector<Joint6> way = P.other_goal->descent;
                way.push_back(P.other_goal->q_inserted);
                for (const Joint6& qo : way) {
                  setArm(P.other_arm, qo);
                  if (world_.inCollision()) {
                    q.reset();
                    break;
                  }
                }
                world_.resetCollisionRule(part, other_part);
                setOtherPart();
              }
            }
            if (!q) {
              if (count) ++counts[reachable ? 2 : 1];
              continue;
            }
            n.valid = true;
            G.nodes.push_back(n);
          }
        }
        if (ghost) {
          world_.removePart(*ghost);
          ghost.reset();
        }
      }
      partFree(P.T_world_initial);
      restArms();
    };
    // The initial pose first: when no arm can take the part there, nothing else matters (and it
    // does not change with resampling or with the goal), so the job fails at once.
    buildNodes(0, 1);
    if (G.nodes.empty()) {
      std::ostringstream s;
      s << "no IK-feasible collision-free grasp of " << part << " at its initial pose (" << graph_grasps.size()
        << " grasps: " << initial_counts[3] << " blocked by the table; of " << initial_counts[0]
        << " arm-grasp pairs left, " << initial_counts[1] << " unreachable, " << initial_counts[2] << " in collision)";
      out.failure_reason = s.str();
      out.initial_blocked = true;
      return out;
    }
    buildNodes(1);
    // Placements that lead to the goal. A grasp carries the part from one table pose to another
    // when it is usable on both, so stable placements form a graph of their own (two are linked
    // when they share a usable grasp). A breadth-first search from the grasps taken at the initial
    // pose to the placements on which a goal grasp is usable gives the shortest chains of
    // placements; each is added at fresh table positions (the last on the goal arm's side) with
    // the grasps that link it. Without them a part whose goal grasps are all axial (small
    // connectors, when no handover fits) often has no way to its goal: the most stable placements
    // leave it lying on its side, and few grasps work on it there.
    if (!G.nodes.empty() && !D.placements.empty()) {
      std::set<int> initial_grasps;
      std::map<int, int> goal_grasps;  // grasp -> an arm that ends the job with it
      for (const Node& n : G.nodes) {
        if (n.pose == 0) initial_grasps.insert(n.grasp);
        if (isGoal(n.pose)) goal_grasps.emplace(n.grasp, n.arm);
      }
      const int np = static_cast<int>(D.placements.size());
      std::vector<std::vector<int>> U(static_cast<size_t>(np));
      for (int t = 0; t < np; ++t) {
        U[static_cast<size_t>(t)] = D.placements[static_cast<size_t>(t)].usable_grasps;
        std::sort(U[static_cast<size_t>(t)].begin(), U[static_cast<size_t>(t)].end());
      }
      auto shared = [](const std::vector<int>& a, const std::vector<int>& b) {
        std::vector<int> common;
        std::set_intersection(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(common));
        return common;
      };
      std::vector<int> depth(static_cast<size_t>(np), -1), parent(static_cast<size_t>(np), -1);
      std::vector<int> queue;
      for (int t = 0; t < np; ++t) {
        for (int g : U[static_cast<size_t>(t)]) {
          if (initial_grasps.count(g)) {
            depth[static_cast<size_t>(t)] = 1;
            queue.push_back(t);
            break;
          }
        }
      }
      for (size_t qi = 0; qi < queue.size(); ++qi) {
        const int t = queue[qi];
        for (int t2 = 0; t2 < np; ++t2) {
          if (depth[static_cast<size_t>(t2)] >= 0 ||
              shared(U[static_cast<size_t>(t)], U[static_cast<size_t>(t2)]).empty())
            continue;
          depth[static_cast<size_t>(t2)] = depth[static_cast<size_t>(t)] + 1;
          parent[static_cast<size_t>(t2)] = t;
          queue.push_back(t2);
        }
      }
      std::vector<std::pair<int, int>> targets;  // (goal arm, placement), in BFS order: shortest first
      for (int t : queue) {
        for (int g : U[static_cast<size_t>(t)]) {
          if (auto it = goal_grasps.find(g); it != goal_grasps.end()) {
            targets.push_back({it->second, t});
            break;
          }
        }
      }
      const int first_new = static_cast<int>(G.poses.size());
      std::set<int> added;
      for (const auto& [arm, target] : targets) {
        if (static_cast<int>(added.size()) >= kGoalPlacements) break;
        for (int t = target; t >= 0; t = parent[static_cast<size_t>(t)]) {
          if (added.count(t) || static_cast<int>(added.size()) >= kGoalPlacements) break;
          added.insert(t);
          addPlacementPoses(t, opt_.placement_positions, t == target ? arm : -1);
          // The grasps that carry the part here from the previous placement of the chain (best
          // first), diverse; those from the initial pose are in the graph already.
          const int p = parent[static_cast<size_t>(t)];
          if (p >= 0) {
            const std::vector<int> link =
                diverseGrasps(D.grasps, shared(U[static_cast<size_t>(p)], U[static_cast<size_t>(t)]), 6);
            graph_grasps.insert(graph_grasps.end(), link.begin(), link.end());
          }
        }
      }
      std::sort(graph_grasps.begin(), graph_grasps.end());
      graph_grasps.erase(std::unique(graph_grasps.begin(), graph_grasps.end()), graph_grasps.end());
      if (std::getenv("TWINSERT_PLAN_DEBUG")) {
        std::fprintf(stderr,
                     "[plan] %s build %d: %zu initial grasps, %zu goal grasps, %zu placements reached, targets:",
                     part.c_str(), build, initial_grasps.size(), goal_grasps.size(), queue.size());
        for (const auto& [arm, t] : targets) std::fprintf(stderr, " %d(depth %d)", t, depth[static_cast<size_t>(t)]);
        std::fprintf(stderr, "\n");
      }
      if (static_cast<int>(G.poses.size()) > first_new) buildNodes(first_new);
    }
    // Handover poses made for a pair of grasps: one the giving hand can take at the initial pose,
    // one the goal hand ends with (closing axes perpendicular when that is required), the part
    // turned so that each hand comes in from its own side (approach axes along the line between
    // the arms' bases), at a random roll about that line.
    if (P.handover && directed_handovers > 0) {
      std::vector<std::pair<int, int>> givers, takers;  // (grasp, arm)
      for (const Node& n : G.nodes) {
        if (n.pose == 0) givers.push_back({n.grasp, n.arm});
        if (isGoal(n.pose)) takers.push_back({n.grasp, n.arm});
      }
      std::uniform_real_distribution<double> u(-1.0, 1.0);
      const double sin_tol = std::sin(opt_.perpendicular_tolerance_rad);
      int made = 0;
      for (int attempt = 0;
           attempt < 40 * directed_handovers && made < directed_handovers && !takers.empty() && !givers.empty();
           ++attempt) {
        const auto [gj, taker] = takers[rng() % takers.size()];
        const int giver = 1 - taker;
        int gi = -1;
        // A giver grasp from the initial pose when the other arm can take one there, else any.
        std::vector<int> pool;
        for (const auto& [g, a] : givers)
          if (a == giver) pool.push_back(g);
        if (pool.empty() || (rng() % 3) == 0) pool = graph_grasps;
        gi = pool[rng() % pool.size()];
        const Pose& Ti = D.grasps[static_cast<size_t>(gi)].T_part_tcp;
        const Pose& Tj = D.grasps[static_cast<size_t>(gj)].T_part_tcp;
        if (P.require_perpendicular && std::abs(Ti.linear().col(1).dot(Tj.linear().col(1))) > sin_tol) continue;
        const Eigen::Vector3d ui = Ti.linear().col(2), uj = Tj.linear().col(2);
        if (ui.dot(uj) > -0.2) continue;  // the hands would come from one side
        // Each hand's fingers reach back from its TCP against its approach: the fingertips must not
        // pass each other, or the fingers collide.
        const Eigen::Vector3d pij = Tj.translation() - Ti.translation();
        // A reorientation hands a small block over between opposite faces: the two hands' pads
        // must not overlap along the shared approach axis at all.
        const double apart = P.goal_placement >= 0 ? 2.0 * impl_.gripper.pad().z_max + 0.002 : 0.002;
        if (pij.dot(ui) < apart || -pij.dot(uj) < apart) continue;
        const Eigen::Vector3d c(0.36 + 0.04 * u(rng), 0.05 * u(rng), 1.30 + 0.05 * u(rng));
        Eigen::Vector3d ai = c - impl_.kinematics[static_cast<size_t>(giver)].T_world_base().translation();
        Eigen::Vector3d aj = c - impl_.kinematics[static_cast<size_t>(taker)].T_world_base().translation();
        ai.z() = aj.z() = 0.0;
        const Eigen::Vector3d dw = (ai.normalized() - aj.normalized()).normalized();
        const Eigen::Vector3d dp = (ui - uj).normalized();
        Eigen::Vector3d ep = ui + uj - (ui + uj).dot(dp) * dp;
        if (ep.norm() < 1e-6) ep = dp.unitOrthogonal();
        ep.normalize();
        const Eigen::Vector3d ew =
            Eigen::AngleAxisd(kPi * u(rng), dw).toRotationMatrix() * dw.cross(Eigen::Vector3d::UnitZ()).normalized();
        Eigen::Matrix3d Mw, Mp;
        Mw << dw, ew, dw.cross(ew);
        Mp << dp, ep, dp.cross(ep);
        Pose T = Pose::Identity();
        T.linear() = Mw * Mp.transpose();
        T.translation() = c - T.linear() * (0.5 * (Ti.translation() + Tj.translation()));
        G.poses.push_back({PoseKind::Handover, T, "handover " + std::to_string(++handover_count), -1});
        ++made;
      }
      buildNodes(static_cast<int>(G.poses.size()) - made);
    }
    G.nodes_at_pose.assign(G.poses.size(), {});
    for (int i = 0; i < static_cast<int>(G.nodes.size()); ++i) {
      const Node& n = G.nodes[static_cast<size_t>(i)];
      G.nodes_at_pose[static_cast<size_t>(n.pose)].push_back(i);
      G.nodes_of_grasp[{n.grasp, n.arm}].push_back(i);
    }
    stats_.graph_time_s += secondsSince(tg);
    stats_.graph_nodes += static_cast<int>(G.nodes.size());
    if (std::getenv("TWINSERT_PLAN_DEBUG")) {
      std::fprintf(stderr, "[plan] %s build %d: %zu nodes;", part.c_str(), build, G.nodes.size());
      for (size_t pi = 0; pi < G.poses.size(); ++pi)
        std::fprintf(stderr, " %s:%zu", G.poses[pi].name.c_str(), G.nodes_at_pose[pi].size());
      std::fprintf(stderr, "\n");
    }
    if (G.nodes_at_pose[0].empty()) {
      std::ostringstream s;
      s << "no IK-feasible collision-free grasp of " << part << " at its initial pose (" << graph_grasps.size()
        << " grasps: " << initial_counts[3] << " blocked by the table; of " << initial_counts[0]
        << " arm-grasp pairs left, " << initial_counts[1] << " unreachable, " << initial_counts[2] << " in collision)";
      out.failure_reason = s.str();
      return out;  // the initial pose does not change with resampling
    }
    bool goal_reachable = false;
    for (int pi = 0; pi < static_cast<int>(G.poses.size()); ++pi)
      goal_reachable = goal_reachable || (isGoal(pi) && !G.nodes_at_pose[static_cast<size_t>(pi)].empty());
    if (!goal_reachable) {
      std::ostringstream s;
      s << "no IK-feasible collision-free grasp of " << part;
      if (P.goal_placement >= 0)
        s << " resting in its stable placement " << P.goal_placement << " (of " << goal_counts[0]
          << " arm-grasp pairs clear of the table, " << goal_counts[1] << " unreachable, " << goal_counts[2]
          << " in collision)";
      else
        s << " at its goal pose (of " << goal_counts[0] << " arm-grasp pairs, " << goal_counts[1] << " unreachable, "
          << goal_counts[2] << " in collision or blocked on the way to insertion)";
      out.failure_reason = s.str();
      return out;
    }

    // ---- Edges and costs.
    auto tableOf = [&](int node) {
      return G.poses[static_cast<size_t>(G.nodes[static_cast<size_t>(node)].pose)].onTable();
    };
    auto grasp = [&](int node) -> const Grasp& {
      return D.grasps[static_cast<size_t>(G.nodes[static_cast<size_t>(node)].grasp)];
    };
    auto closingAngle = [&](int a, int b) {
      const double c = std::abs(grasp(a).T_part_tcp.linear().col(1).dot(grasp(b).T_part_tcp.linear().col(1)));
      return std::acos(std::min(1.0, c));
    };
    const double perp_min = kPi / 2 - opt_.perpendicular_tolerance_rad;
    const bool debug = std::getenv("TWINSERT_PLAN_DEBUG") != nullptr;
    std::map<std::string, int> handover_fail_pairs;
    auto handoverValid = [&](int a, int b) {
      const auto key = pairKey(std::min(a, b), std::max(a, b));
      auto it = G.handover_ok.find(key);
      if (it != G.handover_ok.end()) return it->second;
      const Node& na = G.nodes[static_cast<size_t>(a)];
      const Node& nb = G.nodes[static_cast<size_t>(b)];
      const Grasp& ga = grasp(a);
      const Grasp& gb = grasp(b);
      bool ok = true;
      // a holds; b at its grasp (hands both on the part), then b approaching, then a retreating.
      setArm(na.arm, na.q_grasp);
      setJaw(na.arm, ga.jaw_width);
      partHeld(na.arm, ga);
      setArm(nb.arm, nb.q_grasp);
      setJaw(nb.arm, gb.jaw_width);
      allowHand(part, nb.arm, true);
      ok = !world_.inCollision();
      allowHand(part, nb.arm, false);
      if (ok) {
        setArm(nb.arm, nb.q_pre);
        setJaw(nb.arm, gb.approach_width);
        ok = !world_.inCollision();
      }
      if (ok) {
        setArm(nb.arm, nb.q_grasp);
        setJaw(nb.arm, gb.jaw_width);
        partHeld(nb.arm, gb);
        setArm(na.arm, na.q_pre);
        setJaw(na.arm, ga.approach_width);
        ok = !world_.inCollision();
      }
      if (!ok && debug) {
        const auto pairs = world_.collidingPairs();
        if (!pairs.empty()) ++handover_fail_pairs[pairs[0].object_a + "|" + pairs[0].object_b];
      }
      partFree(P.T_world_initial);
      restArms();
      G.handover_ok[key] = ok;
      return ok;
    };
    auto entryQ = [&](int node) -> const Joint6& {
      const Node& n = G.nodes[static_cast<size_t>(node)];
      return tableOf(node) ? n.q_lift : n.q_grasp;
    };
    const int goal_arm_ok_mask = [&] {
      int m = 0;
      for (int a : P.goal_arms) m |= 1 << a;
      return m;
    }();
    const bool need_perp = P.require_perpendicular && P.handover;

    // Costs of the edges (execution-time estimates); -1 = start.
    auto edgeCost = [&](int from, int to, EdgeKind kind) {
      const Node& b = G.nodes[static_cast<size_t>(to)];
      const Grasp& gb = grasp(to);
      (void)gb;
      switch (kind) {
        case EdgeKind::Start:
          return moveTime(b.arm, P.rest[static_cast<size_t>(b.arm)], b.q_pre) + linearTime(opt_.approach_distance_m) +
                 kCloseTime;
        case EdgeKind::Transfer: {
          const Node& a = G.nodes[static_cast<size_t>(from)];
          double c = moveTime(a.arm, entryQ(from), entryQ(to));
          if (tableOf(from)) c += linearTime(opt_.lift_distance_m);
          if (tableOf(to)) c += linearTime(opt_.lift_distance_m);
          return c;
        }
        case EdgeKind::Transit: {
          const Node& a = G.nodes[static_cast<size_t>(from)];
          double c = kOpenTime + 2.0 * linearTime(opt_.approach_distance_m) + kCloseTime;
          if (a.arm == b.arm)
            c += moveTime(a.arm, a.q_pre, b.q_pre);
          else
            c += moveTime(a.arm, a.q_pre, P.rest[static_cast<size_t>(a.arm)]) +
                 moveTime(b.arm, P.rest[static_cast<size_t>(b.arm)], b.q_pre);
          return c;
        }
        case EdgeKind::Handover: {
          const Node& a = G.nodes[static_cast<size_t>(from)];
          return moveTime(b.arm, P.rest[static_cast<size_t>(b.arm)], b.q_pre) + kCloseTime + kOpenTime +
                 2.0 * linearTime(opt_.approach_distance_m) +
                 moveTime(a.arm, a.q_pre, P.rest[static_cast<size_t>(a.arm)]);
        }
      }
      return 0.0;
    };

    // Dijkstra over (node, has perpendicular handover); the start is a virtual node.
    auto search = [&]() {
      const auto ts = Clock::now();
      ++stats_.searches;
      const int N = static_cast<int>(G.nodes.size());
      std::vector<double> dist(static_cast<size_t>(2 * N), std::numeric_limits<double>::infinity());
      std::vector<int> prev(static_cast<size_t>(2 * N), -2);
      using Item = std::pair<double, int>;
      std::priority_queue<Item, std::vector<Item>, std::greater<>> pq;
      auto relax = [&](int from_state, int to_node, int flag, double cost) {
        const int s = to_node * 2 + flag;
        const double d = (from_state < 0 ? 0.0 : dist[static_cast<size_t>(from_state)]) + cost;
        if (d < dist[static_cast<size_t>(s)]) {
          dist[static_cast<size_t>(s)] = d;
          prev[static_cast<size_t>(s)] = from_state;
          pq.push({d, s});
        }
      };
      for (int n : G.nodes_at_pose[0]) {
        if (!G.nodes[static_cast<size_t>(n)].valid || G.deleted.count({-1, n})) continue;
        relax(-1, n, 0, edgeCost(-1, n, EdgeKind::Start));
      }
      int found = -1;
      while (!pq.empty()) {
        const auto [d, s] = pq.top();
        pq.pop();
        if (d > dist[static_cast<size_t>(s)]) continue;
        const int u = s / 2, flag = s % 2;
        const Node& nu = G.nodes[static_cast<size_t>(u)];
        if (isGoal(nu.pose)) {
          if ((!need_perp || flag) && (goal_arm_ok_mask & (1 << nu.arm))) {
            found = s;
            break;
          }
          continue;  // nothing leaves the goal
        }
        // Transfer: same grasp and arm to any other pose (not back to the initial one).
        for (int v : G.nodes_of_grasp[{nu.grasp, nu.arm}]) {
          const Node& nv = G.nodes[static_cast<size_t>(v)];
          if (v == u || nv.pose == 0 || nv.pose == nu.pose || !nv.valid || G.deleted.count({u, v})) continue;
          relax(s, v, flag, edgeCost(u, v, EdgeKind::Transfer));
        }
        const PartPose& pu = G.poses[static_cast<size_t>(nu.pose)];
        if (pu.onTable()) {
          for (int v : G.nodes_at_pose[static_cast<size_t>(nu.pose)]) {
            if (v == u || !G.nodes[static_cast<size_t>(v)].valid || G.deleted.count({u, v})) continue;
            relax(s, v, flag, edgeCost(u, v, EdgeKind::Transit));
          }
        } else if (pu.kind == PoseKind::Handover) {
          for (int v : G.nodes_at_pose[static_cast<size_t>(nu.pose)]) {
            const Node& nv = G.nodes[static_cast<size_t>(v)];
            if (nv.arm == nu.arm || !nv.valid || G.deleted.count({u, v})) continue;
            const int f = flag | (closingAngle(u, v) >= perp_min ? 1 : 0);
            // The pair check is the costly part: only for edges that could improve a distance.
            if (dist[static_cast<size_t>(s)] + edgeCost(u, v, EdgeKind::Handover) >=
                dist[static_cast<size_t>(v * 2 + f)])
              continue;
            if (!handoverValid(u, v)) continue;
            relax(s, v, f, edgeCost(u, v, EdgeKind::Handover));
          }
        }
      }
      SearchPath path;
      if (found >= 0) {
        path.found = true;
        for (int s = found; s >= 0; s = prev[static_cast<size_t>(s)]) path.nodes.push_back(s / 2);
        std::reverse(path.nodes.begin(), path.nodes.end());
      }
      stats_.search_time_s += secondsSince(ts);
      return path;
    };

    // ---- Realise an edge into steps, in the world state the edge implies.
    int regrasp_index = 0;
    auto realize = [&](int from, int to, EdgeKind kind, const std::string& stage, std::vector<PlanStep>& steps,
                       std::string& why) -> bool {
      const Node& b = G.nodes[static_cast<size_t>(to)];
      const Grasp& gb = grasp(to);
      const PartPose& pb = G.poses[static_cast<size_t>(b.pose)];
      const std::uint64_t key = mix(pairKey(from + 1, to) ^ (static_cast<std::uint64_t>(build) << 56));
      std::vector<Joint6> path;
      setOtherPart();
      restArms();
      auto pickUp = [&](int arm, const Joint6& q_from, const std::string& label) {
        // Approach a part standing still (on the table, or held by the other hand).
        setJaw(arm, gb.approach_width);
        steps.push_back(gripperStep(arm, false,
                                    std::min(gb.approach_width, impl_.cell.arm(kArmNames[arm]).jaw_max_width), part,
                                    stage, "open for " + label));
        if (!motion(arm, q_from, b.q_pre, key ^ 1, path, why)) return false;
        steps.push_back(jointStep(arm, path, part, stage, "to above " + label));
        if (!linear(arm, b.q_pre, pb.T_world_part * gb.T_part_tcp, path, why)) return false;
        steps.push_back(linearStep(arm, path, part, stage, "approach " + label));
        steps.push_back(gripperStep(arm, true, gb.jaw_width, part, stage, "close on " + label));
        return true;
      };
      // Let go of the part resting at pp, back off along the hand, and (to_rest) return to rest;
      // where the arm ends.
      auto letGo = [&](int arm, const Joint6& q_at, const Grasp& g, const PartPose& pp, bool to_rest,
                       std::uint64_t motion_key) -> std::optional<Joint6> {
        partFree(pp.T_world_part);
        steps.push_back(gripperStep(arm, false, g.approach_width, part, stage, "release " + part));
        setArm(arm, q_at);
        setJaw(arm, g.approach_width);
        if (!linear(arm, q_at, backedOff(pp.T_world_part * g.T_part_tcp, opt_.approach_distance_m), path, why))
          return std::nullopt;
        steps.push_back(linearStep(arm, path, part, stage, "retreat from " + part));
        const Joint6 q_off = path.back();
        if (!to_rest) return q_off;
        const Joint6& q_rest = P.rest[static_cast<size_t>(arm)];
        if (!motion(arm, q_off, q_rest, motion_key, path, why)) return std::nullopt;
        steps.push_back(jointStep(arm, path, part, stage, "back to rest"));
        setArm(arm, q_rest);
        return q_rest;
      };
      if (kind == EdgeKind::Start) {
        partFree(pb.T_world_part);
        return pickUp(b.arm, P.rest[static_cast<size_t>(b.arm)], part + " at its " + pb.name + " pose");
      }
      const Node& a = G.nodes[static_cast<size_t>(from)];
      const Grasp& ga = grasp(from);
      const PartPose& pa = G.poses[static_cast<size_t>(a.pose)];
      if (kind == EdgeKind::Transfer) {
        setArm(a.arm, a.q_grasp);
        setJaw(a.arm, ga.jaw_width);
        partHeld(a.arm, ga);
        Joint6 q = a.q_grasp;
        if (pa.onTable()) {
          world_.allowCollision(part, "table");
          const bool ok = linear(
              a.arm, a.q_grasp,
              translated(pa.T_world_part * ga.T_part_tcp, Eigen::Vector3d(0, 0, opt_.lift_distance_m)), path, why);
          world_.resetCollisionRule(part, "table");
          if (!ok) return false;
          steps.push_back(linearStep(a.arm, path, part, stage, "lift " + part));
          q = path.back();
        }
        if (!motion(a.arm, q, entryQ(to), key ^ 2, path, why)) return false;
        steps.push_back(jointStep(a.arm, path, part, stage, "carry " + part + " to its " + pb.name + " pose"));
        if (pb.onTable()) {
          setArm(a.arm, b.q_lift);
          world_.allowCollision(part, "table");
          const bool ok = linear(a.arm, b.q_lift, pb.T_world_part * gb.T_part_tcp, path, why);
          world_.resetCollisionRule(part, "table");
          if (!ok) return false;
          steps.push_back(linearStep(a.arm, path, part, stage, "set " + part + " down"));
          // A goal on the table (reorientation): the part stays there, the hand goes back to rest.
          if (isGoal(b.pose) && !letGo(b.arm, Joint6(path.back()), gb, pb, true, key ^ 5)) return false;
        }
        return true;
      }
      if (kind == EdgeKind::Transit) {
        // Let go, back off, and take the new grasp (with the other hand if it is another arm).
        const std::optional<Joint6> q_off = letGo(a.arm, a.q_grasp, ga, pa, a.arm != b.arm, key ^ 3);
        if (!q_off) return false;
        return pickUp(b.arm, a.arm != b.arm ? P.rest[static_cast<size_t>(b.arm)] : *q_off,
                      part + " at its " + pb.name + " pose");
      }
      // Handover: the receiving hand comes in, closes, the giving hand opens and leaves.
      setArm(a.arm, a.q_grasp);
      setJaw(a.arm, ga.jaw_width);
      partHeld(a.arm, ga);
      if (!pickUp(b.arm, P.rest[static_cast<size_t>(b.arm)], part + " held by the " + kArmNames[a.arm] + " hand"))
        return false;
      setArm(b.arm, b.q_grasp);
      setJaw(b.arm, gb.jaw_width);
      partHeld(b.arm, gb);
      steps.push_back(gripperStep(a.arm, false, ga.approach_width, part, stage, "hand over " + part));
      setJaw(a.arm, ga.approach_width);
      if (!linear(a.arm, a.q_grasp, backedOff(pa.T_world_part * ga.T_part_tcp, opt_.approach_distance_m), path, why))
        return false;
      steps.push_back(linearStep(a.arm, path, part, stage, "retreat after the handover"));
      if (!motion(a.arm, path.back(), P.rest[static_cast<size_t>(a.arm)], key ^ 4, path, why)) return false;
      steps.push_back(jointStep(a.arm, path, part, stage, "back to rest"));
      return true;
    };

    // ---- Search, realise, backtrack.
    while (timeLeft()) {
      SearchPath sp = search();
      if (!sp.found) {
        if (debug) {
          std::fprintf(stderr, "[plan] %s build %d: no path; %zu handover pairs checked; failing pairs:", part.c_str(),
                       build, G.handover_ok.size());
          for (const auto& [k, v] : handover_fail_pairs) std::fprintf(stderr, " %s:%d", k.c_str(), v);
          std::fprintf(stderr, "\n");
        }
        last_failure = "no grasp sequence for " + part + (need_perp ? " with a perpendicular handover" : "") +
                       (motion_failure.empty() ? "" : " (last motion failure: " + motion_failure + ")");
        break;
      }
      std::vector<PlanStep> steps;
      std::vector<GraspUse> uses;
      bool ok = true;
      regrasp_index = 0;
      int handovers = 0, placements = 0;
      double best_angle = -1.0;
      const std::string prefix = P.mating ? "mating: " : "assembly: ";
      std::string plain_stage;
      int reorient_stage = 0;
      for (size_t i = 0; i < sp.nodes.size() && ok; ++i) {
        const int to = sp.nodes[i];
        const int from = i == 0 ? -1 : sp.nodes[i - 1];
        const Node& nb = G.nodes[static_cast<size_t>(to)];
        EdgeKind kind = EdgeKind::Start;
        if (from >= 0) {
          const Node& na = G.nodes[static_cast<size_t>(from)];
          if (na.pose != nb.pose)
            kind = EdgeKind::Transfer;
          else
            kind = G.poses[static_cast<size_t>(na.pose)].onTable() ? EdgeKind::Transit : EdgeKind::Handover;
        }
        std::string stage;
        if (kind == EdgeKind::Start) {
          stage = prefix + (P.mating ? "pick-up" : "grasp");
        } else if (kind == EdgeKind::Transfer) {
          if (isGoal(nb.pose)) {
            stage = prefix + "goal";
          } else {
            stage = prefix + "regrasp " + std::to_string(regrasp_index + 1);
          }
        } else {
          stage = prefix + "regrasp " + std::to_string(++regrasp_index);
          if (kind == EdgeKind::Handover) {
            ++handovers;
            best_angle = std::max(best_angle, closingAngle(from, to));
          } else {
            ++placements;
          }
        }
        if (P.goal_placement >= 0) {
          // A reorientation numbers its stages instead: "assembly: reorient 1", 2, ...
          if (stage != plain_stage) ++reorient_stage;
          plain_stage = stage;
          stage = prefix + "reorient " + std::to_string(reorient_stage);
        }
        if (kind == EdgeKind::Start || kind == EdgeKind::Transit || kind == EdgeKind::Handover) {
          GraspUse use;
          use.part = part;
          use.arm = kArmNames[nb.arm];
          use.at = G.poses[static_cast<size_t>(nb.pose)].name;
          use.T_part_tcp = D.grasps[static_cast<size_t>(nb.grasp)].T_part_tcp;
          use.jaw_width_m = D.grasps[static_cast<size_t>(nb.grasp)].jaw_width;
          uses.push_back(use);
        }
        auto cached = G.realized.find({from, to});
        if (cached != G.realized.end()) {
          for (PlanStep s : cached->second) {
            s.stage = stage;
            steps.push_back(std::move(s));
          }
          continue;
        }
        std::vector<PlanStep> edge_steps;
        std::string why;
        if (!timeLeft() || !realize(from, to, kind, stage, edge_steps, why)) {
          ok = false;
          if (!timeLeft()) {
            last_failure = "time budget spent";
            break;
          }
          motion_failure = why;
          G.deleted.insert({from, to});
          ++stats_.edges_deleted;
          break;
        }
        G.realized[{from, to}] = edge_steps;
        for (auto& s : edge_steps) steps.push_back(std::move(s));
      }
      restArms();
      partFree(P.T_world_initial);
      if (!ok) {
        if (last_failure == "time budget spent") break;
        continue;
      }
      out.success = true;
      out.steps = std::move(steps);
      out.grasps = std::move(uses);
      out.goal = G.nodes[static_cast<size_t>(sp.nodes.back())];
      out.T_world_goal_reached = G.poses[static_cast<size_t>(out.goal.pose)].T_world_part;
      out.handovers = handovers;
      out.placements = placements;
      out.best_handover_angle = best_angle;
      stats_.graph_edges += static_cast<int>(G.realized.size());
      return out;
    }
    if (!timeLeft()) break;
  }
  out.failure_reason = last_failure.empty()
                           ? "time budget of " + std::to_string(opt_.time_budget_s) + " s spent planning " + part
                           : last_failure;
  if (!timeLeft() && last_failure.find("time budget") == std::string::npos)
    out.failure_reason += " (time budget of " + std::to_string(opt_.time_budget_s) + " s spent)";
  return out;
}

}  // namespace

AssemblyPlanResult AssemblyPlanner::plan(const AssemblyPlanRequest& request,
                                         const AssemblyPlannerOptions& options) const {
  checkOptions(options);
  const auto t0 = Clock::now();
  const auto deadline =
      t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(options.time_budget_s));
  AssemblyPlanResult result;
  const Impl& I = *impl_;
  result.stats.grasp_analysis_time_s = I.grasp_analysis_s;

  std::array<Joint6, kArmCount> start{request.q_left_start.value_or(I.home[0]),
                                      request.q_right_start.value_or(I.home[1])};

  using Perp = AssemblyPlannerOptions::Perpendicular;
  struct Attempt {
    int mating_arm, turn;
    bool perpendicular;
  };
  PlanningStats stats;
  std::uint64_t attempt_index = 0;
  auto cancelled = [&] { return options.cancel != nullptr && options.cancel->load(); };
  auto goalFor = [&](int mating_arm, int turn) {
    return request.T_world_assembly_goal.value_or(defaultAssemblyGoal(kArmNames[mating_arm], turn));
  };
  enum class Outcome { Planned, AssemblyPartFailed, Failed };
  // The job from the assembly part at T_world_assembly, both hands free at their start: every arm
  // assignment, goal turn and handover constraint in turn until one plans (result.plan, all but
  // its stages) or the budget is spent (`failures` says why). AssemblyPartFailed: some attempt
  // found no way for the assembly part, which a reorientation may give it.
  auto planFrom = [&](const Pose& T_world_assembly, std::string& failures) -> Outcome {
    // The arm whose side of the table the assembly part lies on carries it (it has to reach it).
    std::vector<int> order;
    if (options.mating_arm.empty()) {
      const bool assembly_on_left = T_world_assembly.translation().y() > 0.0;
      order = assembly_on_left ? std::vector<int>{1, 0} : std::vector<int>{0, 1};
    } else {
      order = {options.mating_arm == "left" ? 0 : 1};
    }
    std::vector<Attempt> attempts;
    for (bool perp : {true, false}) {
      if (perp && options.perpendicular_handover == Perp::Off) continue;
      if (!perp && options.perpendicular_handover == Perp::Required) continue;
      for (int turn = 0; turn < (request.T_world_assembly_goal ? 1 : 4); ++turn)
        for (int arm : order) attempts.push_back({arm, turn, perp});
    }
    std::array<bool, kArmCount> assembly_blocked{false, false};  // the assembly part is out of this arm's reach
    bool assembly_failed = false;
    for (const auto& [mating_arm, turn, perpendicular] : attempts) {
      const std::uint64_t salt = attempt_index++;
      const Pose T_goal = goalFor(mating_arm, turn);
      const Pose T_pre = T_goal * I.assembly.preAssemblyPose();
      const Pose T_staging =
          T_goal * I.assembly.preAssemblyPose(I.assembly.pre_assembly_offset + options.staging_offset_m);
      const Pose T_assembled = T_goal * I.assembly.T_assembly_mating;
      const std::string attempt = "with the " + std::string(kArmNames[mating_arm]) + " arm holding the mating part" +
                                  (request.T_world_assembly_goal ? "" : " and goal turn " + std::to_string(turn)) +
                                  (perpendicular ? "" : " without a perpendicular handover");
      if (cancelled()) break;
      JobPlanner jp(I, options, deadline, stats);
      const int assembly_arm = 1 - mating_arm;
      // Mating part: both arms, handover, ends with mating_arm at the staging pose.
      PartProblem M;
      M.mating = true;
      M.part_name = I.assembly.mating.name;
      PartData mating = I.mating;
      mating.graph_grasps =
          graphGrasps(mating.grasps, mating.placements,
                      graspsClearOfTable(I.cell.table.T_world_top.inverse() * request.T_world_mating_initial,
                                         mating.grasps, I.gripper, 0.002),
                      jp.reachingGrasps(mating, T_staging, mating_arm), options.graph_grasps, options.max_placements);
      mating.graph_grasps = withAxial(std::move(mating.graph_grasps), mating.axial_grasps);
      M.data = &mating;
      M.arms = {0, 1};
      M.goal_arms = {mating_arm};
      M.handover = true;
      M.require_perpendicular = perpendicular;
      M.salt = salt;
      M.rest = start;
      M.T_world_initial = request.T_world_mating_initial;
      M.T_world_goal = T_staging;
      M.T_world_preassembly = T_pre;
      M.T_world_assembled = T_assembled;
      M.T_world_other_part = T_world_assembly;
      M.other_radius = I.assembly_part.radius;
      if (assembly_blocked[static_cast<size_t>(assembly_arm)]) continue;  // reason given once already
      PartPlanOutcome mo = jp.solvePart(M);
      if (!mo.success) {
        if (mo.initial_blocked) {
          // Both arms were tried at a pose no attempt changes: stop here with that reason.
          failures = mo.failure_reason;
          return Outcome::Failed;
        }
        failures += std::string(failures.empty() ? "" : "; ") + attempt + ": " + mo.failure_reason;
        if (!jp.timeLeft()) break;
        continue;
      }
      // Assembly part: the other arm alone, pick-and-place regrasp, the mating arm waiting at staging.
      PartProblem A;
      A.mating = false;
      A.part_name = I.assembly.assembly.name;
      PartData assembly_data = I.assembly_part;
      assembly_data.graph_grasps = graphGrasps(assembly_data.grasps, assembly_data.placements,
                                               graspsClearOfTable(I.cell.table.T_world_top.inverse() * T_world_assembly,
                                                                  assembly_data.grasps, I.gripper, 0.002),
                                               jp.reachingGrasps(assembly_data, T_goal, assembly_arm),
                                               options.graph_grasps, options.max_placements);
      A.data = &assembly_data;
      A.arms = {assembly_arm};
      A.goal_arms = {assembly_arm};
      A.handover = options.assembly_part_handover;
      A.require_perpendicular = false;
      A.salt = salt;
      A.rest = start;
      A.T_world_initial = T_world_assembly;
      A.T_world_goal = T_goal;
      A.other_arm = mating_arm;
      A.other_grasp = mo.goal.grasp;
      A.other_goal = &mo.goal;
      PartPlanOutcome ao = jp.solvePart(A);
      if (!ao.success) {
        assembly_failed = true;
        if (ao.initial_blocked) {
          assembly_blocked[static_cast<size_t>(assembly_arm)] = true;
          if (assembly_blocked[0] && assembly_blocked[1]) {
            // Out of both hands' reach where it lies: a reorientation cannot start either.
            failures = ao.failure_reason + " (with either arm)";
            return Outcome::Failed;
          }
        }
        failures += std::string(failures.empty() ? "" : "; ") + attempt + ": " + ao.failure_reason;
        if (!jp.timeLeft()) break;
        continue;
      }
      Plan& plan = result.plan;
      plan.assembly = I.assembly.name;
      plan.mating_part = I.assembly.mating.name;
      plan.assembly_part = I.assembly.assembly.name;
      plan.mating_arm = kArmNames[mating_arm];
      plan.assembly_arm = kArmNames[assembly_arm];
      plan.T_world_assembly_goal = T_goal;
      plan.T_world_mating_preassembly = T_pre;
      plan.insertion_direction_world = (T_goal.linear() * I.assembly.insertion_direction).normalized();
      plan.approach_distance_m = I.assembly.pre_assembly_offset - I.assembly.insertion_depth;
      plan.insertion_depth_m = I.assembly.insertion_depth;
      plan.depth_tolerance_m =
          I.assembly.mating.success_tolerance.axial > 0.0 ? I.assembly.mating.success_tolerance.axial : 0.0005;
      plan.steps = std::move(mo.steps);
      for (auto& s : ao.steps) plan.steps.push_back(std::move(s));
      // The mating arm descends to pre-assembly beside the assembly hand.
      plan.steps.push_back(jp.linearStep(mating_arm, mo.goal.descent, plan.mating_part, "mating: descend",
                                         "down to the pre-assembly pose"));
      PlanStep ins;
      ins.kind = StepKind::Insertion;
      ins.arm = plan.mating_arm;
      ins.part = plan.mating_part;
      ins.stage = "insertion";
      ins.label = "compliant insertion";
      plan.steps.push_back(ins);
      plan.grasps = std::move(mo.grasps);
      for (auto& g : ao.grasps) plan.grasps.push_back(std::move(g));
      plan.handovers = mo.handovers + ao.handovers;
      plan.placements = mo.placements + ao.placements;
      plan.best_handover_angle_rad = mo.best_handover_angle;
      plan.perpendicular_handover = mo.best_handover_angle >= kPi / 2 - options.perpendicular_tolerance_rad - 1e-9;
      if (!perpendicular && options.perpendicular_handover == Perp::Preferred)
        plan.warnings.push_back("no grasp sequence with a perpendicular handover of " + plan.mating_part +
                                " was found (" + failures + "); planned without that constraint");
      return Outcome::Planned;
    }
    return assembly_failed ? Outcome::AssemblyPartFailed : Outcome::Failed;
  };

  std::string failures;
  const Outcome outcome = planFrom(request.T_world_assembly_initial, failures);
  result.success = outcome == Outcome::Planned;
  if (outcome == Outcome::AssemblyPartFailed && !cancelled() && Clock::now() < deadline) {
    // Reorientation (see the header): both hands free, the part handed over in the air (or
    // regrasped on the table) and left resting on another face, then the job again from there.
    const PartData& D = I.assembly_part;
    const std::string& part = I.assembly.assembly.name;
    JobPlanner jr(I, options, deadline, stats);
    // The grasps with which the assembly arm reaches the goal, per arm assignment and goal turn.
    std::vector<std::vector<int>> reaching;
    for (int mating_arm = 0; mating_arm < kArmCount; ++mating_arm) {
      if (!options.mating_arm.empty() && options.mating_arm != kArmNames[mating_arm]) continue;
      for (int turn = 0; turn < (request.T_world_assembly_goal ? 1 : 4); ++turn)
        reaching.push_back(jr.reachingGrasps(D, goalFor(mating_arm, turn), 1 - mating_arm));
    }
    // Candidates: the stable placements on another face, those with the most table-clear grasps
    // that also reach the goal first (none: the move would not help).
    const Eigen::Vector3d up = I.cell.table.T_world_top.linear().col(2);
    const Eigen::Vector3d up_initial = request.T_world_assembly_initial.linear().transpose() * up;
    std::vector<std::pair<size_t, int>> candidates;  // (overlap, placement)
    for (int pl = 0; pl < static_cast<int>(D.placements.size()); ++pl) {
      const StablePlacement& sp = D.placements[static_cast<size_t>(pl)];
      if ((sp.T_table_part.linear().transpose() * Eigen::Vector3d::UnitZ()).dot(up_initial) > std::cos(0.2))
        continue;  // the face it lies on already
      std::vector<int> usable = sp.usable_grasps;
      std::sort(usable.begin(), usable.end());
      size_t overlap = 0;
      for (const std::vector<int>& r : reaching) {
        std::vector<int> common;
        std::set_intersection(usable.begin(), usable.end(), r.begin(), r.end(), std::back_inserter(common));
        overlap = std::max(overlap, common.size());
      }
      if (overlap > 0) candidates.push_back({overlap, pl});
    }
    std::stable_sort(candidates.begin(), candidates.end(),
                     [](const auto& a, const auto& b) { return a.first > b.first; });
    std::string reasons;
    auto reason = [&](const std::string& why) {
      if (!reasons.empty()) reasons += "; ";
      reasons += why;
    };
    const std::vector<int> clear_initial = graspsClearOfTable(
        I.cell.table.T_world_top.inverse() * request.T_world_assembly_initial, D.grasps, I.gripper, 0.002);
    std::uint64_t k = 0;
    for (const auto& [overlap, pl] : candidates) {
      if (cancelled() || !jr.timeLeft()) {
        reason("time budget spent");
        break;
      }
      // Every grasp usable at either end (few on a small block: the handover needs the shallowest,
      // which a diverse subset drops), and their shallow variants (this problem's only).
      PartData data = D;
      std::vector<int> ends = data.placements[static_cast<size_t>(pl)].usable_grasps;
      data.graph_grasps =
          graphGrasps(data.grasps, data.placements, clear_initial, ends, options.graph_grasps, options.max_placements);
      ends.insert(ends.end(), clear_initial.begin(), clear_initial.end());
      for (const Grasp& g : shallowGrasps(I.assembly.assembly, I.gripper, D.grasps, ends)) {
        data.grasps.push_back(g);
        ends.push_back(static_cast<int>(data.grasps.size()) - 1);
      }
      data.graph_grasps = withAxial(std::move(data.graph_grasps), ends);
      PartProblem R;
      R.mating = false;
      R.part_name = part;
      R.data = &data;
      R.arms = R.goal_arms = {0, 1};
      R.handover = true;  // the other hand takes it in the air from a side the table blocked
      R.rest = start;
      R.T_world_initial = request.T_world_assembly_initial;
      R.T_world_other_part = request.T_world_mating_initial;
      R.other_radius = I.mating.radius;
      R.goal_placement = pl;
      R.salt = (std::uint64_t{1} << 32) + k++;  // apart from the attempts' salts
      PartPlanOutcome ro = jr.solvePart(R);
      std::string into = "into stable placement ";
      into += std::to_string(pl);
      if (!ro.success) {
        reason(into + ": " + ro.failure_reason);
        if (ro.initial_blocked) break;  // no hand takes it where it lies: no placement helps
        continue;
      }
      std::string after;
      if (planFrom(ro.T_world_goal_reached, after) == Outcome::Planned) {
        Plan& plan = result.plan;
        for (auto& s : plan.steps) ro.steps.push_back(std::move(s));
        plan.steps = std::move(ro.steps);
        for (auto& g : plan.grasps) ro.grasps.push_back(std::move(g));
        plan.grasps = std::move(ro.grasps);
        plan.handovers += ro.handovers;
        plan.placements += ro.placements + 1;  // set down in its new placement and picked up again
        result.success = true;
        break;
      }
      // The first attempt's reason stands for the rest (they are many and alike).
      const size_t cut = after.find("; ");
      into += ", then ";
      into += after.substr(0, cut);
      if (cut != std::string::npos) into += " (and other attempts)";
      reason(into);
    }
    if (!result.success) {
      failures += "; even after reorienting ";
      failures += part;
      failures += ": ";
      failures += reasons.empty() ? "no stable placement on another face has a table-clear grasp that reaches the goal"
                                  : reasons;
    }
  }
  if (result.success) {
    Plan& plan = result.plan;
    for (const PlanStep& s : plan.steps) {
      if (plan.stages.empty() || plan.stages.back().name != s.stage) plan.stages.push_back({s.stage, 0.0, 0});
      plan.stages.back().estimated_time_s += s.duration_s;
      ++plan.stages.back().steps;
    }
  } else {
    result.failure_reason = cancelled()        ? "planning cancelled"
                            : failures.empty() ? "time budget spent before planning started"
                                               : failures;
  }
  result.stats = stats;
  result.stats.grasp_analysis_time_s = I.grasp_analysis_s;
  result.stats.total_time_s = secondsSince(t0);
  return result;
}

TablePoses sampleTablePoses(const AssemblyPlanner& planner, const core::CellDescription& cell, std::uint64_t seed) {
  std::mt19937_64 rng(mix(seed ^ 0x7ab1e));
  const core::AssemblyModel& A = planner.assembly();
  std::uniform_real_distribution<double> ux(0.22, 0.38), uy(0.08, 0.24), uyaw(-kPi, kPi);
  const GripperModel gripper = GripperModel::fromRobotModel(*cell.arm("left").model);
  std::array<core::ArmKinematics, kArmCount> kin{cell.arm("left").kinematics(), cell.arm("right").kinematics()};
  auto radius = [](const core::PartModel& p) {
    double r = 0.0;
    for (const auto& v : p.mesh.vertices) r = std::max(r, v.norm());
    return r;
  };
  const double r_m = radius(A.mating), r_a = radius(A.assembly);
  // A pose is kept when some arm reaches some usable grasp there (top-down reach varies with yaw).
  auto reachable = [&](const Pose& T_world_part, bool mating) {
    const auto& grasps = planner.grasps(mating);
    const Pose T_table_part = cell.table.T_world_top.inverse() * T_world_part;
    for (int gi : graspsClearOfTable(T_table_part, grasps, gripper, 0.002)) {
      for (int a = 0; a < kArmCount; ++a) {
        if (!kin[static_cast<size_t>(a)]
                 .solveTcp(T_world_part * grasps[static_cast<size_t>(gi)].T_part_tcp,
                           cell.arms[static_cast<size_t>(a)].home_q)
                 .empty())
          return true;
      }
    }
    return false;
  };
  TablePoses out;
  const double side = rng() & 1 ? 1.0 : -1.0;  // mating part on this side, the assembly part on the other
  for (int which = 0; which < 2; ++which) {
    const bool mating = which == 0;
    const auto& places = planner.placements(mating);
    if (places.empty()) throw std::invalid_argument("sampleTablePoses: a part has no stable placement");
    for (int attempt = 0;; ++attempt) {
      if (attempt > 1000)
        throw std::runtime_error("sampleTablePoses: no reachable table pose found for " +
                                 (mating ? A.mating.name : A.assembly.name));
      // The four most stable placements first; later ones (e.g. a tall part standing) when those
      // leave no reachable grasp.
      const int pl = static_cast<int>(rng() % std::min<size_t>(places.size(), attempt < 200 ? 4 : 32));
      Pose T_table = Pose::Identity();
      T_table.translation() = Eigen::Vector3d(ux(rng), (mating ? side : -side) * uy(rng), cell.table.topHeight());
      T_table.linear() = Eigen::AngleAxisd(uyaw(rng), Eigen::Vector3d::UnitZ()).toRotationMatrix();
      const Pose T = T_table * places[static_cast<size_t>(pl)].T_table_part;
      if (!mating && (T.translation().head<2>() - out.T_world_mating.translation().head<2>()).norm() < r_m + r_a + 0.03)
        continue;
      if (!reachable(T, mating)) continue;
      (mating ? out.T_world_mating : out.T_world_assembly) = T;
      (mating ? out.mating_placement : out.assembly_placement) = pl;
      break;
    }
  }
  return out;
}

}  // namespace twinsert::planning
