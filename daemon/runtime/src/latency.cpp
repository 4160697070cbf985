#include "flexctl/runtime/latency.hpp"

#include <algorithm>
#include <cmath>

namespace flexctl::runtime {

void LatencyHistogram::add(double us) noexcept {
  if (std::isnan(us)) return;
  if (us < 0.0) us = 0.0;
  std::size_t bin;
  if (us < static_cast<double>(kFineBins)) {
    bin = static_cast<std::size_t>(us);
  } else if (us < static_cast<double>(kFineBins) + 100.0 * static_cast<double>(kCoarseBins)) {
    bin = kFineBins + static_cast<std::size_t>((us - static_cast<double>(kFineBins)) / 100.0);
  } else {
    bin = kBins - 1;
  }
  ++bins_[bin];
  ++count_;
  if (us > max_) max_ = us;
}

double LatencyHistogram::upper_edge(std::size_t bin) noexcept {
  if (bin < kFineBins) return static_cast<double>(bin + 1);
  if (bin < kFineBins + kCoarseBins) {
    return static_cast<double>(kFineBins) + 100.0 * static_cast<double>(bin - kFineBins + 1);
  }
  return std::numeric_limits<double>::infinity();
}

double LatencyHistogram::percentile(double q) const noexcept {
  if (count_ == 0) return std::numeric_limits<double>::quiet_NaN();
  const double rank_d = std::ceil(q * static_cast<double>(count_));
  const std::uint64_t rank = rank_d < 1.0 ? 1 : static_cast<std::uint64_t>(rank_d);
  std::uint64_t seen = 0;
  for (std::size_t b = 0; b < kBins; ++b) {
    seen += bins_[b];
    if (seen >= rank) return std::min(upper_edge(b), max_);
  }
  return max_;
}

double LatencyHistogram::max() const noexcept {
  return count_ == 0 ? std::numeric_limits<double>::quiet_NaN() : max_;
}

Percentiles LatencyHistogram::summary() const noexcept {
  return {.p50 = percentile(0.50), .p99 = percentile(0.99), .max = max()};
}

}  // namespace flexctl::runtime
