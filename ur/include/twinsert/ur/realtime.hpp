// Real-time scheduling for the threads on a 500 Hz servo path: the control loop that waits on the
// controller's packages (and the emulator's cycle thread). On a stock kernel a woken thread can
// start hundreds of microseconds late under load (docs/benchmarks.md, BM_Host_WakeupLateness);
// SCHED_FIFO puts it ahead of every normal thread. Needs root or CAP_SYS_NICE (or an rtprio limit).
#pragma once

#include <string>

namespace twinsert::ur {

// Gives the calling thread SCHED_FIFO at `priority` (1-99). Returns an empty string on success,
// otherwise why not (the thread keeps its old policy). Never throws.
std::string setThreadRealtimePriority(int priority);

}  // namespace twinsert::ur
