#pragma once

/// @file
/// Estimation of step-response models from a played StepTestPlan (off the real-time path).
///
/// Per MV block of the plan and per CV (numbers from the lab-rig simulation, 0.5 mV noise):
/// 1. Noise per CV: standard deviation of every rest segment after removing its least-squares
///    line; the median over the segments (robust to one disturbed rest).
/// 2. Repeats that settled: a repeat is used when both CVs are quiet (detrended standard
///    deviation <= kQuietRatio times the noise plus the ADC step) over its rest segment and
///    over its last rest_s. Unsettled repeats are left out (averaging them is what made the
///    notes' error 0.072 instead of 0.018); if none settled there is no model.
/// 3. Baseline removal (each repeat's pre-step mean, of the CVs and of the applied MV, whose
///    0 V is a DAC code a fraction of a millivolt off) and averaging of the used repeats, each
///    scaled by 1 / A. Level and drift left in the average (the angle creeps under that 0 V
///    code) are fitted jointly with the response below, as a constant and a trend: a drift line
///    fixed beforehand from the rest windows would also take away any net displacement the
///    angle really made (with the DAC's asymmetric +-A codes over a PRBS: slope 3.5 % off and
///    theta/PZT falsely integrating at 6 sigma; fitted jointly: 0.1 % and no detection).
/// 4. Integrating detection: the integrating form (step 6) with an almost unregularised FIR
///    part; the slope s must exceed kSlopeSigmas (5) standard errors (propagated from the fit
///    residual through the bordered solve) and ramp by at least kSlopeRampFraction of the
///    response over the model length. Unregularised because a ridge on h lets response leak
///    into the unpenalised s, a bias its standard error does not know about.
/// 5. FIR length nf: kFirSettlingFactor (3) times the settling time, between kMinFirSeconds and
///    model_length. The settling time is how long the averaged response takes, after the
///    block's last input change, to stay within 5 % of its largest deviation (or 5 noise
///    levels); for a self-regulating pair at least the 95 % settling of a preliminary, almost
///    unregularised fit over the whole model length (a PRBS record's last transient is only the
///    response to its last bit). An integrating pair keeps the data's: its FIR must stay well
///    inside the hold, or it could mimic the plateau that identifies the slope. Beyond nf the
///    model follows the DMC's own tail rule (a_nf held, or extended with slope s), so nf only has
///    to cover the transient: 3 x the 95 % settling leaves an envelope of e^-9 (the data's
///    settling after a pulse is shorter than the step response's, hence 3). A 30 s FIR on the
///    rig's 3 s transients fits 2700 noise coefficients that a uniform ridge has to shrink, and
///    that ridge also shrinks the sharp first coefficients: over 8 seeds the short FIR gave
///    vibration/motor 0.8-1.1 % and vibration/PZT 1.0-1.5 % of max |a|, the full-length one
///    1.4-1.6 % and 1.5-2.5 % (the latter at a_1).
/// 6. Least-squares FIR of nf coefficients on the averaged record (fir.hpp: Toeplitz normal
///    equations, Levinson, ridge weight by GCV) with level and drift unpenalised.
///    Self-regulating: y = g * u, a = cumsum(g). Integrating: y - s x = h * u, x the integrated
///    input and s held at its step-4 value, so the velocity (increment) response is g = s + h
///    with h decaying, and a = cumsum(g): the notes' "fit the increments, then integrate"
///    (their 0.004 vs 0.43 against an FIR on the angle itself, which cannot represent an
///    integrator), fitted against the measured angle rather than its differences. With white
///    sensor noise, differencing doubles the noise and throws away the settled displacement
///    that pins the slope: a GCV ridge fit of the differences gave a slope 73 % too small,
///    this form 0.1 %.
/// 7. 95 % settling time and suggested prediction horizon, fit quality (normalised residual
///    against the averaged response, residual against the noise) and significance.
/// 8. Coefficient noise (PlantStepModels::coefficient_sigma): the estimator of steps 4-6 is
///    linear in the record, so its error from white noise with the fit's residual variance is
///    what it makes of such noise alone. 32 seeded noise records on the block's own input go
///    through the same FIR length, ridge weights and slope refit; the root mean square of
///    their step coefficients at each lag is that lag's sigma. It grows with the lag (a_k sums
///    k pulse coefficients, and an integrating pair's slope error adds k times its own), and it
///    is what the stability verdict weighs a realisation's misfit against.
///
/// With a PRBS plan each block is one record (no repeats to average); the rest is the same.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <span>
#include <stdexcept>
#include <vector>

#include "flexctl/identification/fir.hpp"
#include "flexctl/identification/plan.hpp"
#include "flexctl/mpc/step_model.hpp"

namespace flexctl::identification {

/// Controlled variable, in the row order of mpc::PlantStepModels.
enum class Cv : std::uint8_t {
  kTheta = 0,      ///< V_theta
  kVibration = 1,  ///< vibration sensor signal
};

/// Samples recorded while a plan plays: per sample i the CVs read at i and the outputs applied
/// at i (after the DAQ's clamping and quantisation), which act from sample i + 1 on.
///
/// Storage is allocated at construction; `push()` only writes into it, so the loop can record.
class Recording {
 public:
  Recording() = default;
  /// Room for `capacity` samples. @throws std::invalid_argument if capacity < 0.
  /// @note Not real-time safe (allocates).
  explicit Recording(std::int64_t capacity);

  /// Appends one sample [V]; returns false (storing nothing) when full.
  /// @note Real-time safe: noexcept, allocation-free.
  bool push(double v_theta_v, double v_vib_v, double v_m_v, double v_p_v) noexcept;
  /// Forgets the samples, keeps the storage. @note Real-time safe.
  void clear() noexcept { size_ = 0; }

  [[nodiscard]] std::int64_t size() const noexcept { return size_; }
  [[nodiscard]] std::int64_t capacity() const noexcept {
    return static_cast<std::int64_t>(theta_.size());
  }
  /// Measured V_theta [V], size().
  [[nodiscard]] std::span<const double> theta_v() const noexcept { return view(theta_); }
  /// Measured vibration signal [V], size().
  [[nodiscard]] std::span<const double> vibration_v() const noexcept { return view(vib_); }
  /// Applied v_m at the actuator [V], size().
  [[nodiscard]] std::span<const double> motor_v() const noexcept { return view(vm_); }
  /// Applied v_p at the actuator [V], size().
  [[nodiscard]] std::span<const double> pzt_v() const noexcept { return view(vp_); }
  /// CV column by index (theta_v or vibration_v).
  [[nodiscard]] std::span<const double> cv(Cv cv) const noexcept {
    return cv == Cv::kTheta ? theta_v() : vibration_v();
  }
  /// MV column by index (motor_v or pzt_v).
  [[nodiscard]] std::span<const double> mv(Mv mv) const noexcept {
    return mv == Mv::kMotor ? motor_v() : pzt_v();
  }

 private:
  [[nodiscard]] std::span<const double> view(const std::vector<double>& v) const noexcept {
    return {v.data(), static_cast<std::size_t>(size_)};
  }
  std::vector<double> theta_, vib_, vm_, vp_;
  std::int64_t size_ = 0;
};

/// Whether a pair is treated as integrating.
enum class IntegratingRule : std::uint8_t {
  kAuto,  ///< decided by the slope test (step 4 above)
  kYes,   ///< integrating form and constant-slope tail regardless of the test
  kNo,    ///< self-regulating form regardless of the test
};

/// Settings of the estimation.
struct EstimateOptions {
  int model_length = 3000;  ///< Nm, coefficients per pair [samples]; <= the plan's hold
  FirOptions fir;           ///< ridge rule (GCV by default)
  /// Per pair [cv][mv]; kAuto everywhere by default.
  std::array<std::array<IntegratingRule, 2>, 2> integrating{};
  /// ADC step of each CV [V] (range / 2^bits), 0 if unknown. Added to the quiet threshold: a
  /// quantised signal that drifts by a few codes toggles between them even without noise.
  std::array<double, 2> adc_step_v{};
};

/// Detrended standard deviation <= kQuietRatio * noise counts as settled. The standard
/// deviation of n = 500 Gaussian samples scatters by 1 / sqrt(2 n) = 3 %, so 1.5 leaves a wide
/// margin for quiet windows while ringing of a few noise levels fails.
inline constexpr double kQuietRatio = 1.5;
/// An integrating slope must exceed this many standard errors (5 sigma: one false detection in
/// about 3.5 million self-regulating pairs).
inline constexpr double kSlopeSigmas = 5.0;
/// ... and ramp by at least this fraction of max |a| over the model length.
inline constexpr double kSlopeRampFraction = 0.05;
/// A pair is significant when its fitted response exceeds the noise by this ratio (see
/// PairReport::snr).
inline constexpr double kSignificanceRatio = 3.0;
/// Settling band: within 5 % of the largest deviation from the final value (95 % settling).
inline constexpr double kSettlingBand = 0.05;
/// FIR length = kFirSettlingFactor times the settling time (step 5 above)...
inline constexpr double kFirSettlingFactor = 3.0;
/// ... and at least this long [s] (or model_length if shorter).
inline constexpr double kMinFirSeconds = 1.0;

/// What the estimation found for one (CV, MV) pair.
struct PairReport {
  bool integrating = false;
  /// Final slope a_Nm - a_{Nm-1} of an integrating pair [CV V per MV V per sample]; 0 otherwise.
  double slope = 0.0;
  /// Slope s of the integrating form fitted to every pair (the detection test) and its
  /// standard error [CV V per MV V per sample].
  double tested_slope = 0.0;
  double tested_slope_standard_error = 0.0;
  /// Final value a_Nm of a self-regulating pair (the static gain) [V / V]; 0 if integrating.
  double gain = 0.0;
  double max_abs_coefficient = 0.0;  ///< max_k |a_k| [V / V]
  /// Samples until the response stays within the 95 % band of its final value; for an
  /// integrating pair, of its asymptotic ramp (a_k - s k towards the lag offset).
  int settling_samples = 0;
  double settling_time_s = 0.0;  ///< settling_samples * Ts [s]
  /// Suggested prediction horizon [samples]: the settling samples (the paper's rule); for an
  /// integrating pair those of its lag, after which the response is the ramp the DMC extends.
  int suggested_horizon = 0;
  /// True if the response settled before the last 10 % of the FIR part.
  bool settled = false;
  /// |ybar - yhat| / |ybar| over the averaged record (ybar the level response) [-].
  double normalised_residual = 0.0;
  /// Residual standard deviation sqrt(rss / (N - dof)) over the noise expected on the averaged
  /// record, sigma / (A sqrt(repeats)) from the rest segments: about 1 when the model explains
  /// all but the noise [-].
  double residual_to_noise = 0.0;
  /// sqrt(h^T R h) / (sigma_res sqrt(dof)): the fitted response's size against what pure noise
  /// would give the same fit (about 1 for a pair below the noise); for an integrating pair
  /// |s| / SE(s) [-].
  double snr = 0.0;
  bool significant = false;           ///< snr >= kSignificanceRatio
  double lambda_relative = 0.0;       ///< ridge weight used / r(0) [-]
  double effective_parameters = 0.0;  ///< tr(H) of the fit
  /// Settling that set the FIR length [samples]: the averaged data's after the block's last
  /// input change or, if larger, a preliminary full-length fit's (step 5).
  int fir_settling_samples = 0;
  int fir_length = 0;  ///< nf, fitted coefficients (the rest follow the tail rule)
};

/// What the estimation used for one MV block.
struct BlockReport {
  int repeats_total = 0;
  int repeats_used = 0;             ///< repeats that settled (averaged)
  double amplitude_v = 0.0;         ///< plan amplitude A [V]
  double max_applied_v = 0.0;       ///< max |applied MV| over the block [V] (clamping shows here)
  std::int64_t record_samples = 0;  ///< samples of the averaged record
};

/// Everything the estimation reports besides the models.
struct IdentificationReport {
  std::array<std::array<PairReport, 2>, 2> pair;  ///< [cv][mv]
  std::array<BlockReport, 2> block;               ///< [mv]
  std::array<double, 2> noise_v{};                ///< per CV [V]
  int model_length = 0;                           ///< Nm [samples]
  double ts_s = 0.0;                              ///< [s]
  std::int64_t samples = 0;                       ///< samples recorded (the test length)
};

/// Models and report.
struct Identification {
  mpc::PlantStepModels models;
  IdentificationReport report;
};

/// The estimation could not produce a model from this recording (too short, not settled,
/// non-finite data...). The message says what and the numbers.
class EstimationError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Estimates the four step-response models from a recording of the whole plan.
/// @throws EstimationError if the recording is shorter than the plan, holds non-finite values,
/// no repeat of a block settled, the hold is shorter than the model, or the options are bad.
/// @note Not real-time safe (allocates; about 50 Levinson passes of O(nf^2) per pair, well under
/// a second for the rig at nf ~ 1000, a few seconds at nf = 3000).
[[nodiscard]] Identification estimate(const StepTestPlan& plan, const Recording& recording,
                                      const EstimateOptions& options = {});

}  // namespace flexctl::identification
