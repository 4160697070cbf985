#pragma once

/// @file
/// An optional source of the plant's true state beside what the sensors measure: the simulated
/// rig's plant, or on hardware a reference instrument. Handed to the cycle at setup; the cycle
/// records what it says and never asks what is behind it.

#include <limits>

namespace flexctl::runtime {

/// The plant's true state at one sample; NaN where the probe does not know.
struct TruthSample {
  double theta_deg = std::numeric_limits<double>::quiet_NaN();  ///< hub angle theta [deg]
  double tip_mm = std::numeric_limits<double>::quiet_NaN();  ///< elastic tip deflection w(L) [mm]
};

/// Reads the plant's true state; the cycle calls it once per sample, after the DAQ read.
class TruthProbe {
 public:
  virtual ~TruthProbe() = default;
  /// The state at the sample just read. @note Real-time safe: noexcept, allocation-free.
  [[nodiscard]] virtual TruthSample sample() const noexcept = 0;
};

}  // namespace flexctl::runtime
