#include "twinsert/ur/realtime.hpp"

#include <pthread.h>
#include <sched.h>

#include <cstring>

namespace twinsert::ur {

std::string setThreadRealtimePriority(int priority) {
  if (priority < 1 || priority > 99) return "real-time priority " + std::to_string(priority) + " is outside 1-99";
  sched_param p{};
  p.sched_priority = priority;
  const int rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &p);
  if (rc != 0) return std::string("SCHED_FIFO refused: ") + std::strerror(rc);
  return {};
}

}  // namespace twinsert::ur
