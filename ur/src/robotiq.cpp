#include "twinsert/ur/robotiq.hpp"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <stdexcept>
#include <utility>

namespace twinsert::ur {
namespace {

constexpr std::array<std::pair<RobotiqVar, std::string_view>, 11> kVars = {{
    {RobotiqVar::Act, "ACT"},
    {RobotiqVar::Gto, "GTO"},
    {RobotiqVar::Atr, "ATR"},
    {RobotiqVar::Ard, "ARD"},
    {RobotiqVar::For, "FOR"},
    {RobotiqVar::Spe, "SPE"},
    {RobotiqVar::Pos, "POS"},
    {RobotiqVar::Sta, "STA"},
    {RobotiqVar::Pre, "PRE"},
    {RobotiqVar::Obj, "OBJ"},
    {RobotiqVar::Flt, "FLT"},
}};

constexpr int kMaxCount = 255;

// Whitespace-separated words; at most `max_words` + 1 are kept, so a long line costs nothing extra.
std::vector<std::string_view> words(std::string_view s, std::size_t max_words) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (out.size() <= max_words) {
    i = s.find_first_not_of(" \t\r\n", i);
    if (i == std::string_view::npos) break;
    const std::size_t end = s.find_first_of(" \t\r\n", i);
    out.push_back(s.substr(i, end == std::string_view::npos ? std::string_view::npos : end - i));
    if (end == std::string_view::npos) break;
    i = end;
  }
  return out;
}

std::string brief(std::string_view s) {
  constexpr std::size_t kMax = 40;
  std::string b = "\"";  // built by appending: `"\"" + std::string(...)` trips GCC 12's -Wrestrict (bug 105329)
  b.append(s.substr(0, kMax));
  if (s.size() > kMax) b.append("...");
  b.push_back('"');
  return b;
}

// A decimal integer in [0, max] with no sign and no other characters.
std::optional<int> parseCount(std::string_view s, int max) {
  if (s.empty() || s.size() > 3) return std::nullopt;
  int v = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc{} || end != s.data() + s.size() || v < 0 || v > max) return std::nullopt;
  return v;
}

struct AssignmentsParse {
  std::vector<RobotiqAssignment> assignments;
  RobotiqError error = RobotiqError::None;
  std::string why;
};

// Name/value pairs of a SET, checked as formatRobotiqSet checks them.
AssignmentsParse parseAssignments(std::span<const std::string_view> pairs) {
  AssignmentsParse p;
  const auto fail = [&](RobotiqError e, std::string why) {
    p.assignments.clear();
    p.error = e;
    p.why = std::move(why);
    return p;
  };
  if (pairs.empty()) return fail(RobotiqError::Malformed, "SET without variables");
  if (pairs.size() % 2 != 0) return fail(RobotiqError::Malformed, "SET variable without a value");
  for (std::size_t i = 0; i < pairs.size(); i += 2) {
    const auto var = robotiqVarFromName(pairs[i]);
    if (!var) return fail(RobotiqError::UnknownVariable, "unknown variable " + brief(pairs[i]));
    if (!isRobotiqWritable(*var)) return fail(RobotiqError::ReadOnlyVariable, std::string(pairs[i]) + " is read only");
    for (const auto& a : p.assignments)
      if (a.var == *var) return fail(RobotiqError::DuplicateVariable, std::string(pairs[i]) + " is set twice");
    const auto value = parseCount(pairs[i + 1], robotiqVarMax(*var));
    if (!value) {
      return fail(RobotiqError::ValueOutOfRange, std::string(pairs[i]) + " value " + brief(pairs[i + 1]) +
                                                     " is not an integer in [0, " +
                                                     std::to_string(robotiqVarMax(*var)) + "]");
    }
    p.assignments.push_back({*var, *value});
  }
  return p;
}

RobotiqReply invalidReply(RobotiqError e, std::string why) {
  RobotiqReply r;
  r.kind = RobotiqReply::Kind::Invalid;
  r.error = e;
  r.why = std::move(why);
  return r;
}

void requireKnownName(std::string_view var_name) {
  if (!robotiqVarFromName(var_name)) throw std::invalid_argument("unknown Robotiq variable " + brief(var_name));
}

RobotiqStep set(std::vector<RobotiqAssignment> a) {
  RobotiqStep s;
  s.kind = RobotiqStep::Kind::Set;
  s.assignments = std::move(a);
  return s;
}

RobotiqStep conditions(RobotiqStep::Kind kind, std::vector<RobotiqCondition> c) {
  RobotiqStep s;
  s.kind = kind;
  s.conditions = std::move(c);
  return s;
}

}  // namespace

std::string_view robotiqVarName(RobotiqVar var) {
  for (const auto& [v, name] : kVars)
    if (v == var) return name;
  return "?";
}

std::optional<RobotiqVar> robotiqVarFromName(std::string_view name) {
  if (name == "ADR") return RobotiqVar::Ard;  // the Python client's spelling (fact 22)
  for (const auto& [v, n] : kVars)
    if (n == name) return v;
  return std::nullopt;
}

bool isRobotiqWritable(RobotiqVar var) {
  switch (var) {
    case RobotiqVar::Sta:
    case RobotiqVar::Pre:
    case RobotiqVar::Obj:
    case RobotiqVar::Flt:
      return false;
    default:
      return true;
  }
}

int robotiqVarMax(RobotiqVar var) {
  switch (var) {
    case RobotiqVar::Act:
    case RobotiqVar::Gto:
    case RobotiqVar::Atr:
    case RobotiqVar::Ard:
      return 1;
    case RobotiqVar::Sta:
    case RobotiqVar::Obj:
      return 3;
    default:
      return kMaxCount;
  }
}

std::string_view robotiqErrorName(RobotiqError error) {
  switch (error) {
    case RobotiqError::None:
      return "none";
    case RobotiqError::Malformed:
      return "malformed";
    case RobotiqError::UnknownVariable:
      return "unknown_variable";
    case RobotiqError::ReadOnlyVariable:
      return "read_only_variable";
    case RobotiqError::ValueOutOfRange:
      return "value_out_of_range";
    case RobotiqError::DuplicateVariable:
      return "duplicate_variable";
    case RobotiqError::UnexpectedReply:
      return "unexpected_reply";
    case RobotiqError::Unavailable:
      return "unavailable";
  }
  return "unknown";
}

std::string formatRobotiqSet(std::span<const RobotiqAssignment> assignments) {
  if (assignments.empty()) throw std::invalid_argument("SET needs at least one variable");
  std::string line = "SET";
  for (std::size_t i = 0; i < assignments.size(); ++i) {
    const RobotiqAssignment& a = assignments[i];
    const std::string name(robotiqVarName(a.var));
    if (!isRobotiqWritable(a.var)) throw std::invalid_argument(name + " is read only");
    if (a.value < 0 || a.value > robotiqVarMax(a.var)) {
      throw std::invalid_argument(name + " value " + std::to_string(a.value) + " is outside [0, " +
                                  std::to_string(robotiqVarMax(a.var)) + "]");
    }
    for (std::size_t j = 0; j < i; ++j)
      if (assignments[j].var == a.var) throw std::invalid_argument(name + " is set twice");
    line += " " + name + " " + std::to_string(a.value);
  }
  return line + "\n";
}

std::string formatRobotiqGet(RobotiqVar var) {
  std::string line = "GET ";
  line.append(robotiqVarName(var)).push_back('\n');
  return line;
}

RobotiqReply parseRobotiqReply(std::string_view line) {
  const auto w = words(line, 2);
  if (w.empty()) return invalidReply(RobotiqError::Malformed, "empty reply");
  if (w.size() == 1) {
    RobotiqReply r;
    if (w[0] == "ack") {
      r.kind = RobotiqReply::Kind::Ack;
      return r;
    }
    if (w[0] == "?") {
      r.kind = RobotiqReply::Kind::Unavailable;
      return r;
    }
    return invalidReply(RobotiqError::Malformed, "reply " + brief(line) + " is neither \"ack\" nor \"V value\"");
  }
  if (w.size() > 2) return invalidReply(RobotiqError::Malformed, "reply " + brief(line) + " has extra words");
  const auto var = robotiqVarFromName(w[0]);
  if (!var) return invalidReply(RobotiqError::UnknownVariable, "reply names unknown variable " + brief(w[0]));
  RobotiqReply r;
  r.var = *var;
  r.has_var = true;
  if (w[1] == "?") {
    r.kind = RobotiqReply::Kind::Unavailable;
    return r;
  }
  // Replies are checked against 0-255 only: what the gripper reports in a status register is its own.
  const auto value = parseCount(w[1], kMaxCount);
  if (!value) {
    return invalidReply(RobotiqError::ValueOutOfRange,
                        std::string(w[0]) + " value " + brief(w[1]) + " is not an integer in [0, 255]");
  }
  r.kind = RobotiqReply::Kind::Value;
  r.value = *value;
  return r;
}

RobotiqCheck checkRobotiqSetReply(std::string_view line) {
  const RobotiqReply r = parseRobotiqReply(line);
  if (r.kind == RobotiqReply::Kind::Ack) return {};
  if (r.kind == RobotiqReply::Kind::Unavailable) return {RobotiqError::Unavailable, "gripper unavailable (\"?\")", 0};
  return {r.kind == RobotiqReply::Kind::Invalid ? r.error : RobotiqError::UnexpectedReply,
          "expected \"ack\" to a SET, got " + brief(line), 0};
}

RobotiqCheck checkRobotiqGetReply(RobotiqVar asked, std::string_view line) {
  const RobotiqReply r = parseRobotiqReply(line);
  const std::string name(robotiqVarName(asked));
  if (r.has_var && r.var != asked) {
    return {RobotiqError::UnexpectedReply, "GET " + name + " was answered with " + brief(line), 0};
  }
  switch (r.kind) {
    case RobotiqReply::Kind::Value:
      return {RobotiqError::None, {}, r.value};
    case RobotiqReply::Kind::Unavailable:
      return {RobotiqError::Unavailable, name + " cannot be read now (\"?\": e-stop)", 0};
    case RobotiqReply::Kind::Ack:
      return {RobotiqError::UnexpectedReply, "GET " + name + " was answered with \"ack\"", 0};
    case RobotiqReply::Kind::Invalid:
      break;
  }
  return {r.error, r.why, 0};
}

std::optional<core::GripperStatus> gripperStatusFromObj(int obj) {
  if (obj < 0 || obj > 3) return std::nullopt;
  return static_cast<core::GripperStatus>(obj);
}

int objFromGripperStatus(core::GripperStatus status) { return static_cast<int>(status); }

GripperCalibration::GripperCalibration(int open_count, double open_width_m, int closed_count, double closed_width_m)
    : open_count_(open_count),
      open_width_m_(open_width_m),
      closed_count_(closed_count),
      closed_width_m_(closed_width_m) {
  if (open_count < 0 || closed_count > kMaxCount || open_count >= closed_count) {
    throw std::invalid_argument("gripper calibration needs 0 <= open_count < closed_count <= 255, got " +
                                std::to_string(open_count) + " and " + std::to_string(closed_count));
  }
  if (!std::isfinite(open_width_m) || !std::isfinite(closed_width_m) || closed_width_m < 0.0 ||
      open_width_m <= closed_width_m) {
    throw std::invalid_argument("gripper calibration needs open_width_m > closed_width_m >= 0, both finite");
  }
}

double GripperCalibration::widthFromCount(int pos_count) const {
  const int c = std::clamp(pos_count, open_count_, closed_count_);
  return open_width_m_ - (c - open_count_) * metresPerCount();
}

int GripperCalibration::countFromWidth(double width_m) const {
  if (!std::isfinite(width_m)) throw std::invalid_argument("gripper width is not finite");
  const double w = std::clamp(width_m, closed_width_m_, open_width_m_);
  // In [0, closed - open] after the clamp, so the conversion cannot overflow.
  const double steps = std::round((open_width_m_ - w) / metresPerCount());
  return std::clamp(open_count_ + static_cast<int>(steps), open_count_, closed_count_);
}

namespace {
// One linear map for SPE and FOR over the ranges of core::ArmLimits (the 2F-85 datasheet).
int countIn(double value, double lo, double hi, const char* what) {
  if (!std::isfinite(value)) throw std::invalid_argument(std::string("gripper ") + what + " is not finite");
  const double t = (std::clamp(value, lo, hi) - lo) / (hi - lo);
  return std::clamp(static_cast<int>(std::lround(t * kMaxCount)), 0, kMaxCount);
}
double valueOf(int count, double lo, double hi) {
  return lo + (hi - lo) * static_cast<double>(std::clamp(count, 0, kMaxCount)) / kMaxCount;
}
const core::ArmLimits kNominal{};
}  // namespace

int robotiqSpeedCount(double speed_mps) {
  return countIn(speed_mps, kNominal.gripper_speed_min_mps, kNominal.gripper_speed_max_mps, "speed");
}
double robotiqSpeedFromCount(int count) {
  return valueOf(count, kNominal.gripper_speed_min_mps, kNominal.gripper_speed_max_mps);
}
int robotiqForceCount(double force_n) {
  return countIn(force_n, kNominal.gripper_force_min_n, kNominal.gripper_force_max_n, "force");
}
double robotiqForceFromCount(int count) {
  return valueOf(count, kNominal.gripper_force_min_n, kNominal.gripper_force_max_n);
}

std::vector<RobotiqStep> robotiqActivationSequence() {
  using K = RobotiqStep::Kind;
  using V = RobotiqVar;
  RobotiqStep wait;
  wait.kind = K::Wait;
  wait.wait_s = 1.0;
  return {
      conditions(K::DoneIf, {{V::Sta, 3, true}}),
      set({{V::Act, 0}}),
      set({{V::Atr, 0}}),
      conditions(K::PollUntil, {{V::Act, 0, true}, {V::Sta, 0, true}}),
      set({{V::Act, 1}}),
      wait,
      conditions(K::PollUntil, {{V::Act, 1, true}, {V::Sta, 3, true}}),
  };
}

std::vector<RobotiqStep> robotiqMoveSequence(int pos_count, int speed_count, int force_count) {
  using K = RobotiqStep::Kind;
  using V = RobotiqVar;
  const std::array<std::pair<const char*, int>, 3> values = {
      {{"position", pos_count}, {"speed", speed_count}, {"force", force_count}}};
  for (const auto& [name, v] : values) {
    if (v < 0 || v > kMaxCount) {
      throw std::invalid_argument(std::string("gripper ") + name + " " + std::to_string(v) + " is outside [0, 255]");
    }
  }
  return {
      set({{V::Pos, pos_count}, {V::Spe, speed_count}, {V::For, force_count}, {V::Gto, 1}}),
      conditions(K::PollUntil, {{V::Pre, pos_count, true}}),
      conditions(K::PollUntil, {{V::Obj, 0, false}}),
  };
}

std::vector<std::string> robotiqStepRequests(const RobotiqStep& step) {
  std::vector<std::string> lines;
  switch (step.kind) {
    case RobotiqStep::Kind::Set:
      lines.push_back(formatRobotiqSet(step.assignments));
      break;
    case RobotiqStep::Kind::DoneIf:
    case RobotiqStep::Kind::PollUntil:
      for (const auto& c : step.conditions) lines.push_back(formatRobotiqGet(c.var));
      break;
    case RobotiqStep::Kind::Wait:
      break;
  }
  return lines;
}

RobotiqRequestParse parseRobotiqRequest(std::string_view line) {
  RobotiqRequestParse p;
  const auto fail = [&](RobotiqError e, std::string why) {
    p.request.reset();
    p.error = e;
    p.why = std::move(why);
    return p;
  };
  // SET has at most seven pairs; anything longer is refused without splitting all of it.
  constexpr std::size_t kMaxWords = 1 + 2 * 7;
  const auto w = words(line, kMaxWords);
  if (w.empty()) return fail(RobotiqError::Malformed, "empty request");
  if (w.size() > kMaxWords) return fail(RobotiqError::Malformed, "request has too many words");
  RobotiqRequest r;
  if (w[0] == "GET") {
    if (w.size() != 2) return fail(RobotiqError::Malformed, "GET takes exactly one variable");
    const auto var = robotiqVarFromName(w[1]);
    if (!var) return fail(RobotiqError::UnknownVariable, "unknown variable " + brief(w[1]));
    r.kind = RobotiqRequest::Kind::Get;
    r.var = *var;
    r.var_name = std::string(w[1]);
  } else if (w[0] == "SET") {
    AssignmentsParse a = parseAssignments(std::span<const std::string_view>(w).subspan(1));
    if (a.error != RobotiqError::None) return fail(a.error, std::move(a.why));
    r.kind = RobotiqRequest::Kind::Set;
    r.assignments = std::move(a.assignments);
  } else {
    return fail(RobotiqError::Malformed, "request " + brief(line) + " is neither SET nor GET");
  }
  p.request = std::move(r);
  return p;
}

std::string formatRobotiqAck() { return "ack"; }

std::string formatRobotiqValue(std::string_view var_name, int value) {
  requireKnownName(var_name);
  if (value < 0 || value > kMaxCount) {
    throw std::invalid_argument(std::string(var_name) + " value " + std::to_string(value) + " is outside [0, 255]");
  }
  return std::string(var_name) + " " + std::to_string(value);
}

std::string formatRobotiqUnavailable(std::string_view var_name) {
  requireKnownName(var_name);
  return std::string(var_name) + " ?";
}

std::string joinRobotiqReplies(std::span<const std::string> replies) {
  std::string out;
  for (std::size_t i = 0; i < replies.size(); ++i) {
    if (i > 0) out.push_back('\n');
    out += replies[i];
  }
  return out;
}

}  // namespace twinsert::ur
