// The Robotiq 2F-85 URCap's ASCII protocol on the robot's port 63352 (UR_PROTOCOLS.md facts 22-24),
// for both sides: the PC's gripper client and the emulator's gripper server.
//
//   PC -> robot, one line each:  "SET V v [V v ...]\n" -> "ack"      "GET V\n" -> "V value"
//
// Framing of replies: the real URCap's "ack" has no trailing newline (inferred from clients that
// compare with exactly "ack"), and several GETs sent in one write are answered as newline-separated
// lines. So the formatters here write every reply without a newline and joinRobotiqReplies() joins
// the replies to one read with '\n'; the parsers accept a reply with or without it. A client feeds a
// protocol::LineDecoder and takes a reply from a complete line, or from pendingText() once it is whole
// ("ack", "V ?", or a 3-digit value) or the socket has gone quiet (flush()).
//
// During an e-stop a GET is answered with '?' in place of the value: "POS ?", which is what ur_rtde's
// getVar() reads (the '?' as the second word); a bare "?" is accepted too. Values are 0-255; see robotiqVarMax() for
// the narrower variables. Parsers never throw; formatters throw std::invalid_argument for a request the gripper must
// never get.
#pragma once

#include <cstddef>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "twinsert/core/cell_interface.hpp"
#include "twinsert/protocol/line_decoder.hpp"

namespace twinsert::ur {

constexpr int kRobotiqGripperPort = 63352;
constexpr std::size_t kRobotiqMaxLineBytes = 256;  // the longest SET of all seven variables is ~50 bytes

inline protocol::LineDecoder makeRobotiqLineDecoder() { return protocol::LineDecoder(kRobotiqMaxLineBytes); }

// The URCap's variables (the Robotiq registers without their r/g prefix).
enum class RobotiqVar {
  Act,  // activation request, 0/1
  Gto,  // go to the requested position, 0/1
  Atr,  // automatic release, 0/1
  Ard,  // auto-release direction, 0/1 (ur_rtde spells it ARD, the Python client ADR: both parse)
  For,  // force, 0-255
  Spe,  // speed, 0-255
  Pos,  // position request on SET, actual position on GET: 0 open ... 255 closed
  Sta,  // gripper status: 0 reset, 1 activating, 3 active (read only)
  Pre,  // echo of the requested position (read only)
  Obj,  // object detection: 0 moving, 1 stopped opening, 2 stopped closing, 3 at target (read only)
  Flt,  // fault code (read only)
};
std::string_view robotiqVarName(RobotiqVar var);                      // "ACT", ..., "ARD", ..., "FLT"
std::optional<RobotiqVar> robotiqVarFromName(std::string_view name);  // exact upper case; "ADR" -> Ard
bool isRobotiqWritable(RobotiqVar var);                               // ACT GTO ATR ARD FOR SPE POS
int robotiqVarMax(RobotiqVar var);  // 1 for the bits, 3 for STA and OBJ, 255 otherwise (minimum 0)

struct RobotiqAssignment {
  RobotiqVar var = RobotiqVar::Pos;
  int value = 0;
  friend bool operator==(const RobotiqAssignment&, const RobotiqAssignment&) = default;
};

enum class RobotiqError {
  None,
  Malformed,          // not a SET/GET line or not a reply: wrong words, missing or extra fields
  UnknownVariable,    // a name not in RobotiqVar
  ReadOnlyVariable,   // SET of STA, PRE, OBJ or FLT
  ValueOutOfRange,    // not a decimal integer in [0, robotiqVarMax] (in a reply: in [0, 255])
  DuplicateVariable,  // the same variable twice in one SET
  UnexpectedReply,    // a well-formed reply, but not to this request ("ack" to a GET, another variable)
  Unavailable,        // '?' in place of a value: the gripper cannot be read (e-stop)
};
std::string_view robotiqErrorName(RobotiqError error);

// --- PC side -------------------------------------------------------------------------------------

// "SET POS 128 SPE 255 FOR 150 GTO 1\n", in the order given. Throws std::invalid_argument for an
// empty list, a read-only variable, a duplicate or a value outside [0, robotiqVarMax].
std::string formatRobotiqSet(std::span<const RobotiqAssignment> assignments);
std::string formatRobotiqGet(RobotiqVar var);  // "GET POS\n"

struct RobotiqReply {
  enum class Kind { Ack, Value, Unavailable, Invalid };
  Kind kind = Kind::Invalid;
  RobotiqVar var = RobotiqVar::Pos;  // Value, and Unavailable when the reply named one
  bool has_var = false;
  int value = 0;                            // Value
  RobotiqError error = RobotiqError::None;  // Invalid: why
  std::string why;                          // Invalid: what was wrong, briefly
};
// One reply line, with or without its newline.
RobotiqReply parseRobotiqReply(std::string_view line);

// A reply checked against its request: `value` is set for a GET. Unavailable for '?'.
struct RobotiqCheck {
  RobotiqError error = RobotiqError::None;
  std::string why;
  int value = 0;
  bool ok() const { return error == RobotiqError::None; }
};
RobotiqCheck checkRobotiqSetReply(std::string_view line);
RobotiqCheck checkRobotiqGetReply(RobotiqVar asked, std::string_view line);

// OBJ <-> GripperStatus (same numbers). Nothing for a value outside 0-3.
std::optional<core::GripperStatus> gripperStatusFromObj(int obj);
int objFromGripperStatus(core::GripperStatus status);

// POS count <-> jaw width between the finger pads, linear between two calibrated points (the Python
// client's auto_calibrate: open fully, read POS; close fully, read POS). The default is nominal:
// count 13 (where a full-open request stops, fact 24) at 0.085 m, count 255 at 0 m, 0.351 mm/count;
// a real gripper is calibrated. Counts beyond the calibrated ones give the end widths, since the
// fingers go no further.
class GripperCalibration {
 public:
  GripperCalibration() = default;
  // Throws std::invalid_argument unless 0 <= open_count < closed_count <= 255 and
  // open_width_m > closed_width_m >= 0, all finite.
  GripperCalibration(int open_count, double open_width_m, int closed_count, double closed_width_m);

  double widthFromCount(int pos_count) const;  // clamped to [closed_width_m, open_width_m]
  // The nearest count, clamped to [open_count, closed_count]. Throws std::invalid_argument for a
  // non-finite width.
  int countFromWidth(double width_m) const;
  double metresPerCount() const { return (open_width_m_ - closed_width_m_) / (closed_count_ - open_count_); }

  int openCount() const { return open_count_; }
  int closedCount() const { return closed_count_; }
  double openWidth_m() const { return open_width_m_; }
  double closedWidth_m() const { return closed_width_m_; }

 private:
  int open_count_ = 13;
  double open_width_m_ = 0.085;
  int closed_count_ = 255;
  double closed_width_m_ = 0.0;
};

// SPE and FOR counts <-> speed and force, linear over the 2F-85 datasheet ranges that
// core::ArmLimits states (0.02-0.15 m/s, 20-235 N): count 0 is the minimum, 255 the maximum. Values
// outside the range clamp to its ends. Throws std::invalid_argument for a non-finite value.
int robotiqSpeedCount(double speed_mps);
double robotiqSpeedFromCount(int count);  // clamped to 0-255 first
int robotiqForceCount(double force_n);
double robotiqForceFromCount(int count);

// The activation and move sequences of fact 23 as data, so that the client runs them and the
// emulator's tests check its server against the same steps. A step is one of:
//   DoneIf:    GET each variable of `conditions`; if all hold, the sequence has succeeded (skip the rest)
//   Set:       send one SET of `assignments`, expect "ack"
//   Wait:      sleep wait_s
//   PollUntil: GET each variable of `conditions` until all hold (the caller owns the timeout)
struct RobotiqCondition {
  RobotiqVar var = RobotiqVar::Sta;
  int value = 0;
  bool equal = true;  // holds when (actual == value) == equal
  bool holds(int actual) const { return (actual == value) == equal; }
  friend bool operator==(const RobotiqCondition&, const RobotiqCondition&) = default;
};

struct RobotiqStep {
  enum class Kind { DoneIf, Set, Wait, PollUntil };
  Kind kind = Kind::Set;
  std::vector<RobotiqAssignment> assignments;  // Set
  std::vector<RobotiqCondition> conditions;    // DoneIf, PollUntil
  double wait_s = 0.0;                         // Wait
};

// DoneIf STA==3; SET ACT 0; SET ATR 0; PollUntil ACT==0, STA==0; SET ACT 1; Wait 1 s;
// PollUntil ACT==1, STA==3.
std::vector<RobotiqStep> robotiqActivationSequence();
// SET POS p SPE s FOR f GTO 1; PollUntil PRE==p; PollUntil OBJ!=0. The final OBJ is the result
// (gripperStatusFromObj). Throws std::invalid_argument for a value outside 0-255.
std::vector<RobotiqStep> robotiqMoveSequence(int pos_count, int speed_count, int force_count);
// The request lines a step sends (one SET, or one GET per condition; none for Wait).
std::vector<std::string> robotiqStepRequests(const RobotiqStep& step);

// --- Robot side ----------------------------------------------------------------------------------

struct RobotiqRequest {
  enum class Kind { Set, Get };
  Kind kind = Kind::Get;
  std::vector<RobotiqAssignment> assignments;  // Set, in the order sent
  RobotiqVar var = RobotiqVar::Pos;            // Get
  std::string var_name;                        // Get: the name as sent ("ADR"), which the reply echoes
};
struct RobotiqRequestParse {
  std::optional<RobotiqRequest> request;
  RobotiqError error = RobotiqError::None;
  std::string why;
  bool ok() const { return error == RobotiqError::None; }
};
// One request line (with or without its newline), validated like formatRobotiqSet. Never throws.
RobotiqRequestParse parseRobotiqRequest(std::string_view line);

std::string formatRobotiqAck();                                        // "ack"
std::string formatRobotiqValue(std::string_view var_name, int value);  // "POS 128"; throws outside 0-255
std::string formatRobotiqUnavailable(std::string_view var_name);       // "POS ?"
// The replies to the requests of one read, '\n'-separated, no trailing newline.
std::string joinRobotiqReplies(std::span<const std::string> replies);

}  // namespace twinsert::ur
