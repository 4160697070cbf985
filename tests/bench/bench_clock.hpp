#pragma once

// What the per-sample timings of the benchmarks share: the clock they read and its own cost.

#include <algorithm>
#include <chrono>

namespace flexctl::bench {

using Clock = std::chrono::steady_clock;

/// Cost of one Clock::now() pair [s]: the fastest of 1000, subtracted from every timed sample.
inline double clock_overhead_s() {
  double overhead_s = 1.0;
  for (int i = 0; i < 1000; ++i) {
    const auto a = Clock::now();
    const auto b = Clock::now();
    overhead_s = std::min(overhead_s, std::chrono::duration<double>(b - a).count());
  }
  return overhead_s;
}

}  // namespace flexctl::bench
