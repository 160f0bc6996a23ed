#include "twinsert/ur/control_script.hpp"

#include <arpa/inet.h>

#include <charconv>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "twinsert/ur/reverse_interface.hpp"

namespace twinsert::ur {

namespace {

bool isDottedIpv4(const std::string& a) {
  in_addr out{};
  return inet_pton(AF_INET, a.c_str(), &out) == 1;
}

std::string number(double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.6g", v);
  return buf;
}

// The program body. Its behaviour follows the External Control facts (UR_PROTOCOLS.md 2-5): the
// message layout, the first blocking read, the per-message timeout as the watchdog, servoj at the
// controller's step time with extrapolation on a cycle without a new target, the 20 rad/s jump
// guard, and STOPPED ending the program. The placeholders are filled by makeControlScript and read
// back by parseControlScript, so both stay in one place.
constexpr const char* kTemplate = R"(def twinsertControl():
  # twinsert external control v1: servoj from the PC's reverse interface (docs/ur.md)
  global MULT_jointstate = @SCALE@
  global STEPTIME = get_steptime()
  global MODE_STOPPED = -2
  global MODE_IDLE = 0
  global MODE_SERVOJ = 1
  global JOINT_IGNORE_SPEED = @IGNORE@
  global cmd_servo_q = get_actual_joint_positions()
  global cmd_servo_fresh = False
  global control_mode = MODE_IDLE
  global keep_running = True

  def withinJumpGuard(target):
    actual = get_actual_joint_positions()
    i = 0
    while i < 6:
      if norm(target[i] - cmd_servo_q[i]) / STEPTIME > JOINT_IGNORE_SPEED:
        return False
      end
      if norm(target[i] - actual[i]) / STEPTIME > JOINT_IGNORE_SPEED:
        return False
      end
      i = i + 1
    end
    return True
  end

  thread servoThread():
    while keep_running:
      if control_mode == MODE_SERVOJ:
        if cmd_servo_fresh:
          q = cmd_servo_q
          cmd_servo_fresh = False
        else:
          q = get_target_joint_positions()
          qd = get_target_joint_speeds()
          i = 0
          while i < 6:
            q[i] = q[i] + qd[i] * STEPTIME
            i = i + 1
          end
        end
        servoj(q, t=STEPTIME, lookahead_time=@LOOKAHEAD@, gain=@GAIN@)
      else:
        sync()
      end
    end
  end

  socket_ok = socket_open("@PC_ADDRESS@", @REVERSE_PORT@, "reverse_socket")
  if not socket_ok:
    textmsg("twinsert: cannot reach the PC's reverse interface")
    halt
  end
  servo_thread = run servoThread()
  read_timeout = 0
  while keep_running:
    params = socket_read_binary_integer(8, "reverse_socket", read_timeout)
    if params[0] == 0:
      textmsg("Socket timed out waiting for command on reverse_socket")
      keep_running = False
      stopj(4.0)
      halt
    end
    read_timeout = params[1] / 1000.0
    mode = params[8]
    if mode == MODE_SERVOJ:
      target = [params[2] / MULT_jointstate, params[3] / MULT_jointstate, params[4] / MULT_jointstate, params[5] / MULT_jointstate, params[6] / MULT_jointstate, params[7] / MULT_jointstate]
      if withinJumpGuard(target):
        cmd_servo_q = target
        cmd_servo_fresh = True
      else:
        popup("External Control speed limit: a target was ignored", blocking=False)
      end
      control_mode = MODE_SERVOJ
    elif mode == MODE_STOPPED:
      keep_running = False
    else:
      control_mode = MODE_IDLE
    end
  end
  kill servo_thread
  stopj(4.0)
  socket_close("reverse_socket")
end
)";

void replace(std::string& s, std::string_view key, const std::string& value) {
  for (std::size_t at = s.find(key); at != std::string::npos; at = s.find(key, at + value.size()))
    s.replace(at, key.size(), value);
}

bool parseDouble(const std::string& text, double& out) {
  const char* b = text.data();
  const auto [p, ec] = std::from_chars(b, b + text.size(), out);
  return ec == std::errc() && p == b + text.size() && std::isfinite(out);
}

std::string checkParameters(const ControlScriptParameters& p) {
  if (!isDottedIpv4(p.pc_address)) return "pc_address '" + p.pc_address.substr(0, 64) + "' is not dotted IPv4";
  if (p.reverse_port < 1 || p.reverse_port > 65535)
    return "reverse_port " + std::to_string(p.reverse_port) + " is outside 1-65535";
  if (!(p.servoj_lookahead_time_s >= 0.03 && p.servoj_lookahead_time_s <= 0.2))
    return "servoj lookahead_time " + number(p.servoj_lookahead_time_s) + " s is outside [0.03, 0.2]";
  if (!(p.servoj_gain >= 100.0 && p.servoj_gain <= 2000.0))
    return "servoj gain " + number(p.servoj_gain) + " is outside [100, 2000]";
  if (p.value_scale != static_cast<int>(kReverseValueScale))
    return "MULT_jointstate " + std::to_string(p.value_scale) + " is not " + number(kReverseValueScale);
  return {};
}

}  // namespace

std::string makeControlScript(const ControlScriptParameters& parameters) {
  if (const std::string why = checkParameters(parameters); !why.empty()) throw std::invalid_argument(why);
  std::string s = kTemplate;
  replace(s, "@SCALE@", std::to_string(parameters.value_scale));
  replace(s, "@IGNORE@", number(kJointIgnoreSpeedRadPerS));
  replace(s, "@LOOKAHEAD@", number(parameters.servoj_lookahead_time_s));
  replace(s, "@GAIN@", number(parameters.servoj_gain));
  replace(s, "@PC_ADDRESS@", parameters.pc_address);
  replace(s, "@REVERSE_PORT@", std::to_string(parameters.reverse_port));
  return s;
}

ControlScriptParse parseControlScript(std::string_view program) {
  ControlScriptParse r;
  const std::string text(program.substr(0, kMaxProgramBytes));
  const std::string head = "def " + std::string(kControlProgramName) + "():";
  if (text.rfind(head, 0) != 0) {
    r.error = "not a " + std::string(kControlProgramName) + " program (it must start with '" + head + "')";
    return r;
  }
  ControlScriptParameters p;
  // Each value sits between a fixed prefix and a fixed suffix that makeControlScript writes.
  auto between = [&](std::string_view prefix, std::string_view suffix, std::string& out) {
    const std::size_t at = text.find(prefix);
    if (at == std::string::npos) return false;
    const std::size_t from = at + prefix.size();
    const std::size_t to = text.find(suffix, from);
    if (to == std::string::npos || to - from > 32) return false;
    out = text.substr(from, to - from);
    return true;
  };
  auto integer = [](const std::string& t, long long& out) {
    const auto [end, ec] = std::from_chars(t.data(), t.data() + t.size(), out);
    return ec == std::errc() && end == t.data() + t.size();
  };
  std::string address, port, lookahead, gain, scale;
  long long port_value = 0, scale_value = 0;
  if (!between("socket_open(\"", "\", ", address) || !between(address + "\", ", ", \"reverse_socket\")", port) ||
      !integer(port, port_value)) {
    r.error = "the program opens no reverse_socket";
    return r;
  }
  p.pc_address = address;
  p.reverse_port = port_value > 65535 || port_value < 0 ? -1 : static_cast<int>(port_value);
  std::string servo;  // "0.03, gain=2000"
  const bool has_servo = between("servoj(q, t=STEPTIME, lookahead_time=", ")\n", servo);
  const std::size_t comma = servo.find(", gain=");
  if (has_servo && comma != std::string::npos) {
    lookahead = servo.substr(0, comma);
    gain = servo.substr(comma + 7);
  }
  if (!has_servo || comma == std::string::npos || !parseDouble(lookahead, p.servoj_lookahead_time_s) ||
      !parseDouble(gain, p.servoj_gain)) {
    r.error = "the program has no servoj(q, t=STEPTIME, lookahead_time=..., gain=...) call";
    return r;
  }
  if (!between("global MULT_jointstate = ", "\n", scale) || !integer(scale, scale_value)) {
    r.error = "the program sets no MULT_jointstate";
    return r;
  }
  p.value_scale = scale_value > 2000000000LL || scale_value < 0 ? 0 : static_cast<int>(scale_value);
  if (const std::string why = checkParameters(p); !why.empty()) {
    r.error = why;
    return r;
  }
  r.parameters = p;
  return r;
}

void ProgramReceiver::feed(std::string_view bytes, std::vector<PrimaryEvent>& out) {
  for (const char c : bytes) {
    if (c != '\n') {
      // A line is at most a program long; beyond that it is dropped like an oversize program.
      if (line_.size() < kMaxProgramBytes) line_.push_back(c);
      continue;
    }
    std::string line = std::move(line_);
    line_.clear();
    if (!line.empty() && line.back() == '\r') line.pop_back();
    onLine(line, out);
  }
}

void ProgramReceiver::onLine(std::string_view line, std::vector<PrimaryEvent>& out) {
  if (!in_program_) {
    if (line.rfind("def ", 0) == 0 && line.size() > 7 && line.substr(line.size() - 3) == "():") {
      in_program_ = true;
      oversize_ = false;
      program_.assign(line);
      program_.push_back('\n');
    } else if (!line.empty()) {
      out.push_back({PrimaryEvent::Kind::Command, std::string(line)});
    }
    return;
  }
  if (!oversize_) {
    if (program_.size() + line.size() + 1 > kMaxProgramBytes) {
      oversize_ = true;
      program_.clear();
      out.push_back({PrimaryEvent::Kind::Oversize, {}});
    } else {
      program_.append(line);
      program_.push_back('\n');
    }
  }
  if (line == "end") {
    in_program_ = false;
    if (!oversize_) out.push_back({PrimaryEvent::Kind::Program, std::move(program_)});
    program_.clear();
    oversize_ = false;
  }
}

}  // namespace twinsert::ur
