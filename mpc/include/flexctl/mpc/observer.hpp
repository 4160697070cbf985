#pragma once

/// @file
/// Offset-free correction for DMC on the integrating motor angle: a steady-state Kalman filter
/// on a realisation of a controller's own step models, augmented with a constant input
/// disturbance w on one MV (v_m). It replaces the paper's constant output bias, which turns a
/// constant input disturbance on an integrating channel into a steady angle error.
///
/// What it estimates. The FIR profile predicts y from the committed moves (p0(t), without any
/// correction). The deviation r(t) = y(t) - p0(t) is modelled as the output of
///   z(t+1) = A z(t) + B_m w(t) + B v_u(t),   w(t+1) = w(t) + v_w(t),   r(t) = C z(t) + v_y(t),
/// with (A, B, C) the realisation and B_m its column of the disturbance MV: the known moves are
/// already in the profile, so only the disturbance (and unmodelled input noise v_u) drive z.
/// The future deviation, to be added to the profile k samples ahead, is
///   C (A^k z + Gamma_k B_m w),   Gamma_k = sum_{j<k} A^j,
/// a ramp on the integrating CV for a constant w.
///
/// Lifecycle: construct at setup (solves the DARE, may throw) -> `reset()` on arming -> per
/// sample `update(r)`, `correction(i, k)` for the horizon, `advance()` after the move.

#include <Eigen/Core>
#include <vector>

#include "flexctl/mpc/realization.hpp"

namespace flexctl::mpc {

/// Sensor noise assumed when none is given: the lab rig's 0.5 mV rms on both inputs [V].
inline constexpr double kDefaultSensorNoiseV = 5e-4;
/// Quantisation step of a 16-bit ADC over +-10 V [V].
inline constexpr double kDefaultAdcLsbV = 20.0 / 65536.0;

/// Measurement noise std dev [V] of a sensor with white noise `sensor_noise_v` read through an
/// ADC of step `lsb_v` (uniform quantisation error, variance lsb^2 / 12).
[[nodiscard]] double measurement_noise_v(double sensor_noise_v, double lsb_v) noexcept;

/// Tuning of the observer. Noise levels are standard deviations per sample; only their ratios
/// matter for the gain. On the beam at Ts = 10 ms with the default sensor noise the defaults
/// give a disturbance estimate that reaches 63 % of a step in w in about 0.75 s (estimator
/// poles 0.980 +- 0.023i) with a noise-driven spread of about 1.5 % of a 0.5 V disturbance.
struct ObserverParams {
  /// Controller MV (index into the realisation's inputs) where the disturbance enters; -1 = no
  /// disturbance state (then the filter only tracks the transient deviation).
  int disturbance_mv = 0;
  /// Throw when the disturbance is not observable instead of dropping it (with a zero DC gain
  /// into every CV a constant input disturbance is invisible in steady state).
  bool require_disturbance = false;
  /// Random-walk increment of w per sample [V at the MV]; sets how fast w is tracked.
  double disturbance_noise_v = 2e-3;
  /// Unmodelled input noise on every MV driving z (Q_z = sigma^2 B B^T) [V at the MV]; lets the
  /// filter correct the transient deviation too. 0 = z driven by w only.
  double input_noise_v = 1e-2;
  /// Sensor noise per CV [V]; empty = kDefaultSensorNoiseV on every CV.
  std::vector<double> sensor_noise_v;
  /// ADC step [V]; adds lsb^2 / 12 to every measurement variance. 0 for an ideal DAQ.
  double adc_lsb_v = kDefaultAdcLsbV;
  /// Doubling iterations allowed for the DARE (each doubles the horizon it has converged over).
  int max_iterations = 64;
  /// Relative change of the covariance at which the doubling has converged.
  double tolerance = 1e-13;
};

/// Steady-state Kalman filter of the deviation between the plant and the FIR prediction, with
/// an optional constant input-disturbance state. Gains are computed once at construction by the
/// structured doubling algorithm on the filter DARE; the per-sample methods are noexcept and
/// allocation-free (workspace sized at construction).
class DisturbanceObserver {
 public:
  /// @param model realisation of the controller's own step models (n states, n_cv x n_mv)
  /// @param horizon largest k asked of `correction` (the longest prediction horizon) [samples]
  /// @throws std::invalid_argument on bad parameters, an unobservable disturbance with
  /// `require_disturbance`, a DARE that does not converge, or an estimator A - L C that is not
  /// stable, with the numbers in the message. Not real-time safe.
  DisturbanceObserver(const Realization& model, int horizon, const ObserverParams& params = {});

  /// z = 0, w = 0 (the profile was just re-initialised from the measurement). @note Real-time
  /// safe.
  void reset() noexcept;

  /// Measurement update with r = y - p0 (n_cv) [V]. Returns false and leaves the estimate
  /// untouched if r is not finite. @note Real-time safe.
  [[nodiscard]] bool update(const Eigen::Ref<const Eigen::VectorXd>& r) noexcept;

  /// Estimated future deviation of CV i, k samples ahead (0 <= k <= horizon()):
  /// C_i (A^k z + Gamma_k B_m w) [V], from the estimate of the last `update` (or 0 after
  /// `reset`): all of them are computed there in one product, so reading the horizon costs no
  /// more than a look-up. NaN for an index out of range. @note Real-time safe.
  [[nodiscard]] double correction(int i, int k) const noexcept;

  /// The corrections of CV i for k = 0..horizon(), contiguous: `corrections(i)[k]` equals
  /// `correction(i, k)` for a valid index (no range check: 0 <= i < n_cv()). For the per-sample
  /// loop over a horizon. @note Real-time safe.
  [[nodiscard]] const double* corrections(int i) const noexcept {
    return pred_.data() + static_cast<Eigen::Index>(i) * (horizon_ + 1);
  }

  /// Time update after the move: z <- A z + B_m w, w <- w. @note Real-time safe.
  void advance() noexcept;

  [[nodiscard]] int n_cv() const noexcept { return static_cast<int>(C_.rows()); }
  [[nodiscard]] int horizon() const noexcept { return horizon_; }
  /// Whether the filter carries the disturbance state (false if it was dropped or not asked).
  [[nodiscard]] bool has_disturbance() const noexcept { return has_w_; }
  /// Current estimate of w [V at the MV]; 0 without a disturbance state. @note Real-time safe.
  [[nodiscard]] double disturbance() const noexcept { return has_w_ ? x_(n_z_) : 0.0; }
  /// Current estimate of z (n). @note Real-time safe.
  [[nodiscard]] Eigen::Ref<const Eigen::VectorXd> deviation_state() const noexcept {
    return x_.head(n_z_);
  }
  /// Last innovation r - C z(t|t-1) (n_cv) [V]. @note Real-time safe.
  [[nodiscard]] const Eigen::VectorXd& innovation() const noexcept { return innovation_; }
  /// Filter gain M, (n + has_disturbance) x n_cv: x(t|t) = x(t|t-1) + M innovation.
  [[nodiscard]] const Eigen::MatrixXd& gain() const noexcept { return M_; }
  /// Steady-state prior covariance P of the augmented state (solution of the DARE).
  [[nodiscard]] const Eigen::MatrixXd& covariance() const noexcept { return P_; }
  /// Augmented state matrix [[A, B_m], [0, 1]] (or A without the disturbance).
  [[nodiscard]] const Eigen::MatrixXd& augmented_a() const noexcept { return Aa_; }
  /// Augmented output matrix [C, 0] (or C).
  [[nodiscard]] const Eigen::MatrixXd& augmented_c() const noexcept { return Ca_; }
  /// The map from the filtered estimate to the corrections, n_cv (horizon + 1) x n_a: row
  /// i (horizon + 1) + k = [C_i A^k, C_i Gamma_k B_m], so correction(i, k) is that row times
  /// x(t|t).
  [[nodiscard]] const Eigen::MatrixXd& prediction_matrix() const noexcept { return F_; }
  /// Spectral radius of the estimator error dynamics A - L C, L = A M (< 1 - 1e-9, checked at
  /// setup).
  [[nodiscard]] double estimator_spectral_radius() const noexcept { return estimator_radius_; }
  /// Doubling iterations the DARE took.
  [[nodiscard]] int dare_iterations() const noexcept { return dare_iterations_; }

 private:
  int horizon_;
  Eigen::Index n_z_ = 0;
  bool has_w_ = false;
  Eigen::MatrixXd C_;        // n_cv x n, realisation output
  Eigen::MatrixXd Aa_, Ca_;  // augmented model
  Eigen::MatrixXd P_, M_;    // DARE solution, filter gain
  Eigen::MatrixXd
      F_;  // n_cv (horizon + 1) x n_a: row i (horizon + 1) + k = [C_i A^k, C_i Gamma_k B_m]
  Eigen::VectorXd x_;     // augmented estimate [z; w]
  Eigen::VectorXd pred_;  // F_ x_ at the last update: correction(i, k) per row
  Eigen::VectorXd next_;  // workspace for advance()
  Eigen::VectorXd innovation_;
  double estimator_radius_ = 0.0;
  int dare_iterations_ = 0;
};

}  // namespace flexctl::mpc
