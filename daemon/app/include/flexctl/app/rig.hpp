#pragma once

/// @file
/// The rig a command drives: the configured DAQ backend and, on the simulated rig, the probe of
/// the plant's truth; and the loop options every run on it starts from. The one place that
/// knows whether the DAQ is the simulator. Not real-time safe (setup).

#include <memory>
#include <string>

#include "flexctl/config/config.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "flexctl/hal/daq.hpp"
#include "flexctl/hal/sim_daq.hpp"
#include "flexctl/runtime/loop.hpp"
#include "flexctl/runtime/truth_probe.hpp"

namespace flexctl::app {

/// The simulated rig's truth: the plant's hub angle and elastic tip deflection at the sample the
/// SimDaq last read. The SimDaq must outlive it.
class SimTruthProbe final : public runtime::TruthProbe {
 public:
  explicit SimTruthProbe(const hal::SimDaq& daq) noexcept : daq_(&daq) {}
  /// @note Real-time safe.
  [[nodiscard]] runtime::TruthSample sample() const noexcept override;

 private:
  const hal::SimDaq* daq_;
};

/// A DAQ and what is known beyond its sensors.
struct Rig {
  std::unique_ptr<hal::Daq> daq;
  /// The plant's truth (hub angle, tip deflection) on the simulated rig; null on hardware.
  /// Reads `daq`, so it must not outlive it.
  std::unique_ptr<runtime::TruthProbe> truth;
};

/// The configured DAQ backend (`daq.backend`: sim or comedi; never chosen silently). The sim
/// backend needs the plant; `real_time` makes its slow-read faults really sleep.
/// @throws std::invalid_argument for an unknown or unavailable backend or a device that does not
/// fit the configuration (the message names the path).
[[nodiscard]] Rig open_rig(const config::Config& cfg, const hal::BeamModel& plant, bool real_time);

/// The loop options of a run on `rig` in `mode`: the sensor context of `cfg`, the rig's truth
/// probe, and the telemetry header (`title`, then the preset, the rig and the setpoint when
/// `with_setpoint`). The caller adds the run length, signals and hooks.
[[nodiscard]] runtime::RunOptions run_options(const config::Config& cfg, const Rig& rig,
                                              runtime::LoopMode mode, std::string title,
                                              bool with_setpoint);

}  // namespace flexctl::app
