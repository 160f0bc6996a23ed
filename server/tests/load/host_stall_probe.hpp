// A watch on the host, not on the server: how often this machine leaves a sleeping thread
// unscheduled. On the project's VMs every thread, SCHED_FIFO or not, is now and then woken 10 to
// 190 ms late, on both CPUs at once or on one, with the machine over 80% idle
// (docs/benchmarks.md, "Server hardening"). A timing test that counts a paced loop's missed
// cycles runs this beside it, so that a cycle lost to such a stall is told from one the code lost.
#pragma once

#include <chrono>
#include <cstddef>
#include <mutex>
#include <thread>
#include <vector>

namespace twinsert::load {

class HostStallProbe {
 public:
  using Clock = std::chrono::steady_clock;

  // One stall: a wake-up `late` after its time, ending at `woke`.
  struct Stall {
    Clock::time_point woke;
    Clock::duration late;
  };

  // Starts one thread per CPU this process may run on, each pinned to its CPU (unpinned where
  // pinning is refused) and sleeping on a `period` schedule. A wake-up later than `threshold`
  // is a stall. The threads take the creating thread's scheduling class and niceness, so create
  // the probe where it sees what the watched loop sees (before lowering the test's priority).
  // Throws std::invalid_argument unless 0 < period < threshold.
  explicit HostStallProbe(std::chrono::microseconds threshold,
                          std::chrono::microseconds period = std::chrono::microseconds(1000));
  ~HostStallProbe();  // stops and joins the threads
  HostStallProbe(const HostStallProbe&) = delete;
  HostStallProbe& operator=(const HostStallProbe&) = delete;

  // The stalls that ended within [from, to], those seen on several CPUs at once counted once
  // (two stalls are one where their intervals [woke - late, woke] overlap).
  std::size_t stallsBetween(Clock::time_point from, Clock::time_point to) const;
  // The longest stall that ended within [from, to]; zero if none.
  Clock::duration longestBetween(Clock::time_point from, Clock::time_point to) const;
  // The number of probe threads (the CPUs watched).
  std::size_t threads() const { return threads_.size(); }

 private:
  void watch(int cpu);
  std::vector<Stall> mergedBetween(Clock::time_point from, Clock::time_point to) const;

  const Clock::duration threshold_;
  const Clock::duration period_;
  mutable std::mutex mutex_;
  bool stop_ = false;
  std::vector<Stall> stalls_;
  std::vector<std::thread> threads_;
};

}  // namespace twinsert::load
