#pragma once

/// @file
/// Latency distributions of a loop (wake lateness, compute time) in fixed memory, fit for the
/// real-time thread.

#include <array>
#include <cstddef>
#include <cstdint>
#include <limits>

namespace flexctl::runtime {

/// p50 / p99 / max of a latency distribution [us]; NaN when nothing was recorded.
struct Percentiles {
  double p50 = std::numeric_limits<double>::quiet_NaN();
  double p99 = std::numeric_limits<double>::quiet_NaN();
  double max = std::numeric_limits<double>::quiet_NaN();
};

/// Fixed-bin latency histogram: 1 us bins on [0, 1 ms), 100 us bins on [1 ms, 100 ms), one
/// overflow bin. Percentiles are the upper edge of the bin holding them (never above the exact
/// maximum, which is tracked separately), so p50/p99 are conservative to the bin width.
class LatencyHistogram {
 public:
  static constexpr std::size_t kFineBins = 1000;   ///< 1 us each, [0, 1000) us
  static constexpr std::size_t kCoarseBins = 990;  ///< 100 us each, [1000, 100000) us
  static constexpr std::size_t kBins = kFineBins + kCoarseBins + 1;

  /// Adds one value [us]; NaN is ignored, negatives count as 0. @note Real-time safe.
  void add(double us) noexcept;
  /// The q-quantile (0 < q <= 1) [us]; NaN when empty. @note Real-time safe.
  [[nodiscard]] double percentile(double q) const noexcept;
  [[nodiscard]] Percentiles summary() const noexcept;
  [[nodiscard]] std::uint64_t count() const noexcept { return count_; }
  [[nodiscard]] double max() const noexcept;

 private:
  [[nodiscard]] static double upper_edge(std::size_t bin) noexcept;
  std::array<std::uint64_t, kBins> bins_{};
  std::uint64_t count_ = 0;
  double max_ = 0.0;
};

}  // namespace flexctl::runtime
