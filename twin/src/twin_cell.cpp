#include "twinsert/twin/twin_cell.hpp"

#include <BulletCollision/NarrowPhaseCollision/btGjkEpaPenetrationDepthSolver.h>
#include <btBulletDynamicsCommon.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>
#include <stdexcept>
#include <thread>

#include "bullet_shapes.hpp"
#include "convex_pair_algorithm.hpp"
#include "feature_contact.hpp"

namespace twinsert::twin {

using core::Pose;
using core::Vector6d;
using detail::toBt;
using detail::toEigen;

namespace {

constexpr double kGravity = 9.81;
// Collision groups: robot links touch dynamic parts; the tool (gripper and fingers) also touches
// static bodies (table, torso, fixtures, fixed parts), where Bullet gives kinematic-static pairs
// contact points but no response, and the twin turns their penetration into a wrist load.
constexpr int kGroupStatic = 1 << 0;
constexpr int kGroupRobot = 1 << 1;
constexpr int kGroupPart = 1 << 2;
constexpr int kGroupTool = 1 << 3;
// A finger counts as touching a part when the surfaces are this close (within the contact slop).
constexpr double kTouchDistance = 2e-5;

// Independent random streams per purpose, so adding a part does not change the sensor noise.
std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

Eigen::Vector3d crossMoment(const Eigen::Vector3d& r, const Eigen::Vector3d& f) { return r.cross(f); }

enum class BodyKind { Static, ArmLink, Part };

// Caps the contact breaking threshold of every manifold. Bullet keeps a contact point while it
// stays within the threshold (by default 2 % of the shape's size, a few tenths of a millimetre for
// our parts) and re-measures it along its old normal: a point made on an entry chamfer then slides
// down a wall with its 45-degree normal and reads as penetration, which jams a peg in a 0.1 mm
// clearance. A cap of a few margins keeps only points that are still where the surfaces are.
class CappedDispatcher : public btCollisionDispatcher {
 public:
  CappedDispatcher(btCollisionConfiguration* c, double cap) : btCollisionDispatcher(c), cap_(cap) {}
  btPersistentManifold* getNewManifold(const btCollisionObject* b0, const btCollisionObject* b1) override {
    btPersistentManifold* m = btCollisionDispatcher::getNewManifold(b0, b1);
    if (cap_ > 0.0 && m->getContactBreakingThreshold() > cap_) m->setContactBreakingThreshold(cap_);
    return m;
  }

  // Bodies whose contact the feature model makes (feature_contact.hpp). The model must outlive
  // every algorithm the dispatcher creates for the pair.
  void registerFeaturePair(const detail::FeaturePairModel* model) { feature_pairs_.push_back(model); }

  // A registered pair, as the broadphase hands it over (each body with its own shape, not a
  // compound's child), gets the feature contact algorithm; everything else Bullet's.
  btCollisionAlgorithm* findAlgorithm(const btCollisionObjectWrapper* w0, const btCollisionObjectWrapper* w1,
                                      btPersistentManifold* shared, ebtDispatcherQueryType type) override {
    if (type == BT_CONTACT_POINT_ALGORITHMS && !feature_pairs_.empty() &&
        w0->getCollisionShape() == w0->getCollisionObject()->getCollisionShape() &&
        w1->getCollisionShape() == w1->getCollisionObject()->getCollisionShape()) {
      const btCollisionObject* o0 = w0->getCollisionObject();
      const btCollisionObject* o1 = w1->getCollisionObject();
      for (const detail::FeaturePairModel* m : feature_pairs_) {
        if ((m->a.object == o0 && m->b.object == o1) || (m->a.object == o1 && m->b.object == o0)) {
          btCollisionAlgorithmConstructionInfo ci(this, -1);
          ci.m_manifold = shared;
          return detail::createFeatureContactAlgorithm(ci, w0, w1, *m);
        }
      }
    }
    return btCollisionDispatcher::findAlgorithm(w0, w1, shared, type);
  }

 private:
  double cap_;
  std::vector<const detail::FeaturePairModel*> feature_pairs_;
};

// Bullet gives a contact the product of its two bodies' friction coefficients, so two parts of
// 0.5 touched at 0.25 and the trials' sampled part friction of 0.3-0.8 acted as 0.09-0.64. The
// twin's coefficients are per material: a contact gets the geometric mean sqrt(mu_a mu_b) (two
// bodies of the same value: that value), written on every contact point after the narrow phase and
// before the solver reads it.
class TwinWorld final : public btDiscreteDynamicsWorld {
 public:
  using btDiscreteDynamicsWorld::btDiscreteDynamicsWorld;
  void performDiscreteCollisionDetection() override {
    btDiscreteDynamicsWorld::performDiscreteCollisionDetection();
    btDispatcher* d = getDispatcher();
    for (int i = 0; i < d->getNumManifolds(); ++i) {
      btPersistentManifold* m = d->getManifoldByIndexInternal(i);
      const double mu = std::sqrt(m->getBody0()->getFriction() * m->getBody1()->getFriction());
      for (int k = 0; k < m->getNumContacts(); ++k) m->getContactPoint(k).m_combinedFriction = mu;
    }
  }
};

}  // namespace

struct TwinCell::Impl {
  struct Body {
    std::string name;
    BodyKind kind = BodyKind::Static;
    int arm = -1;       // ArmLink: owning arm
    bool tool = false;  // ArmLink below the wrist sensor (gripper, fingers)
    int link = -1;      // ArmLink: model link index
    int part = -1;      // Part: part index
    detail::OwnedCompound shape;
    std::unique_ptr<btRigidBody> body;
  };

  struct Part {
    std::string name;
    std::shared_ptr<const PartSpec> spec;  // for the feature model of pairs with later parts
    double margin_m = 0.0;
    int body = -1;
    Pose T_body_part = Pose::Identity();  // part frame in the body (principal centre-of-mass) frame
    bool dynamic = false;
  };

  struct Arm {
    const core::ArmDescription* desc = nullptr;
    core::ArmKinematics nominal;  // what the robot believes: calibrated base, URDF tool
    Pose T_world_base_true = Pose::Identity();
    core::ArmLimits limits;
    JointServo servo;
    FtSensorModel ft;
    std::array<int, 6> q_index{};  // arm joints in the model's actuated vector
    int finger_q_index = -1;
    Eigen::VectorXd q_full;
    std::vector<Pose> T_base_link;
    std::vector<int> link_body;  // per model link: body index or -1
    int sensor_link = -1, tcp_link = -1, gripper_link = -1;
    int finger_body[2] = {-1, -1};
    int gripper_body = -1;
    std::vector<int> tool_links;  // links whose mass is carried by the sensor
    std::vector<Eigen::Vector3d> tool_com_prev, tool_com_prev2;
    int tool_history = 0;
    // Gripper state: opening of one finger (jaw = 2×), like the URDF's finger_joint.
    double finger = 0.0;
    double finger_target = 0.0;
    double finger_speed = 0.025;
    double grip_force = 50.0;
    core::GripperStatus gripper_status = core::GripperStatus::AtTarget;
    int held_part = -1;
    std::unique_ptr<btGeneric6DofSpring2Constraint> hold;
    btJointFeedback hold_feedback;
    int touching[2] = {-1, -1};  // part each finger touches this step
    long slip_events = 0;        // grasp overloads since the start
    // Command bookkeeping.
    bool has_target = false;
    core::Joint6 last_target = core::Joint6::Zero();
    core::RobotMode robot_mode = core::RobotMode::Running;
    core::SafetyMode safety_mode = core::SafetyMode::Normal;
    // Wrench bookkeeping.
    Vector6d wrench_step = Vector6d::Zero();
    Vector6d wrench_sum = Vector6d::Zero();
    Vector6d wrench_period = Vector6d::Zero();
    int wrench_count = 0;
    // External force of the last substeps, for the protective stop's window (a ring).
    std::vector<Eigen::Vector3d> stop_window;
    std::size_t stop_window_next = 0;
    // The mean external force over the protective stop's window, this substep's included.
    double windowedForce(const Eigen::Vector3d& force) {
      if (stop_window.empty()) return force.norm();
      stop_window[stop_window_next] = force;
      stop_window_next = (stop_window_next + 1) % stop_window.size();
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      for (const Eigen::Vector3d& f : stop_window) sum += f;
      return sum.norm() / static_cast<double>(stop_window.size());
    }

    Arm(const core::ArmDescription& d, const core::ArmKinematics& kin, const ServoParams& sp,
        const core::Joint6& qd_max, const core::Joint6& lo, const core::Joint6& hi, const FtSensorParams& fp,
        std::uint64_t seed)
        : desc(&d), nominal(kin), servo(sp, qd_max, lo, hi, d.home_q), ft(fp, seed) {}
  };

  std::unique_ptr<btDefaultCollisionConfiguration> collision_config;
  btGjkEpaPenetrationDepthSolver pd_solver;  // as the default configuration's
  std::unique_ptr<detail::SeparatingAxisHullCreateFunc> hull_pair_create;
  std::unique_ptr<CappedDispatcher> dispatcher;
  // Declared before the world, so that they outlive the algorithms the world's pairs hold.
  std::vector<std::unique_ptr<detail::FeaturePairModel>> feature_pairs;
  std::unique_ptr<btDbvtBroadphase> broadphase;
  std::unique_ptr<btSequentialImpulseConstraintSolver> solver;
  std::unique_ptr<btDiscreteDynamicsWorld> world;
  std::vector<Body> bodies;
  std::vector<Part> parts;
  std::vector<Arm> arms;
  std::mt19937_64 rng_placement, rng_grasp;
  int substeps = 8;
  std::chrono::steady_clock::time_point wall_start;
  long long cycles = 0;
  std::vector<Eigen::Vector3d> sensor_origin;  // per arm, reused every step

  // A tool link (gripper or finger) against a static body. Both are immovable, so Bullet gives the
  // pair contact points but the solver skips it; the twin reads the points' penetration as a stiff
  // contact (see normalImpulse) that loads the wrist sensor without pushing the arm back.
  bool toolStatic(const btPersistentManifold* pm) const {
    const Body& a = bodies[static_cast<size_t>(pm->getBody0()->getUserIndex())];
    const Body& b = bodies[static_cast<size_t>(pm->getBody1()->getUserIndex())];
    return (a.kind == BodyKind::ArmLink && a.tool && b.kind == BodyKind::Static) ||
           (b.kind == BodyKind::ArmLink && b.tool && a.kind == BodyKind::Static);
  }

  // Normal impulse of a contact point over the last step: the solver's, or for a tool-static pair
  // stiffness × penetration × step shared over the manifold's penetrating points, so that one
  // finger on the table is one spring of that stiffness whatever number of points Bullet keeps.
  static double normalImpulse(bool tool_static, const btPersistentManifold* pm, const btManifoldPoint& pt,
                              double stiffness, double h) {
    if (!tool_static) return pt.getAppliedImpulse();
    int n = 0;
    for (int k = 0; k < pm->getNumContacts(); ++k) n += pm->getContactPoint(k).getDistance() < 0.0 ? 1 : 0;
    return n > 0 ? stiffness * std::max(0.0, -pt.getDistance()) * h / n : 0.0;
  }

  ~Impl() {
    if (!world) return;
    for (auto& a : arms)
      if (a.hold) world->removeConstraint(a.hold.get());
    for (auto& b : bodies) world->removeRigidBody(b.body.get());
  }

  int addBody(Body&& b, const Pose& T_world_body, double mass, const Eigen::Vector3d& inertia_diag, int group, int mask,
              double friction) {
    btVector3 inertia = toBt(inertia_diag);
    btRigidBody::btRigidBodyConstructionInfo info(mass, nullptr, b.shape.compound.get(), inertia);
    info.m_startWorldTransform = toBt(T_world_body);
    info.m_friction = friction;
    info.m_restitution = 0.0;
    b.body = std::make_unique<btRigidBody>(info);
    b.body->setUserIndex(static_cast<int>(bodies.size()));
    // Sleeping would freeze a resting part and hide drift; the cell is small enough to keep awake.
    b.body->setActivationState(DISABLE_DEACTIVATION);
    if (b.kind == BodyKind::ArmLink) {
      b.body->setCollisionFlags(b.body->getCollisionFlags() | btCollisionObject::CF_KINEMATIC_OBJECT);
    }
    world->addRigidBody(b.body.get(), group, mask);
    bodies.push_back(std::move(b));
    return static_cast<int>(bodies.size()) - 1;
  }

  // Drops what the arm holds: the grasp constraint goes, finger contacts with the part come back.
  void release(Arm& arm) {
    if (arm.held_part < 0) return;
    world->removeConstraint(arm.hold.get());
    arm.hold.reset();
    btRigidBody* pb = bodies[parts[arm.held_part].body].body.get();
    for (int f : arm.finger_body) pb->setIgnoreCollisionCheck(bodies[f].body.get(), false);
    arm.held_part = -1;
    arm.gripper_status = core::GripperStatus::Moving;
  }

  void updateArmKinematics(Arm& arm) {
    for (int i = 0; i < 6; ++i) arm.q_full[arm.q_index[i]] = arm.servo.q()[i];
    arm.q_full[arm.finger_q_index] = arm.finger;
    arm.desc->model->linkPoses(arm.q_full, arm.T_base_link);
  }

  Pose worldLink(const Arm& arm, int link) const { return arm.T_world_base_true * arm.T_base_link[link]; }

  // Moves the kinematic link bodies; Bullet derives their velocities from the previous pose when it
  // steps, so contacts see the true link motion.
  void placeArmBodies(Arm& arm) {
    for (size_t l = 0; l < arm.link_body.size(); ++l) {
      if (arm.link_body[l] < 0) continue;
      bodies[arm.link_body[l]].body->setWorldTransform(toBt(worldLink(arm, static_cast<int>(l))));
    }
  }
};

TwinCell::TwinCell(const core::CellDescription& cell, const TwinConfig& config)
    : impl_(std::make_unique<Impl>()), cell_(cell), config_(config) {
  const double ratio = config_.control_period_s / config_.physics_dt_s;
  if (config_.physics_dt_s <= 0.0 || config_.physics_dt_s > 0.001 + 1e-12) {
    throw std::invalid_argument("TwinConfig: physics_dt_s must be in (0, 0.001] (at least 1 kHz)");
  }
  if (std::abs(ratio - std::round(ratio)) > 1e-9 || ratio < 1.0) {
    throw std::invalid_argument("TwinConfig: control_period_s must be a whole multiple of physics_dt_s");
  }
  if (!(config_.protective_stop_window_s >= 0.0 && config_.protective_stop_window_s <= 0.1)) {
    throw std::invalid_argument("TwinConfig: protective_stop_window_s must be in [0, 0.1]");
  }
  for (const auto& [name, delta] : config_.errors.base_error_by_arm) {
    if (cell_.armIndex(name) < 0)
      throw std::invalid_argument("TwinConfig: errors.base_error_by_arm names arm '" + name + "', not in the cell");
    if (!delta.matrix().allFinite())
      throw std::invalid_argument("TwinConfig: errors.base_error_by_arm['" + name + "'] is not finite");
  }
  Impl& w = *impl_;
  w.substeps = static_cast<int>(std::round(ratio));
  w.rng_placement.seed(splitmix64(config_.seed ^ 0x1001));
  w.rng_grasp.seed(splitmix64(config_.seed ^ 0x2002));
  std::mt19937_64 rng_base(splitmix64(config_.seed ^ 0x3003));

  w.collision_config = std::make_unique<btDefaultCollisionConfiguration>();
  w.dispatcher = std::make_unique<CappedDispatcher>(w.collision_config.get(), config_.contact_breaking_threshold_m);
  // Hull against hull (every piece of every part) through GJK behind a per-pair separating-axis
  // cull (convex_pair_algorithm.cpp): the same contacts, most far pairs of a peg in its hole skipped.
  w.hull_pair_create = std::make_unique<detail::SeparatingAxisHullCreateFunc>(&w.pd_solver);
  detail::registerHullPairAlgorithm(*w.dispatcher, *w.hull_pair_create);
  w.broadphase = std::make_unique<btDbvtBroadphase>();
  w.solver = std::make_unique<btSequentialImpulseConstraintSolver>();
  w.world =
      std::make_unique<TwinWorld>(w.dispatcher.get(), w.broadphase.get(), w.solver.get(), w.collision_config.get());
  w.world->setGravity(btVector3(0, 0, -kGravity));
  btContactSolverInfo& si = w.world->getSolverInfo();
  si.m_numIterations = config_.solver_iterations;
  si.m_erp2 = config_.erp2;
  si.m_linearSlop = config_.linear_slop_m;
  si.m_splitImpulse = 1;
  si.m_splitImpulsePenetrationThreshold = config_.split_impulse_threshold_m;
  // Two friction directions per contact point: one alone lets resting parts creep sideways.
  si.m_solverMode |= SOLVER_USE_2_FRICTION_DIRECTIONS;

  // Table and fixtures: static boxes.
  {
    Impl::Body b;
    b.name = "table";
    core::CollisionGeometry g;
    g.type = core::GeometryType::Box;
    g.box_size = Eigen::Vector3d(cell_.table.size.x(), cell_.table.size.y(), cell_.table.thickness);
    b.shape = detail::buildCompound({g}, Pose::Identity(), config_.part_margin_m);
    Pose T = cell_.table.T_world_top;
    T.translation() -= T.linear().col(2) * (0.5 * cell_.table.thickness);
    w.addBody(std::move(b), T, 0.0, Eigen::Vector3d::Zero(), kGroupStatic, kGroupPart | kGroupTool,
              config_.table_friction);
  }
  for (const auto& f : cell_.fixtures) {
    Impl::Body b;
    b.name = f.name;
    core::CollisionGeometry g;
    g.type = core::GeometryType::Box;
    g.box_size = f.size;
    b.shape = detail::buildCompound({g}, Pose::Identity(), config_.part_margin_m);
    w.addBody(std::move(b), f.T_world_box, 0.0, Eigen::Vector3d::Zero(), kGroupStatic, kGroupPart | kGroupTool,
              config_.table_friction);
  }

  std::normal_distribution<double> normal(0.0, 1.0);
  for (size_t ai = 0; ai < cell_.arms.size(); ++ai) {
    const core::ArmDescription& d = cell_.arms[ai];
    const core::RobotModel& model = *d.model;
    arm_names_.push_back(d.name);
    const core::ArmLimits lim = core::armLimitsOf(d);
    const std::uint64_t ft_seed = splitmix64(config_.seed ^ (0x4004 + ai));
    w.arms.emplace_back(d, d.kinematics(), config_.servo, lim.qd_max, lim.q_lower, lim.q_upper, config_.ft_sensor,
                        ft_seed);
    Impl::Arm& arm = w.arms.back();
    arm.limits = lim;
    arm.stop_window.assign(
        static_cast<std::size_t>(std::max(1.0, std::round(config_.protective_stop_window_s / config_.physics_dt_s))),
        Eigen::Vector3d::Zero());
    // Calibration error: the true base differs from the calibrated one by a small rigid motion.
    Eigen::Vector3d dp, dr;
    for (int i = 0; i < 3; ++i) dp[i] = config_.errors.base_position_sigma_m * normal(rng_base);
    for (int i = 0; i < 3; ++i) dr[i] = config_.errors.base_rotation_sigma_rad * normal(rng_base);
    Pose delta = Pose::Identity();
    if (dr.norm() > 0.0) delta.linear() = Eigen::AngleAxisd(dr.norm(), dr.normalized()).toRotationMatrix();
    delta.translation() = dp;
    arm.T_world_base_true = d.T_world_base * delta;
    if (const auto given = config_.errors.base_error_by_arm.find(d.name);
        given != config_.errors.base_error_by_arm.end())
      arm.T_world_base_true = arm.T_world_base_true * given->second;

    for (int i = 0; i < 6; ++i) arm.q_index[i] = model.joint(d.arm_joints[static_cast<size_t>(i)]).actuated_index;
    const core::Joint& fj = model.joint(d.finger_joint);
    arm.finger_q_index = fj.actuated_index;
    arm.finger = fj.upper;  // start open
    arm.finger_target = fj.upper;
    arm.q_full = Eigen::VectorXd::Zero(model.actuatedCount());
    arm.sensor_link = model.linkIndex(d.sensor_link);
    arm.tcp_link = model.linkIndex(d.tcp_link);
    arm.gripper_link = fj.parent_link;
    if (arm.sensor_link < 0 || arm.tcp_link < 0) throw std::invalid_argument("arm model lacks sensor or tcp link");
    // The tool side is the gripper base and everything below it.
    std::vector<bool> tool(model.links().size(), false);
    for (size_t l = 0; l < model.links().size(); ++l) {
      const core::Link& link = model.links()[l];
      tool[l] = static_cast<int>(l) == arm.gripper_link ||
                (link.parent_joint >= 0 && tool[model.joints()[link.parent_joint].parent_link]);
      if (tool[l] && link.inertial) arm.tool_links.push_back(static_cast<int>(l));
    }
    arm.tool_com_prev.assign(arm.tool_links.size(), Eigen::Vector3d::Zero());
    arm.tool_com_prev2.assign(arm.tool_links.size(), Eigen::Vector3d::Zero());
    w.updateArmKinematics(arm);

    arm.link_body.assign(model.links().size(), -1);
    for (size_t l = 0; l < model.links().size(); ++l) {
      const core::Link& link = model.links()[l];
      if (link.collisions.empty()) continue;
      Impl::Body b;
      b.name = d.name + "/" + link.name;
      b.kind = BodyKind::ArmLink;
      b.arm = static_cast<int>(ai);
      b.tool = tool[l];
      b.link = static_cast<int>(l);
      b.shape = detail::buildCompound(link.collisions, Pose::Identity(), config_.part_margin_m);
      const bool is_tool = tool[l];
      const int bi = w.addBody(std::move(b), w.worldLink(arm, static_cast<int>(l)), 0.0, Eigen::Vector3d::Zero(),
                               is_tool ? (kGroupRobot | kGroupTool) : kGroupRobot,
                               is_tool ? (kGroupPart | kGroupStatic) : kGroupPart, config_.finger_friction);
      arm.link_body[l] = bi;
      if (static_cast<int>(l) == arm.gripper_link) arm.gripper_body = bi;
    }
    // Fingers: the child links of the finger joint and of the joints that mimic it.
    int nf = 0;
    for (const auto& j : model.joints()) {
      const bool finger = j.name == d.finger_joint || (j.mimic && j.mimic->joint == d.finger_joint);
      if (finger && nf < 2 && arm.link_body[j.child_link] >= 0) arm.finger_body[nf++] = arm.link_body[j.child_link];
    }
    if (nf != 2 || arm.gripper_body < 0) throw std::invalid_argument("arm model needs a gripper with two fingers");
  }
  w.wall_start = std::chrono::steady_clock::now();
}

TwinCell::~TwinCell() = default;

core::ArmLimits TwinCell::limits(int arm) const { return impl_->arms.at(static_cast<size_t>(arm)).limits; }

core::ArmState TwinCell::read(int arm_index) const {
  const Impl::Arm& arm = impl_->arms.at(static_cast<size_t>(arm_index));
  core::ArmState s;
  s.time_s = time_s_;
  s.q = arm.servo.q();
  s.qd = arm.servo.qd();
  s.q_target = arm.servo.target();
  s.T_world_tcp = arm.nominal.tcpInWorld(s.q);
  s.wrench_sensor = arm.ft.reading();
  s.gripper_width_m = 2.0 * arm.finger;
  s.gripper_status = arm.gripper_status;
  s.robot_mode = arm.robot_mode;
  s.safety_mode = arm.safety_mode;
  return s;
}

core::WriteResult TwinCell::write(int arm_index, const core::ArmCommand& command) {
  if (arm_index < 0 || arm_index >= static_cast<int>(impl_->arms.size())) {
    return core::WriteResult::fail(core::CommandError::UnknownArm, "no arm with index " + std::to_string(arm_index));
  }
  Impl::Arm& arm = impl_->arms[static_cast<size_t>(arm_index)];
  if (command.motion == core::MotionCommand::Servo &&
      (arm.safety_mode != core::SafetyMode::Normal || arm.robot_mode != core::RobotMode::Running)) {
    return core::WriteResult::fail(core::CommandError::NotReady, "arm '" + arm_names_[static_cast<size_t>(arm_index)] +
                                                                     "' is not running normally (safety mode " +
                                                                     std::to_string(static_cast<int>(arm.safety_mode)) +
                                                                     ")");
  }
  const core::Joint6 reference = arm.has_target ? arm.last_target : arm.servo.q();
  core::WriteResult r = core::validateArmCommand(command, arm.limits, reference, config_.control_period_s);
  if (!r.ok()) return r;
  if (command.motion == core::MotionCommand::Servo) {
    arm.last_target = command.q_servo;
    arm.has_target = true;
    arm.servo.setTarget(arm.last_target);
  } else if (command.motion == core::MotionCommand::Stop) {
    arm.servo.stop();
    arm.has_target = false;
  }
  if (command.gripper) {
    arm.finger_target = 0.5 * command.gripper->width_m;
    arm.finger_speed = 0.5 * command.gripper->speed_mps;
    arm.grip_force = command.gripper->force_n;
    if (std::abs(arm.finger_target - arm.finger) > 1e-12 && arm.held_part < 0) {
      arm.gripper_status = core::GripperStatus::Moving;
    }
  }
  if (command.zero_wrist_sensor) arm.ft.zero();
  return r;
}

core::WriteResult TwinCell::unlockProtectiveStop(int arm_index) {
  if (arm_index < 0 || arm_index >= static_cast<int>(impl_->arms.size())) {
    return core::WriteResult::fail(core::CommandError::UnknownArm, "no arm with index " + std::to_string(arm_index));
  }
  Impl::Arm& arm = impl_->arms[static_cast<size_t>(arm_index)];
  if (arm.safety_mode == core::SafetyMode::ProtectiveStop) {
    if (!arm.servo.qd().isZero(0.0)) {
      return core::WriteResult::fail(core::CommandError::NotReady, "arm is still braking");
    }
    arm.safety_mode = core::SafetyMode::Normal;
    // The forces that tripped the stop are history: a fresh window after the unlock.
    std::fill(arm.stop_window.begin(), arm.stop_window.end(), Eigen::Vector3d::Zero());
  }
  return {};
}

void TwinCell::resetArm(int arm_index, const core::Joint6& q) {
  Impl& w = *impl_;
  Impl::Arm& arm = w.arms.at(static_cast<size_t>(arm_index));
  arm.servo.resetTo(q);
  arm.has_target = false;
  arm.tool_history = 0;
  w.updateArmKinematics(arm);
  // Place the bodies twice so the velocity Bullet derives from the pose change is zero.
  for (size_t l = 0; l < arm.link_body.size(); ++l) {
    if (arm.link_body[l] < 0) continue;
    btRigidBody* b = w.bodies[arm.link_body[l]].body.get();
    b->setWorldTransform(toBt(w.worldLink(arm, static_cast<int>(l))));
    b->setInterpolationWorldTransform(b->getWorldTransform());
  }
}

int TwinCell::addPart(const PartSpec& spec, const Pose& T_world_part_nominal, bool apply_placement_error) {
  Impl& w = *impl_;
  if (partIndex(spec.name) >= 0) throw std::invalid_argument("part '" + spec.name + "' already exists");
  if (spec.geometry.empty()) throw std::invalid_argument("part '" + spec.name + "' has no collision geometry");
  if (spec.mass_kg < 0.0) throw std::invalid_argument("part '" + spec.name + "' has negative mass");
  Pose T_world_part = T_world_part_nominal;
  if (apply_placement_error) {
    std::normal_distribution<double> n(0.0, 1.0);
    const double dx = config_.errors.part_position_sigma_m * n(w.rng_placement);
    const double dy = config_.errors.part_position_sigma_m * n(w.rng_placement);
    const double yaw = config_.errors.part_yaw_sigma_rad * n(w.rng_placement);
    T_world_part.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * T_world_part.linear();
    T_world_part.translation() += Eigen::Vector3d(dx, dy, 0.0);
  }
  Impl::Part part;
  part.name = spec.name;
  part.dynamic = spec.mass_kg > 0.0;
  Eigen::Vector3d principal = Eigen::Vector3d::Zero();
  if (part.dynamic) {
    // Bullet bodies live in their principal centre-of-mass frame.
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(spec.inertia_com);
    if (eig.info() != Eigen::Success || eig.eigenvalues().minCoeff() <= 0.0) {
      throw std::invalid_argument("part '" + spec.name + "' needs a positive definite inertia");
    }
    Eigen::Matrix3d R = eig.eigenvectors();
    if (R.determinant() < 0.0) R.col(2) = -R.col(2);
    Pose T_part_body = Pose::Identity();
    T_part_body.linear() = R;
    T_part_body.translation() = spec.com_part;
    part.T_body_part = T_part_body.inverse();
    principal = eig.eigenvalues();
  }
  Impl::Body b;
  b.name = spec.name;
  b.kind = part.dynamic ? BodyKind::Part : BodyKind::Static;
  b.part = static_cast<int>(w.parts.size());
  part.margin_m = spec.margin_m > 0.0 ? spec.margin_m : config_.part_margin_m;
  b.shape = detail::buildCompound(spec.geometry, part.T_body_part, part.margin_m);
  const double friction = spec.friction >= 0.0 ? spec.friction : config_.part_friction;
  const int group = part.dynamic ? kGroupPart : kGroupStatic;
  const int mask = part.dynamic ? (kGroupStatic | kGroupRobot | kGroupPart) : (kGroupPart | kGroupTool);
  part.body = w.addBody(std::move(b), T_world_part * part.T_body_part.inverse(), spec.mass_kg, principal, group, mask,
                        friction);
  if (config_.contact_model == ContactModel::Features && !spec.features.empty()) {
    part.spec = std::make_shared<const PartSpec>(spec);
    const btCollisionObject* object = w.bodies[part.body].body.get();
    for (const Impl::Part& other : w.parts) {
      if (!other.spec) continue;
      auto model = detail::makeFeaturePair(*part.spec, part.T_body_part, part.margin_m, object, *other.spec,
                                           other.T_body_part, other.margin_m, w.bodies[other.body].body.get());
      if (!model) continue;
      w.dispatcher->registerFeaturePair(model.get());
      w.feature_pairs.push_back(std::move(model));
    }
  }
  w.parts.push_back(part);
  parts_.push_back({spec.name});
  return static_cast<int>(w.parts.size()) - 1;
}

int TwinCell::partIndex(const std::string& name) const {
  for (size_t i = 0; i < parts_.size(); ++i)
    if (parts_[i].name == name) return static_cast<int>(i);
  return -1;
}

Pose TwinCell::truePartPose(int part) const {
  const Impl::Part& p = impl_->parts.at(static_cast<size_t>(part));
  return toEigen(impl_->bodies[p.body].body->getWorldTransform()) * p.T_body_part;
}

Pose TwinCell::trueBasePose(int arm) const { return impl_->arms.at(static_cast<size_t>(arm)).T_world_base_true; }

Pose TwinCell::trueTcpPose(int arm_index) const {
  const Impl::Arm& arm = impl_->arms.at(static_cast<size_t>(arm_index));
  return impl_->worldLink(arm, arm.tcp_link);
}

Vector6d TwinCell::trueWristWrench(int arm) const { return impl_->arms.at(static_cast<size_t>(arm)).wrench_period; }

std::optional<int> TwinCell::heldPart(int arm) const {
  const int p = impl_->arms.at(static_cast<size_t>(arm)).held_part;
  return p >= 0 ? std::optional<int>(p) : std::nullopt;
}

long TwinCell::graspSlipEvents(int arm) const { return impl_->arms.at(static_cast<size_t>(arm)).slip_events; }

std::vector<ContactInfo> TwinCell::contacts() const {
  std::vector<ContactInfo> out;
  btDispatcher* d = impl_->dispatcher.get();
  const double h = config_.physics_dt_s;
  for (int m = 0; m < d->getNumManifolds(); ++m) {
    const btPersistentManifold* pm = d->getManifoldByIndexInternal(m);
    const auto& a = impl_->bodies[pm->getBody0()->getUserIndex()];
    const auto& b = impl_->bodies[pm->getBody1()->getUserIndex()];
    const bool tool_static = impl_->toolStatic(pm);
    for (int k = 0; k < pm->getNumContacts(); ++k) {
      const btManifoldPoint& pt = pm->getContactPoint(k);
      const double impulse = Impl::normalImpulse(tool_static, pm, pt, config_.tool_contact_stiffness_n_per_m, h);
      if (pt.getDistance() > kTouchDistance && impulse == 0.0) continue;
      out.push_back({a.name, b.name, toEigen(pt.getPositionWorldOnB()), toEigen(pt.m_normalWorldOnB), pt.getDistance(),
                     impulse / h});
    }
  }
  return out;
}

double TwinCell::currentMaxPenetration() const {
  double worst = 0.0;
  btDispatcher* d = impl_->dispatcher.get();
  for (int m = 0; m < d->getNumManifolds(); ++m) {
    const btPersistentManifold* pm = d->getManifoldByIndexInternal(m);
    if (impl_->toolStatic(pm)) continue;  // the arm is position controlled: its overlap is not a physics error
    for (int k = 0; k < pm->getNumContacts(); ++k) worst = std::max(worst, -pm->getContactPoint(k).getDistance());
  }
  return worst;
}

double TwinCell::contactNormalForce(const std::string& body_a, const std::string& body_b) const {
  double f = 0.0;
  for (const auto& c : contacts()) {
    if ((c.body_a == body_a && c.body_b == body_b) || (c.body_a == body_b && c.body_b == body_a)) f += c.normal_force_n;
  }
  return f;
}

namespace {

// Creates the soft 6-DoF grasp constraint between the gripper body (kinematic) and the part body at
// their current relative pose, optionally displaced by the injected grasp error.
std::unique_ptr<btGeneric6DofSpring2Constraint> makeHold(btRigidBody& gripper, btRigidBody& part,
                                                         const Pose& T_world_tcp, const Pose& delta_tcp,
                                                         const GraspStiffness& g, double h) {
  const Pose T_world_a = toEigen(gripper.getWorldTransform());
  const Pose T_world_b = toEigen(part.getWorldTransform());
  // Constraint frame: TCP axes at the part's centre of mass, so linear rows do not couple into the
  // part's rotation and each axis has the stiffness the config names.
  Pose T_world_frame = Pose::Identity();
  T_world_frame.linear() = T_world_tcp.linear();
  T_world_frame.translation() = T_world_b.translation();
  const Pose frame_in_a = T_world_a.inverse() * T_world_frame * delta_tcp;
  const Pose frame_in_b = T_world_b.inverse() * T_world_frame;
  auto c = std::make_unique<btGeneric6DofSpring2Constraint>(gripper, part, toBt(frame_in_a), toBt(frame_in_b));
  c->setLinearLowerLimit(btVector3(0, 0, 0));
  c->setLinearUpperLimit(btVector3(0, 0, 0));
  c->setAngularLowerLimit(btVector3(0, 0, 0));
  c->setAngularUpperLimit(btVector3(0, 0, 0));
  // A locked axis with ERP/CFM is an implicit spring-damper (stable at any stiffness, unlike an
  // explicit spring on a 50 g part). Bullet's PGS scales CFM by the row's effective mass, so the
  // physical compliance 1/(h(kh+c)) is multiplied by that mass here.
  const double mass = 1.0 / part.getInvMass();
  const Eigen::Matrix3d R_frame = T_world_frame.linear();
  btMatrix3x3 inv_inertia = part.getInvInertiaTensorWorld();
  for (int i = 0; i < 6; ++i) {
    double m_eff = mass;
    if (i >= 3) {
      const btVector3 axis = toBt(Eigen::Vector3d(R_frame.col(i - 3)));
      m_eff = 1.0 / axis.dot(inv_inertia * axis);
    }
    const double k = g.k[i];
    const double damping = 2.0 * g.damping_ratio * std::sqrt(k * m_eff);
    const double erp = h * k / (h * k + damping);
    const double cfm = m_eff / (h * (h * k + damping));
    c->setParam(BT_CONSTRAINT_STOP_ERP, erp, i);
    c->setParam(BT_CONSTRAINT_STOP_CFM, cfm, i);
  }
  return c;
}

}  // namespace

void TwinCell::waitForNextCycle() {
  Impl& w = *impl_;
  const double h = config_.physics_dt_s;
  const Eigen::Vector3d gravity(0.0, 0.0, -kGravity);
  for (auto& arm : w.arms) {
    arm.wrench_sum.setZero();
    arm.wrench_count = 0;
  }
  // Grasp constraint between the arm's gripper and a part at their present relative pose.
  auto attach = [&](Impl::Arm& arm, const Impl::Part& p, const Pose& delta) {
    btRigidBody* pb = w.bodies[p.body].body.get();
    btRigidBody* gb = w.bodies[arm.gripper_body].body.get();
    arm.hold = makeHold(*gb, *pb, w.worldLink(arm, arm.tcp_link), delta, config_.grasp, h);
    // Two pads, each pressing with the grip force; a row whose impulse exceeds the friction they
    // can carry breaks the grasp.
    arm.hold->setBreakingImpulseThreshold(config_.grasp.grip_friction * 2.0 * arm.grip_force * h);
    arm.hold->setJointFeedback(&arm.hold_feedback);
    arm.hold->enableFeedback(true);
    w.world->addConstraint(arm.hold.get(), true);
  };
  for (int sub = 0; sub < w.substeps; ++sub) {
    for (size_t ai = 0; ai < w.arms.size(); ++ai) {
      Impl::Arm& arm = w.arms[ai];
      arm.servo.integrate(h);
      // Opening a closed hand releases what it holds.
      if (arm.held_part >= 0 && arm.finger_target > arm.finger + 1e-9) w.release(arm);
      if (arm.held_part < 0 && arm.finger != arm.finger_target) {
        const double step = arm.finger_speed * h;
        const double diff = arm.finger_target - arm.finger;
        arm.finger = std::abs(diff) <= step ? arm.finger_target : arm.finger + std::copysign(step, diff);
        arm.gripper_status =
            arm.finger == arm.finger_target ? core::GripperStatus::AtTarget : core::GripperStatus::Moving;
      }
      w.updateArmKinematics(arm);
      w.placeArmBodies(arm);
      arm.hold_feedback = btJointFeedback();
      arm.touching[0] = arm.touching[1] = -1;
    }

    w.world->stepSimulation(h, 0, h);

    // One pass over the contacts: wrist wrenches, finger touches, penetration.
    for (auto& arm : w.arms) arm.wrench_step.setZero();
    std::vector<Eigen::Vector3d>& sensor_origin = w.sensor_origin;
    sensor_origin.resize(w.arms.size());
    for (size_t ai = 0; ai < w.arms.size(); ++ai) {
      sensor_origin[ai] = w.worldLink(w.arms[ai], w.arms[ai].sensor_link).translation();
    }
    for (int m = 0; m < w.dispatcher->getNumManifolds(); ++m) {
      btPersistentManifold* pm = w.dispatcher->getManifoldByIndexInternal(m);
      const Impl::Body& b0 = w.bodies[pm->getBody0()->getUserIndex()];
      const Impl::Body& b1 = w.bodies[pm->getBody1()->getUserIndex()];
      const bool tool_static = w.toolStatic(pm);
      for (int k = 0; k < pm->getNumContacts(); ++k) {
        const btManifoldPoint& pt = pm->getContactPoint(k);
        if (!tool_static) max_penetration_ = std::max(max_penetration_, -pt.getDistance());
        const Impl::Body* sides[2] = {&b0, &b1};
        for (int s = 0; s < 2; ++s) {
          const Impl::Body& tb = *sides[s];
          const Impl::Body& other = *sides[1 - s];
          if (tb.kind != BodyKind::ArmLink || !tb.tool) continue;
          Impl::Arm& arm = w.arms[tb.arm];
          // Impulse on body 0 is +n λ plus friction along the stored directions; body 1 gets the opposite.
          // A tool-static pair has no solver impulses: its normal load is the penetration's.
          const btVector3 imp = pt.m_normalWorldOnB * Impl::normalImpulse(tool_static, pm, pt,
                                                                          config_.tool_contact_stiffness_n_per_m, h) +
                                (tool_static ? btVector3(0, 0, 0)
                                             : pt.m_lateralFrictionDir1 * pt.m_appliedImpulseLateral1 +
                                                   pt.m_lateralFrictionDir2 * pt.m_appliedImpulseLateral2);
          const Eigen::Vector3d f = toEigen(imp) * ((s == 0 ? 1.0 : -1.0) / h);
          const Eigen::Vector3d p = toEigen(s == 0 ? pt.getPositionWorldOnA() : pt.getPositionWorldOnB());
          arm.wrench_step.head<3>() += f;
          arm.wrench_step.tail<3>() += crossMoment(p - sensor_origin[tb.arm], f);
          if (other.kind == BodyKind::Part && pt.getDistance() < kTouchDistance) {
            const int bi = pm->getBody0()->getUserIndex() == arm.finger_body[0] ||
                                   pm->getBody1()->getUserIndex() == arm.finger_body[0]
                               ? 0
                               : (pm->getBody0()->getUserIndex() == arm.finger_body[1] ||
                                          pm->getBody1()->getUserIndex() == arm.finger_body[1]
                                      ? 1
                                      : -1);
            if (bi >= 0) arm.touching[bi] = other.part;
          }
        }
      }
    }

    for (size_t ai = 0; ai < w.arms.size(); ++ai) {
      Impl::Arm& arm = w.arms[ai];
      const Eigen::Vector3d& o = sensor_origin[ai];
      Vector6d& wr = arm.wrench_step;
      if (arm.hold) {
        // Force and torque (about the gripper body origin) the grasp constraint puts on the gripper.
        const Eigen::Vector3d f = toEigen(arm.hold_feedback.m_appliedForceBodyA);
        const Eigen::Vector3d t = toEigen(arm.hold_feedback.m_appliedTorqueBodyA);
        const Eigen::Vector3d pa = toEigen(w.bodies[arm.gripper_body].body->getWorldTransform().getOrigin());
        wr.head<3>() += f;
        wr.tail<3>() += t + crossMoment(pa - o, f);
        if (!arm.hold->isEnabled()) {
          // The load beat the pad friction: the part slips in the hand and the pads grip it again
          // where it now is (stick-slip), so slip accumulates while the overload lasts.
          w.world->removeConstraint(arm.hold.get());
          attach(arm, w.parts[static_cast<size_t>(arm.held_part)], Pose::Identity());
          ++arm.slip_events;
        }
      }
      const double external_force = arm.windowedForce(wr.head<3>());
      // Tool weight and inertia (centre-of-mass acceleration by finite differences of the kinematic motion).
      const core::RobotModel& model = *arm.desc->model;
      for (size_t t = 0; t < arm.tool_links.size(); ++t) {
        const core::Link& link = model.links()[static_cast<size_t>(arm.tool_links[t])];
        const double mass = link.inertial->mass;
        const Eigen::Vector3d c = w.worldLink(arm, arm.tool_links[t]) * link.inertial->com_link;
        Eigen::Vector3d a = Eigen::Vector3d::Zero();
        if (arm.tool_history >= 2) a = (c - 2.0 * arm.tool_com_prev[t] + arm.tool_com_prev2[t]) / (h * h);
        arm.tool_com_prev2[t] = arm.tool_com_prev[t];
        arm.tool_com_prev[t] = c;
        const Eigen::Vector3d f = mass * (gravity - a);
        wr.head<3>() += f;
        wr.tail<3>() += crossMoment(c - o, f);
      }
      arm.tool_history = std::min(arm.tool_history + 1, 2);
      const Eigen::Matrix3d R_ws = w.worldLink(arm, arm.sensor_link).linear();
      Vector6d wrench_sensor;
      wrench_sensor.head<3>() = R_ws.transpose() * wr.head<3>();
      wrench_sensor.tail<3>() = R_ws.transpose() * wr.tail<3>();
      arm.ft.update(wrench_sensor, h);
      arm.wrench_sum += wrench_sensor;
      ++arm.wrench_count;

      // Protective stop on an excessive true contact force, as the UR controller does, on the
      // force averaged over protective_stop_window_s.
      if (arm.safety_mode == core::SafetyMode::Normal && external_force > config_.protective_stop_force_n) {
        arm.safety_mode = core::SafetyMode::ProtectiveStop;
        arm.servo.stop();
        arm.has_target = false;
      }

      // Grasp on closure: both fingers touch the same part while closing.
      if (arm.held_part < 0 && arm.finger_target < arm.finger && arm.touching[0] >= 0 &&
          arm.touching[0] == arm.touching[1]) {
        const int part = arm.touching[0];
        Impl::Part& p = w.parts[static_cast<size_t>(part)];
        if (p.dynamic) {
          std::normal_distribution<double> n(0.0, 1.0);
          Pose delta = Pose::Identity();
          const double ex = config_.errors.grasp_offset_sigma_m * n(w.rng_grasp);
          const double ez = config_.errors.grasp_offset_sigma_m * n(w.rng_grasp);
          const double ey = config_.errors.grasp_rotation_sigma_rad * n(w.rng_grasp);
          delta.translation() = Eigen::Vector3d(ex, 0.0, ez);
          delta.linear() = Eigen::AngleAxisd(ey, Eigen::Vector3d::UnitY()).toRotationMatrix();
          attach(arm, p, delta);
          // The constraint now carries the part; finger contacts would fight it.
          btRigidBody* pb = w.bodies[p.body].body.get();
          for (int f : arm.finger_body) pb->setIgnoreCollisionCheck(w.bodies[f].body.get(), true);
          w.broadphase->getOverlappingPairCache()->cleanProxyFromPairs(pb->getBroadphaseHandle(), w.dispatcher.get());
          arm.held_part = part;
          arm.gripper_status = core::GripperStatus::StoppedOnObjectClosing;
        }
      }
    }
  }
  ++w.cycles;
  time_s_ = static_cast<double>(w.cycles) * config_.control_period_s;
  for (auto& arm : w.arms) arm.wrench_period = arm.wrench_sum / std::max(1, arm.wrench_count);
  if (config_.real_time) {
    const auto due = w.wall_start + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                        std::chrono::duration<double>(time_s_));
    std::this_thread::sleep_until(due);
  }
}

}  // namespace twinsert::twin
