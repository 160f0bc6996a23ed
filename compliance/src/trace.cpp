#include "twinsert/compliance/trace.hpp"

#include <array>
#include <ostream>
#include <stdexcept>

namespace twinsert::compliance {

namespace {

constexpr std::array<Phase, 8> kPhases{Phase::Idle,    Phase::LinearSearch, Phase::SpiralSearch, Phase::Impedance,
                                       Phase::Retract, Phase::Succeeded,    Phase::Failed,       Phase::Stopped};

template <typename V>
nlohmann::json numbers(const V& v) {
  nlohmann::json out = nlohmann::json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) out.push_back(v[i]);
  return out;
}

template <int N>
Eigen::Matrix<double, N, 1> readNumbers(const nlohmann::json& j, const char* key) {
  const auto it = j.find(key);
  if (it == j.end() || !it->is_array() || it->size() != N)
    throw std::invalid_argument(std::string("trace sample: \"") + key + "\" must be an array of " + std::to_string(N) +
                                " numbers");
  Eigen::Matrix<double, N, 1> v;
  for (int i = 0; i < N; ++i) {
    const nlohmann::json& x = (*it)[static_cast<std::size_t>(i)];
    if (!x.is_number())
      throw std::invalid_argument(std::string("trace sample: \"") + key + "\" must be an array of " +
                                  std::to_string(N) + " numbers");
    v[i] = x.get<double>();
  }
  return v;
}

}  // namespace

const char* phaseName(Phase p) {
  switch (p) {
    case Phase::Idle:
      return "idle";
    case Phase::LinearSearch:
      return "linear";
    case Phase::SpiralSearch:
      return "spiral";
    case Phase::Impedance:
      return "impedance";
    case Phase::Retract:
      return "retract";
    case Phase::Succeeded:
      return "succeeded";
    case Phase::Failed:
      return "failed";
    case Phase::Stopped:
      return "stopped";
  }
  return "unknown";
}

std::optional<Phase> parsePhase(std::string_view name) {
  for (const Phase p : kPhases)
    if (name == phaseName(p)) return p;
  return std::nullopt;
}

nlohmann::json traceSampleToJson(const TraceSample& s) {
  return nlohmann::json{{"t", s.t_s},
                        {"phase", phaseName(s.phase)},
                        {"p", numbers(s.p_world_tcp)},
                        {"q", numbers(s.q_world_tcp)},
                        {"p_cmd", numbers(s.p_world_command)},
                        {"wrench", numbers(s.wrench_sensor)},
                        {"force_world", numbers(s.force_world)}};
}

TraceSample traceSampleFromJson(const nlohmann::json& j) {
  if (!j.is_object()) throw std::invalid_argument("trace sample: must be an object");
  const auto t = j.find("t");
  if (t == j.end() || !t->is_number()) throw std::invalid_argument("trace sample: \"t\" must be a number");
  const auto phase = j.find("phase");
  if (phase == j.end() || !phase->is_string()) throw std::invalid_argument("trace sample: \"phase\" must be a string");
  const std::optional<Phase> p = parsePhase(phase->get<std::string>());
  if (!p) throw std::invalid_argument("trace sample: unknown phase \"" + phase->get<std::string>() + "\"");
  TraceSample s{};
  s.t_s = t->get<double>();
  s.phase = *p;
  s.p_world_tcp = readNumbers<3>(j, "p");
  s.q_world_tcp = readNumbers<4>(j, "q");
  s.p_world_command = readNumbers<3>(j, "p_cmd");
  s.wrench_sensor = readNumbers<6>(j, "wrench");
  s.force_world = readNumbers<3>(j, "force_world");
  return s;
}

void writeTraceCsv(const std::vector<TraceSample>& trace, std::ostream& out) {
  out << "t,phase,p_x,p_y,p_z,q_x,q_y,q_z,q_w,p_cmd_x,p_cmd_y,p_cmd_z,wrench_fx,wrench_fy,wrench_fz,wrench_mx,"
         "wrench_my,wrench_mz,force_world_x,force_world_y,force_world_z\n";
  out.precision(9);
  for (const TraceSample& s : trace) {
    out << s.t_s << ',' << phaseName(s.phase);
    for (int i = 0; i < 3; ++i) out << ',' << s.p_world_tcp[i];
    for (int i = 0; i < 4; ++i) out << ',' << s.q_world_tcp[i];
    for (int i = 0; i < 3; ++i) out << ',' << s.p_world_command[i];
    for (int i = 0; i < 6; ++i) out << ',' << s.wrench_sensor[i];
    for (int i = 0; i < 3; ++i) out << ',' << s.force_world[i];
    out << '\n';
  }
}

}  // namespace twinsert::compliance
