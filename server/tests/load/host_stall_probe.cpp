#include "host_stall_probe.hpp"

#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <stdexcept>

namespace twinsert::load {

HostStallProbe::HostStallProbe(std::chrono::microseconds threshold, std::chrono::microseconds period)
    : threshold_(threshold), period_(period) {
  if (!(period.count() > 0 && period < threshold))
    throw std::invalid_argument("HostStallProbe: the period must be positive and shorter than the threshold");
  cpu_set_t allowed;
  CPU_ZERO(&allowed);
  std::vector<int> cpus;
  if (::sched_getaffinity(0, sizeof allowed, &allowed) == 0) {
    for (int c = 0; c < CPU_SETSIZE; ++c)
      if (CPU_ISSET(c, &allowed)) cpus.push_back(c);
  }
  if (cpus.empty()) cpus.push_back(-1);
  for (const int cpu : cpus) threads_.emplace_back([this, cpu] { watch(cpu); });
}

HostStallProbe::~HostStallProbe() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  for (std::thread& t : threads_) t.join();
}

void HostStallProbe::watch(int cpu) {
  if (cpu >= 0) {
    cpu_set_t one;
    CPU_ZERO(&one);
    CPU_SET(cpu, &one);
    (void)::pthread_setaffinity_np(::pthread_self(), sizeof one, &one);  // unpinned if refused
  }
  auto due = Clock::now() + period_;
  for (;;) {
    std::this_thread::sleep_until(due);
    const auto woke = Clock::now();
    const auto late = woke - due;
    {
      std::lock_guard lock(mutex_);
      if (stop_) return;
      if (late > threshold_) stalls_.push_back({woke, late});
    }
    // A late wake restarts the schedule from now, as the control loop's does.
    due = late > period_ ? woke + period_ : due + period_;
  }
}

std::vector<HostStallProbe::Stall> HostStallProbe::mergedBetween(Clock::time_point from, Clock::time_point to) const {
  std::vector<Stall> in;
  {
    std::lock_guard lock(mutex_);
    for (const Stall& s : stalls_)
      if (s.woke >= from && s.woke <= to) in.push_back(s);
  }
  std::sort(in.begin(), in.end(), [](const Stall& a, const Stall& b) { return a.woke - a.late < b.woke - b.late; });
  std::vector<Stall> merged;
  for (const Stall& s : in) {
    if (!merged.empty() && s.woke - s.late <= merged.back().woke) {
      Stall& m = merged.back();
      const auto begin = std::min(m.woke - m.late, s.woke - s.late);
      m.woke = std::max(m.woke, s.woke);
      m.late = m.woke - begin;
    } else {
      merged.push_back(s);
    }
  }
  return merged;
}

std::size_t HostStallProbe::stallsBetween(Clock::time_point from, Clock::time_point to) const {
  return mergedBetween(from, to).size();
}

HostStallProbe::Clock::duration HostStallProbe::longestBetween(Clock::time_point from, Clock::time_point to) const {
  Clock::duration longest{};
  for (const Stall& s : mergedBetween(from, to)) longest = std::max(longest, s.late);
  return longest;
}

}  // namespace twinsert::load
