#pragma once

/// @file
/// Open-loop step-test plans for identification (README, "Identification"): a table of actuator
/// voltages per sample, built once at setup, and a player the real-time loop steps through it.
///
/// Layout: one block per MV, motor first, then PZT; the other MV is at 0 V throughout a block.
/// - Motor block (the angle integrates, so the input is a pulse and the arm steps to a new rest
///   angle): per repeat `rest | step (+A for pulse_s) | hold (0 V) | return (-A for pulse_s) |
///   hold (0 V)`. The return pulse brings the arm back, so the excursion stays at one pulse.
/// - PZT block: per repeat `rest | step (+A, held for hold_s) | return (0 V, held for hold_s)`.
/// - With `prbs`, each block is `rest | PRBS excitation | hold (0 V)` instead: for the motor,
///   pulses of alternating sign, each pair of one random width in [pulse_s / 2, pulse_s] (so the
///   angle returns after every pair) with random gaps of 1..16 bit times; for the PZT a random
///   binary signal +-A with bit time `prbs_bit_s`. Both are seeded and reproducible, bounded by A.
/// Every block ends with hold_s at 0 V, so a block (or repeat) can be fitted as a record that
/// starts and ends at rest (see estimate.hpp).

#include <cstdint>
#include <limits>
#include <span>
#include <string_view>
#include <vector>

namespace flexctl::identification {

/// Manipulated variable, in the column order of mpc::PlantStepModels.
enum class Mv : std::uint8_t {
  kMotor = 0,  ///< v_m
  kPzt = 1,    ///< v_p
};

/// What one segment of the plan does (levels of the MV being tested; the other MV is at 0 V).
enum class SegmentKind : std::uint8_t {
  kRest,    ///< 0 V before a repeat: baseline and noise window
  kStep,    ///< motor: +A pulse of pulse_s; PZT: +A held for hold_s
  kHold,    ///< motor: 0 V for hold_s after a pulse (the arm rests at its new angle)
  kReturn,  ///< motor: -A pulse of pulse_s; PZT: back to 0 V, held for hold_s
  kPrbs,    ///< PRBS excitation (levels vary within the segment, |v| <= A)
};

/// Human-readable name of a SegmentKind ("rest", "step", ...). @note Real-time safe.
[[nodiscard]] std::string_view to_string(SegmentKind kind) noexcept;
/// "motor" or "pzt". @note Real-time safe.
[[nodiscard]] std::string_view to_string(Mv mv) noexcept;

/// Settings of a plan (the lead maps `config::IdentificationParams` onto this struct, so that
/// identification does not depend on the configuration module).
struct PlanParams {
  double motor_amplitude_v = 2.0;  ///< A of the v_m pulses, at the actuator [V], > 0
  double pzt_amplitude_v = 100.0;  ///< A of the v_p steps, at the actuator [V], > 0
  double motor_pulse_s = 0.5;      ///< width of each v_m pulse [s], >= one sample
  double hold_s = 30.0;            ///< observation after each step, pulse or PRBS block [s]
  double rest_s = 5.0;             ///< quiet time before each repeat [s], >= 10 samples
  int repeats = 3;                 ///< repeats per MV (each one step and one return), 1..1000
  double travel_limit_rad = 1.0471975511965976;  ///< |theta| beyond this aborts [rad] (60 deg)
  bool prbs = false;                             ///< PRBS excitation instead of steps and pulses
  double prbs_bit_s = 0.05;                      ///< PRBS bit time [s], >= one sample
  std::uint64_t prbs_seed = 1;                   ///< PRBS generator seed
  /// Largest |v_m| the motor amplifier delivers [V]; a larger amplitude is refused at setup.
  double motor_limit_v = std::numeric_limits<double>::infinity();
  /// Largest |v_p| the PZT amplifier delivers [V]; a larger amplitude is refused at setup.
  double pzt_limit_v = std::numeric_limits<double>::infinity();
};

/// One constant-purpose stretch of the plan, samples [begin, end).
struct PlanSegment {
  Mv mv = Mv::kMotor;  ///< MV under test in this segment
  SegmentKind kind = SegmentKind::kRest;
  int repeat = 0;          ///< 0-based repeat index (PRBS blocks: 0)
  std::int64_t begin = 0;  ///< first sample
  std::int64_t end = 0;    ///< one past the last sample
  double level_v = 0.0;    ///< level of the MV under test [V]; kPrbs: the bound A
};

/// Outputs of one sample in actuator volts.
struct PlanOutputs {
  double v_m_v = 0.0;  ///< motor voltage [V]
  double v_p_v = 0.0;  ///< PZT voltage [V]
};

/// The precomputed plan: (v_m, v_p) for every sample plus segment marks. Immutable after
/// construction; shared read-only by the player (loop) and the estimator.
class StepTestPlan {
 public:
  /// Builds the table for sample period `period_s` [s]. Durations are rounded to whole samples.
  /// @throws std::invalid_argument naming the offending setting and its value.
  /// @note Not real-time safe (allocates).
  StepTestPlan(const PlanParams& params, double period_s);

  [[nodiscard]] const PlanParams& params() const noexcept { return params_; }
  /// Sample period Ts [s].
  [[nodiscard]] double period_s() const noexcept { return period_s_; }
  /// Samples in the plan.
  [[nodiscard]] std::int64_t length() const noexcept {
    return static_cast<std::int64_t>(v_m_.size());
  }
  /// Length of the plan [s].
  [[nodiscard]] double duration_s() const noexcept {
    return static_cast<double>(length()) * period_s_;
  }
  /// Outputs of sample i; 0 V outside [0, length()). @note Real-time safe.
  [[nodiscard]] PlanOutputs at(std::int64_t i) const noexcept;
  /// v_m per sample [V], length().
  [[nodiscard]] std::span<const double> motor_v() const noexcept { return v_m_; }
  /// v_p per sample [V], length().
  [[nodiscard]] std::span<const double> pzt_v() const noexcept { return v_p_; }
  /// Segments in time order; they tile [0, length()).
  [[nodiscard]] std::span<const PlanSegment> segments() const noexcept { return segments_; }
  /// Samples of one pulse, hold and rest as built (after rounding).
  [[nodiscard]] std::int64_t pulse_samples() const noexcept { return pulse_; }
  [[nodiscard]] std::int64_t hold_samples() const noexcept { return hold_; }
  [[nodiscard]] std::int64_t rest_samples() const noexcept { return rest_; }

 private:
  void add(Mv mv, SegmentKind kind, int repeat, std::int64_t n, double level);
  void add_prbs_motor(int repeat_budget);
  void add_prbs_pzt(int repeat_budget);

  PlanParams params_;
  double period_s_ = 0.0;
  std::int64_t pulse_ = 0;
  std::int64_t hold_ = 0;
  std::int64_t rest_ = 0;
  std::int64_t bit_ = 0;
  std::vector<double> v_m_;
  std::vector<double> v_p_;
  std::vector<PlanSegment> segments_;
};

/// State of a PlanPlayer.
enum class PlayerStatus : std::uint8_t {
  kRunning,  ///< outputs come from the table
  kDone,     ///< the table is exhausted; outputs are 0 V
  kAbort,    ///< aborted (travel limit, non-finite angle or abort()); outputs are 0 V for good
};

/// Why a player aborted.
enum class AbortReason : std::uint8_t {
  kNone,
  kTravelLimit,     ///< |theta| exceeded the plan's travel limit
  kNonFiniteAngle,  ///< the measured angle was NaN or infinite
  kRequested,       ///< abort() was called (operator stop, supervisor fault)
};

[[nodiscard]] std::string_view to_string(PlayerStatus status) noexcept;
[[nodiscard]] std::string_view to_string(AbortReason reason) noexcept;

/// Plays a StepTestPlan one sample at a time: a table look-up guarded by the travel limit.
///
/// Lifecycle: constructed at kRunning on sample 0; each `step()` returns the outputs of the
/// current sample and advances; after the last sample it reports kDone with 0 V. An abort
/// (travel limit, non-finite angle, `abort()`) is final until `reset()`: every later `step()`
/// returns kAbort and 0 V. The plan must outlive the player.
class PlanPlayer {
 public:
  explicit PlanPlayer(const StepTestPlan& plan) noexcept : plan_(&plan) {}

  /// One sample. `theta_rad` is the measured joint angle of this sample [rad]; |theta| above
  /// the travel limit or a non-finite angle aborts before any output is taken from the table.
  /// Writes the outputs to apply now into `out` (0 V unless kRunning).
  /// @note Real-time safe: noexcept, allocation-free, O(1).
  [[nodiscard]] PlayerStatus step(double theta_rad, PlanOutputs& out) noexcept;

  /// Stops the plan for good: every later step() gives kAbort and 0 V. Idempotent; does not
  /// overwrite an earlier reason. @note Real-time safe.
  void abort() noexcept;

  /// Back to sample 0 and kRunning. @note Real-time safe.
  void reset() noexcept;

  [[nodiscard]] PlayerStatus status() const noexcept { return status_; }
  [[nodiscard]] AbortReason abort_reason() const noexcept { return reason_; }
  /// Index of the next sample to play (= samples played so far). @note Real-time safe.
  [[nodiscard]] std::int64_t sample() const noexcept { return next_; }
  /// Angle that triggered a travel-limit or non-finite abort [rad] (0 otherwise).
  [[nodiscard]] double abort_theta_rad() const noexcept { return abort_theta_; }

 private:
  const StepTestPlan* plan_;
  std::int64_t next_ = 0;
  PlayerStatus status_ = PlayerStatus::kRunning;
  AbortReason reason_ = AbortReason::kNone;
  double abort_theta_ = 0.0;
};

}  // namespace flexctl::identification
