#include "twinsert/ur/ur_config.hpp"

#include <arpa/inet.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "twinsert/core/errors.hpp"

namespace twinsert::ur {

namespace {

using json = nlohmann::json;

class Reader {
 public:
  explicit Reader(std::string file) : file_(std::move(file)) {}
  [[noreturn]] void fail(const std::string& element, const std::string& what) const {
    throw core::ModelError(file_, element, what);
  }
  const json& field(const json& object, const std::string& element, const char* key) const {
    if (!object.is_object()) fail(element, "must be an object");
    const auto it = object.find(key);
    if (it == object.end()) fail(element + "." + key, "is missing");
    return *it;
  }
  std::string address(const json& object, const std::string& element, const char* key) const {
    const json& v = field(object, element, key);
    in_addr out{};
    if (!v.is_string() || inet_pton(AF_INET, v.get<std::string>().c_str(), &out) != 1)
      fail(element + "." + key, "must be a dotted IPv4 address such as \"192.168.1.11\"");
    return v.get<std::string>();
  }
  int port(const json& v, const std::string& element, int lowest) const {
    if (!v.is_number_integer() || v.get<long long>() < lowest || v.get<long long>() > 65535)
      fail(element, "must be an integer port in " + std::to_string(lowest) + "-65535");
    return static_cast<int>(v.get<long long>());
  }
  int integer(const json& object, const std::string& element, const char* key, int lo, int hi) const {
    const json& v = field(object, element, key);
    if (!v.is_number_integer() || v.get<long long>() < lo || v.get<long long>() > hi)
      fail(element + "." + key, "must be an integer in " + std::to_string(lo) + "-" + std::to_string(hi));
    return static_cast<int>(v.get<long long>());
  }
  double number(const json& object, const std::string& element, const char* key) const {
    const json& v = field(object, element, key);
    if (!v.is_number()) fail(element + "." + key, "must be a number");
    return v.get<double>();
  }

 private:
  std::string file_;
};

RobotPorts readPorts(const Reader& r, const json& ur, const std::string& element) {
  RobotPorts p;
  const auto it = ur.find("ports");
  if (it == ur.end()) return p;
  const std::string e = element + ".ports";
  if (!it->is_object()) r.fail(e, "must be an object");
  for (const auto& [key, value] : it->items()) {
    int* slot = key == "dashboard" ? &p.dashboard
                : key == "primary" ? &p.primary
                : key == "rtde"    ? &p.rtde
                : key == "gripper" ? &p.gripper
                : key == "ft300"   ? &p.ft300
                                   : nullptr;
    if (!slot) r.fail(e + "." + key.substr(0, 64), "unknown port (known: dashboard, primary, rtde, gripper, ft300)");
    *slot = r.port(value, e + "." + key, 1);
  }
  return p;
}

GripperCalibration readCalibration(const Reader& r, const json& ur, const std::string& element) {
  const auto it = ur.find("gripper_calibration");
  if (it == ur.end()) return {};
  const std::string e = element + ".gripper_calibration";
  try {
    return GripperCalibration(r.integer(*it, e, "open_count", 0, 255), r.number(*it, e, "open_width_m"),
                              r.integer(*it, e, "closed_count", 0, 255), r.number(*it, e, "closed_width_m"));
  } catch (const std::invalid_argument& ex) {
    r.fail(e, ex.what());
  }
}

}  // namespace

double controlPeriodOf(ControllerGeneration g) { return g == ControllerGeneration::Cb3 ? 0.008 : 0.002; }
std::string_view generationName(ControllerGeneration g) { return g == ControllerGeneration::Cb3 ? "cb3" : "e-series"; }

ControllerGeneration UrCellConfig::generation() const {
  return arms.empty() ? ControllerGeneration::Cb3 : arms.front().generation;
}

UrCellConfig loadUrCellConfig(const std::string& path, const core::CellDescription& cell) {
  const Reader r(path);
  std::ifstream in(path);
  if (!in) r.fail("", "cannot open file");
  json doc;
  try {
    doc = json::parse(in);
  } catch (const json::parse_error& e) {
    r.fail("", std::string("invalid JSON: ") + e.what());
  }
  const json& arms = r.field(doc, "", "arms");
  if (!arms.is_array()) r.fail("arms", "must be an array");
  UrCellConfig config;
  for (std::size_t i = 0; i < cell.arms.size(); ++i) {
    const std::string element = "arms[" + std::to_string(i) + "]";
    if (i >= arms.size()) r.fail(element, "is missing");
    const json& ur = r.field(arms[i], element, "ur");
    const std::string e = element + ".ur";
    if (!ur.is_object()) r.fail(e, "must be an object");
    for (const auto& [key, value] : ur.items()) {
      (void)value;
      static const char* kKnown[] = {"robot_address", "generation",          "pc_address",     "reverse_port",
                                     "ports",         "gripper_calibration", "stale_timeout_s"};
      bool known = false;
      for (const char* k : kKnown) known = known || key == k;
      if (!known) r.fail(e + "." + key.substr(0, 64), "unknown field");
    }
    UrArmConfig a;
    a.arm = cell.arms[i].name;
    a.robot_address = r.address(ur, e, "robot_address");
    const json& g = r.field(ur, e, "generation");
    if (g == "cb3") {
      a.generation = ControllerGeneration::Cb3;
    } else if (g == "e-series") {
      a.generation = ControllerGeneration::ESeries;
    } else {
      r.fail(e + ".generation", "must be \"cb3\" (125 Hz) or \"e-series\" (500 Hz)");
    }
    a.pc_address = r.address(ur, e, "pc_address");
    a.reverse_port = r.port(r.field(ur, e, "reverse_port"), e + ".reverse_port", 0);
    a.ports = readPorts(r, ur, e);
    a.gripper_calibration = readCalibration(r, ur, e);
    if (ur.contains("stale_timeout_s")) {
      const double t = r.number(ur, e, "stale_timeout_s");
      if (!(t > 0.0 && t <= 60.0)) r.fail(e + ".stale_timeout_s", "must be in (0, 60] seconds");
      a.stale_timeout_s = t;
    }
    for (std::size_t j = 0; j < config.arms.size(); ++j) {
      const UrArmConfig& b = config.arms[j];
      if (b.generation != a.generation)
        r.fail(e + ".generation", "differs from arms[" + std::to_string(j) + "]: one loop runs both arms at one rate");
      if (a.reverse_port != 0 && b.pc_address == a.pc_address && b.reverse_port == a.reverse_port)
        r.fail(e + ".reverse_port", "is the same PC port as arms[" + std::to_string(j) + "]'s: each arm needs its own");
    }
    config.arms.push_back(std::move(a));
  }
  return config;
}

}  // namespace twinsert::ur
