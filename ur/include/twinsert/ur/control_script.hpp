// The URScript program the PC sends headless to the robot's primary port 30001 (UR_PROTOCOLS.md
// facts 4-6): our own External Control program. It connects back to the PC's reverse port, reads
// 8-int32 messages (reverse_interface.hpp) and runs servoj from them, and it is its own watchdog:
// a read that times out runs stopj and halt, so an arm never keeps moving on a silent PC.
//
// Both sides use this file: the backend writes the program with makeControlScript(), the emulator
// recognises it with parseControlScript() and runs its loop natively (it cannot interpret URScript).
// A program that parseControlScript() does not accept is one the emulator refuses, as a controller
// refuses a program it cannot run.
//
// Delivery (fact 6): "stop program\n" first is not needed; the program text is
//   "def twinsertControl():\n" ... "end\n"
// and ProgramReceiver splits the primary port's byte stream into whole programs.
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace twinsert::ur {

constexpr int kPrimaryPort = 30001;
constexpr int kSecondaryPort = 30002;
constexpr std::string_view kControlProgramName = "twinsertControl";
// A program larger than this is refused by the receiver (ours is about 3 KB).
constexpr std::size_t kMaxProgramBytes = 64 * 1024;
// The script's jump guard (fact 5): a target that needs more than this from the last command or
// from the actual position is ignored.
constexpr double kJointIgnoreSpeedRadPerS = 20.0;

struct ControlScriptParameters {
  std::string pc_address = "127.0.0.1";   // where the robot connects back (dotted IPv4)
  int reverse_port = 50001;               // the PC's reverse-interface listener
  double servoj_lookahead_time_s = 0.03;  // servoj lookahead_time, [0.03, 0.2] (fact 4)
  double servoj_gain = 2000.0;            // servoj gain, [100, 2000] (fact 4)
  int value_scale = 1000000;              // MULT_jointstate (fact 2)
  friend bool operator==(const ControlScriptParameters&, const ControlScriptParameters&) = default;
};

// The whole program text, "def twinsertControl():\n" through "end\n". Throws std::invalid_argument
// for an address that is not dotted IPv4, a port outside 1-65535, or servoj values outside their
// ranges.
std::string makeControlScript(const ControlScriptParameters& parameters);

// Recognises our program and reads its parameters back. Fails (with `error` naming what is
// missing or wrong) for any other program: another def name, no reverse socket_open, values out
// of range. Never throws.
struct ControlScriptParse {
  std::optional<ControlScriptParameters> parameters;
  std::string error;
  bool ok() const { return parameters.has_value(); }
};
ControlScriptParse parseControlScript(std::string_view program);

// Splits the primary port's stream into programs: a "def NAME():" line at column 0 opens one, the
// matching "end" line at column 0 closes it; lines outside a program ("stop program", blanks) are
// reported as commands. Bounded by kMaxProgramBytes; an oversize program is reported once and
// skipped through its "end". Never throws on input.
struct PrimaryEvent {
  enum class Kind { Program, Command, Oversize };
  Kind kind = Kind::Program;
  std::string text;  // Program: the whole program ("def..." through "end\n"); Command: the line
};
class ProgramReceiver {
 public:
  void feed(std::string_view bytes, std::vector<PrimaryEvent>& out);
  std::size_t pending() const { return program_.size() + line_.size(); }

 private:
  void onLine(std::string_view line, std::vector<PrimaryEvent>& out);
  std::string line_;     // the current line, without its '\n'
  std::string program_;  // the program so far, while inside one
  bool in_program_ = false;
  bool oversize_ = false;
};

}  // namespace twinsert::ur
