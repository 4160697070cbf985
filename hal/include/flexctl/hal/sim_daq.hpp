#pragma once

/// @file
/// The simulated rig: the beam plant wrapped in a model of the DAQ card and amplifiers.

#include <Eigen/Core>
#include <memory>
#include <span>
#include <vector>

#include "flexctl/hal/beam_model.hpp"
#include "flexctl/hal/daq.hpp"
#include "flexctl/hal/sim_plant.hpp"

namespace flexctl::hal {

/// Sim backend of the Daq. Stepped time: every `read()` after the first advances the plant by one
/// controller period under the outputs last written (held, ZOH), on the sub-step grid, then
/// samples the sensors through the ADC model. Never reads a clock except for `slow_read` faults
/// when `set_real_time(true)`.
///
/// Model details:
/// - Codes follow Comedi: to_phys = min + raw (max - min) / maxdata, from_phys =
///   floor((v - min) / (max - min) maxdata + 0.5) clamped to [0, maxdata]; an input code at 0 or
///   maxdata sets its `*_saturated` flag; an output command outside the DAC range is clamped and
///   the write reports kSaturated. 0 V is not a code on a bipolar range (it becomes +LSB/2).
/// - `daq.ideal` passes values through (no codes, ranges or rails); noise, if configured, and
///   faults still apply.
/// - Gaussian sensor noise (std::mt19937_64 seeded by `sim.seed`, Box-Muller) is added to the
///   sensor voltage before the ADC; both channels draw every read.
/// - Time is the number of advanced periods times the period. A fault is active on every read
///   and write from `sim.fault.at_s` on: kStuck freezes the channel at its value read at onset,
///   kRail reads maxdata, kNan reads NaN, kReadError fails the read (time still advances),
///   kWriteError fails writes (the previous outputs stay applied, make_safe() included),
///   kSlowRead returns kTimeout, or sleeps `slow_read_ms` and answers when real-time.
/// - The plant is a SimPlant (exact ZOH, or RK4 with gear nonlinearities); the motor
///   disturbance is added at the motor inside it.
/// Construction options of SimDaq beyond the configuration.
struct SimDaqOptions {
  /// Advance each period in one lifted step (SimPlant::step_period) instead of sub-step by
  /// sub-step: the same plant up to round-off, at about a quarter of the work. Off only to
  /// compare with sub-stepping bit for bit (tests).
  bool lift_periods = true;
};

class SimDaq final : public Daq {
 public:
  /// @throws std::invalid_argument on a period that is not a whole number of sub-steps, bad
  /// ranges or bad noise settings.
  SimDaq(const BeamModel& model, const AmplifiersParams& amplifiers, const DaqParams& daq,
         const SimParams& sim, double period_s, const SimDaqOptions& options = {});
  ~SimDaq() override;

  /// Truth at each sub-step of the last advanced period, oldest first (the state at the end of
  /// each sub-step, with the inputs held over it); the last one is the current sample. After the
  /// first read it holds the initial instant only; empty before. @note Real-time safe.
  [[nodiscard]] std::span<const PlantTruth> substeps() const noexcept;
  /// Truth at the current sample instant. @note Real-time safe.
  [[nodiscard]] PlantTruth truth() const noexcept;
  /// Time of the current sample [s]. @note Real-time safe.
  [[nodiscard]] double time_s() const noexcept;
  /// Slow-read faults really sleep (real-time runs) instead of reporting a timeout.
  void set_real_time(bool real_time) noexcept;
  /// The plant this DAQ drives (truth, state). @note Real-time safe.
  [[nodiscard]] const SimPlant& plant() const noexcept;
  /// Plant sub-steps per controller period.
  [[nodiscard]] int substeps_per_period() const noexcept;

 protected:
  IoStatus do_read(DaqInputs& in) noexcept override;
  IoStatus do_write(double motor_daq_v, double pzt_daq_v, double& motor_applied_daq_v,
                    double& pzt_applied_daq_v) noexcept override;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace flexctl::hal
