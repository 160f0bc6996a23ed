#include "twinsert/core/cell.hpp"

#include <filesystem>
#include <fstream>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>

#include "json_reader.hpp"
#include "twinsert/core/errors.hpp"

namespace twinsert::core {

using nlohmann::json;

namespace {

using Reader = detail::JsonReader;

UrDhParameters dhByName(const Reader& r, const std::string& model, const std::string& element) {
  if (model == "ur3") return UrDhParameters::ur3();
  if (model == "ur3e") return UrDhParameters::ur3e();
  r.fail(element, "unknown arm model '" + model + "' (known: ur3, ur3e)");
}

ArmDescription readArm(const Reader& r, const json& v, const std::string& element, const std::filesystem::path& dir) {
  ArmDescription arm;
  arm.name = r.string(r.field(v, element, "name"), element + ".name");
  const std::string urdf = r.string(r.field(v, element, "urdf"), element + ".urdf");
  arm.urdf_path = (dir / urdf).lexically_normal().string();
  if (!std::filesystem::exists(arm.urdf_path)) r.fail(element + ".urdf", "unknown URDF file '" + urdf + "'");
  arm.model = std::make_shared<RobotModel>(RobotModel::fromUrdfFile(arm.urdf_path));
  arm.T_world_base = r.pose(r.field(v, element, "base"), element + ".base", true);
  arm.dh = dhByName(r, v.value("model", std::string("ur3")), element + ".model");
  for (auto [key, target] : {std::pair{"base_link", &arm.base_link},
                             {"flange_link", &arm.flange_link},
                             {"sensor_link", &arm.sensor_link},
                             {"tcp_link", &arm.tcp_link},
                             {"finger_joint", &arm.finger_joint}}) {
    if (v.contains(key)) *target = r.string(v[key], element + "." + key);
  }
  const RobotModel& m = *arm.model;
  for (const std::string* link : {&arm.base_link, &arm.flange_link, &arm.sensor_link, &arm.tcp_link}) {
    if (m.linkIndex(*link) < 0) r.fail(element, "URDF " + arm.urdf_path + " has no link '" + *link + "'");
  }
  const int finger = m.jointIndex(arm.finger_joint);
  if (finger < 0 || m.joints()[finger].actuated_index < 0 || m.joints()[finger].type != JointType::Prismatic)
    r.fail(element, "URDF " + arm.urdf_path + " has no actuated prismatic joint '" + arm.finger_joint + "'");
  arm.jaw_max_width = 2.0 * m.joints()[finger].upper;

  const KinematicChain chain(m, arm.base_link, arm.flange_link);
  if (chain.dof() != 6)
    r.fail(element, "chain " + arm.base_link + " -> " + arm.flange_link + " has " + std::to_string(chain.dof()) +
                        " joints, a UR arm has 6");
  arm.arm_joints = chain.jointNames();
  arm.T_flange_tcp = KinematicChain(m, arm.flange_link, arm.tcp_link).forward(Eigen::VectorXd(0));
  arm.T_flange_sensor = KinematicChain(m, arm.flange_link, arm.sensor_link).forward(Eigen::VectorXd(0));

  // The analytic solver is only valid if the URDF is the DH model it assumes.
  const UrKinematics ur(arm.dh);
  for (const Joint6& q : {Joint6(Joint6::Zero()), Joint6((Joint6() << 0.3, -1.1, 0.7, -0.4, 1.3, 2.1).finished()),
                          Joint6((Joint6() << -2.0, 0.5, -1.9, 2.5, -0.6, -1.0).finished())}) {
    const PoseError e = poseError(ur.forward(q), chain.forward(q));
    if (e.translation_m > 1e-9 || e.rotation_rad > 1e-9)
      r.fail(element + ".model",
             "DH parameters of '" + v.value("model", std::string("ur3")) + "' disagree with URDF " + arm.urdf_path);
  }

  const Joint6 home_deg = r.vector<6>(r.field(v, element, "home_deg"), element + ".home_deg");
  arm.home_q = home_deg * (M_PI / 180.0);
  for (int i = 0; i < 6; ++i) {
    if (arm.home_q[i] < chain.lowerLimits()[i] || arm.home_q[i] > chain.upperLimits()[i])
      r.fail(element + ".home_deg[" + std::to_string(i) + "]", "outside the limits of joint " + arm.arm_joints[i]);
  }
  return arm;
}

}  // namespace

UrKinematics ArmDescription::urKinematics() const {
  const KinematicChain chain(*model, base_link, flange_link);
  JointLimits6 limits;
  limits.lower = chain.lowerLimits();
  limits.upper = chain.upperLimits();
  return UrKinematics(dh, limits);
}

ArmKinematics ArmDescription::kinematics() const { return ArmKinematics(urKinematics(), T_world_base, T_flange_tcp); }

const ArmDescription& CellDescription::arm(const std::string& arm_name) const {
  const int i = armIndex(arm_name);
  if (i < 0) throw std::out_of_range("cell '" + name + "' has no arm '" + arm_name + "'");
  return arms[static_cast<size_t>(i)];
}

int CellDescription::armIndex(const std::string& arm_name) const {
  for (size_t i = 0; i < arms.size(); ++i)
    if (arms[i].name == arm_name) return static_cast<int>(i);
  return -1;
}

CellDescription loadCell(const std::string& path) {
  const json doc = detail::readJsonFile(path, "cell");
  const Reader r(path);
  const std::filesystem::path dir = std::filesystem::path(path).parent_path();
  CellDescription cell;
  cell.source_file = path;
  cell.name = r.string(r.field(doc, "", "name"), "name");

  const json& arms = r.field(doc, "", "arms");
  if (!arms.is_array() || arms.empty()) r.fail("arms", "must be a non-empty array");
  for (size_t i = 0; i < arms.size(); ++i) {
    ArmDescription arm = readArm(r, arms[i], "arms[" + std::to_string(i) + "]", dir);
    if (cell.armIndex(arm.name) >= 0)
      r.fail("arms[" + std::to_string(i) + "].name", "duplicate arm name '" + arm.name + "'");
    cell.arms.push_back(std::move(arm));
  }

  const json& table = r.field(doc, "", "table");
  cell.table.T_world_top = r.pose(r.field(table, "table", "top"), "table.top", true);
  cell.table.size = r.vector<2>(r.field(table, "table", "size"), "table.size");
  cell.table.thickness = r.number(r.field(table, "table", "thickness"), "table.thickness");
  if ((cell.table.size.array() <= 0).any() || cell.table.thickness <= 0)
    r.fail("table", "size and thickness must be positive");

  if (doc.contains("fixtures")) {
    const json& fixtures = doc["fixtures"];
    if (!fixtures.is_array()) r.fail("fixtures", "must be an array");
    for (size_t i = 0; i < fixtures.size(); ++i) {
      const std::string element = "fixtures[" + std::to_string(i) + "]";
      BoxFixture f;
      f.name = r.string(r.field(fixtures[i], element, "name"), element + ".name");
      f.T_world_box = r.pose(r.field(fixtures[i], element, "pose"), element + ".pose", true);
      f.size = r.vector<3>(r.field(fixtures[i], element, "size"), element + ".size");
      if ((f.size.array() <= 0).any()) r.fail(element + ".size", "must be positive");
      cell.fixtures.push_back(std::move(f));
    }
  }
  return cell;
}

std::string describeCell(const CellDescription& cell) {
  std::ostringstream os;
  os << std::fixed << std::setprecision(4);
  auto vec = [&](const Eigen::Vector3d& v) {
    std::ostringstream s;
    s << std::fixed << std::setprecision(4) << "(" << v.x() << ", " << v.y() << ", " << v.z() << ")";
    return s.str();
  };
  os << "cell '" << cell.name << "' from " << cell.source_file << "\n";
  for (const auto& arm : cell.arms) {
    const ArmKinematics k = arm.kinematics();
    const Pose T_world_tcp = k.tcpInWorld(arm.home_q);
    os << "  arm " << arm.name << ": " << arm.model->name() << " (" << arm.model->links().size() << " links, "
       << arm.model->actuatedCount() << " actuated joints), base at " << vec(arm.T_world_base.translation())
       << ", jaw 0-" << arm.jaw_max_width * 1000.0 << " mm\n";
    os << "    home (deg):";
    for (int i = 0; i < 6; ++i) os << " " << std::setprecision(1) << arm.home_q[i] * 180.0 / M_PI;
    os << std::setprecision(4) << "\n    TCP at home: " << vec(T_world_tcp.translation()) << ", approach axis "
       << vec(T_world_tcp.linear().col(2)) << "\n";
    os << "    flange->TCP " << arm.T_flange_tcp.translation().z() * 1000.0 << " mm, flange->FT300 frame "
       << arm.T_flange_sensor.translation().z() * 1000.0 << " mm\n";
  }
  os << "  table: top at z = " << cell.table.topHeight() << " m, " << cell.table.size.x() * 1000.0 << " x "
     << cell.table.size.y() * 1000.0 << " mm, centre " << vec(cell.table.T_world_top.translation()) << "\n";
  for (const auto& f : cell.fixtures) {
    os << "  fixture " << f.name << ": box " << vec(f.size) << " at " << vec(f.T_world_box.translation()) << "\n";
  }
  return os.str();
}

ArmLimits armLimitsOf(const ArmDescription& arm) {
  ArmLimits lim;
  for (int i = 0; i < 6; ++i) {
    const Joint& j = arm.model->joint(arm.arm_joints[static_cast<size_t>(i)]);
    lim.q_lower[i] = j.lower;
    lim.q_upper[i] = j.upper;
    lim.qd_max[i] = j.velocity_limit;
  }
  lim.gripper_width_max_m = arm.jaw_max_width;
  return lim;
}

}  // namespace twinsert::core
