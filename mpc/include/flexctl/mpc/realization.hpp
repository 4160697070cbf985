#pragma once

/// @file
/// Low-order discrete state-space realisation of a set of step-response models by the
/// eigensystem realisation algorithm (ERA, Ho-Kalman / Juang-Pappa): an observer or a
/// closed-loop analysis gets an n-state model instead of ~3000 step coefficients per pair.

#include <Eigen/Core>
#include <future>
#include <list>
#include <mutex>
#include <string>
#include <vector>

#include "flexctl/mpc/dmc_model.hpp"
#include "flexctl/mpc/step_model.hpp"

namespace flexctl::mpc {

/// Settings of the ERA. The defaults suit exact (noise-free) step models of this rig; identified
/// models need a threshold above their noise floor (about the relative noise of the pulse
/// response, e.g. 1e-3).
struct RealizationOptions {
  /// Keep the Hankel singular values sigma_i >= relative_threshold * sigma_1 (after scaling every
  /// CV and MV to a unit peak pulse response). On the exact beam models the weakest physical
  /// mode of a pair sits above 1e-6 sigma_1, while rounding artefacts (the ZOH puts the rigid
  /// pole at 1 - 3e-14, which looks like a slow mode over the Hankel window) stay below 1e-9.
  double relative_threshold = 1e-8;
  /// Order cap of the ERA part (the exact integrator states come on top) [states].
  int max_order = 40;
  /// Block columns of the Hankel matrix, the time window it spans; 0 = automatic,
  /// min(kDefaultHankelBlocks, (Nm - 1) / 2). The pulse responses up to rows + blocks + 1 are
  /// used.
  int hankel_blocks = 0;
  /// Block rows of the Hankel matrix; 0 = automatic, the fewest that can hold max_order states
  /// but at least kDefaultHankelBlockRows, and never more than the block columns. Any rows x
  /// columns above the system order realise exact data exactly; the SVD costs
  /// O(rows^2 x columns), so a short side keeps the long window affordable.
  int hankel_block_rows = 0;
  /// Rank threshold of the matrix of final slopes, relative to its largest singular value.
  double slope_threshold = 1e-9;
  /// Refit B, then C, by linear least squares on all Nm step coefficients once A is known.
  /// ERA alone fits only the Markov parameters inside the Hankel window.
  bool refine = true;
};

/// Default Hankel window: 150 block columns = 1.5 s at Ts = 10 ms, several periods of the
/// slowest beam mode.
inline constexpr int kDefaultHankelBlocks = 150;
/// Default Hankel depth: 50 block rows. On the beam models a 50 x 150 Hankel gives the same order
/// and a fit as good as the 150 x 150 one (both ~1e-10 of the peak), at a tenth of the SVD time.
inline constexpr int kDefaultHankelBlockRows = 50;

/// `RealizationOptions::relative_threshold` for identified models: their pulse responses carry
/// noise of about 1e-3 of their peak (averaged step tests), which ERA must not realise.
inline constexpr double kIdentifiedRelativeThreshold = 1e-3;

/// Fit of a realisation against the step coefficients it was built from, k = 1..Nm.
struct RealizationFit {
  Eigen::MatrixXd max_abs_error;       ///< n_cv x n_mv: max_k |a_k(realised) - a_k| [CV / MV]
  Eigen::MatrixXd max_relative_error;  ///< n_cv x n_mv: max_abs_error / max_k |a_k| (0 if a = 0)
  double worst_relative_error = 0.0;   ///< max of max_relative_error
};

/// x(t+1) = A x(t) + B u(t), y(t) = C x(t) (no feedthrough: a_0 = 0), sampled at ts_s.
///
/// States: first the ERA part (balanced coordinates of the finite Hankel matrix), then
/// `integrator_states` exact integrators whose block of A is the identity, so the realisation has
/// an exact pole at 1 for every independent final slope of the integrating pairs.
struct Realization {
  Eigen::MatrixXd A;          ///< n x n
  Eigen::MatrixXd B;          ///< n x n_mv [per MV unit]
  Eigen::MatrixXd C;          ///< n_cv x n [CV units]
  double ts_s = 0.0;          ///< sample time [s]
  int integrator_states = 0;  ///< the last integrator_states states are exact integrators
  Eigen::VectorXd hankel_singular_values;  ///< all singular values of the ERA Hankel, descending
  RealizationFit fit;                      ///< against the coefficients it was built from

  [[nodiscard]] Eigen::Index order() const noexcept { return A.rows(); }
  [[nodiscard]] Eigen::Index n_cv() const noexcept { return C.rows(); }
  [[nodiscard]] Eigen::Index n_mv() const noexcept { return B.cols(); }
  /// Order of the ERA part (order() - integrator_states).
  [[nodiscard]] Eigen::Index era_order() const noexcept { return order() - integrator_states; }
};

/// Realises step models by ERA. models[i][j] is the step response of CV i to MV j; all share
/// one Nm (>= 5). Pulse responses h_k = a_k - a_{k-1} (a_0 = 0). Integrating pairs
/// (`StepModel::integrating()`) tend to the constant final slope s_ij = a_Nm - a_{Nm-1}: ERA
/// realises h_k - s (which ends at 0), and the slope matrix S = U Sigma V^T (rank r by
/// `slope_threshold`) is added exactly as r integrators: A = I_r, B = Sigma V^T, C = U. The step
/// response of the result therefore continues beyond Nm with the slope of the DMC tail rule.
/// Like that rule, this needs the transient to have died out by Nm; if it has not, the leftover
/// offset in h_k - s shows up as an extra slow ERA state (and in the fit report).
///
/// Order: the number of Hankel singular values above `relative_threshold * sigma_1`, capped at
/// `max_order` and at the Hankel size.
///
/// @throws std::invalid_argument on an empty or ragged model set, differing lengths, Nm < 5 or
/// bad options. Not real-time safe.
[[nodiscard]] Realization realize(const std::vector<std::vector<StepModel>>& models, double ts_s,
                                  const RealizationOptions& options = {});

/// Realises the step models of a DMC controller: `model.cv(i).models[j]`.
[[nodiscard]] Realization realize(const DmcModel& model, double ts_s,
                                  const RealizationOptions& options = {});

/// Memo of `realize` for setups that realise the same step models more than once: every
/// motor-driving controller of NC, MC, PC and MP realises the same theta <- v_m model, and one
/// ERA costs a Hankel SVD (50 x 150 blocks of CV x MV). A hit returns a copy of the stored
/// result, bit for bit what `realize` would return again (the inputs compare equal exactly).
/// Lifecycle: one per setup pass (e.g. one `flexctl simulate`). Thread-safe: a caller that asks
/// for models another thread is realising waits for that result; different models are realised
/// concurrently. Not real-time safe.
class RealizationCache {
 public:
  /// `realize(models, ts_s, options)`, computed on the first call with equal arguments.
  /// @throws what `realize` throws (to every caller of those arguments).
  [[nodiscard]] Realization get(const std::vector<std::vector<StepModel>>& models, double ts_s,
                                const RealizationOptions& options = {});
  /// Calls that ran the ERA (the others were hits).
  [[nodiscard]] int computed() const;

 private:
  struct Entry {
    std::vector<std::vector<StepModel>> models;
    double ts_s = 0.0;
    RealizationOptions options;
    std::shared_future<Realization> result;
  };
  mutable std::mutex mutex_;
  std::list<Entry> entries_;  // a list: entries stay put while others are added
};

/// Settings of realize_within_noise.
struct NoiseRealizationOptions {
  /// Time the Hankel matrix spans [s]: several periods of the slowest beam mode (the first,
  /// near 2 Hz), whatever the sample time, so that each mode stands out of the noise by its
  /// energy over that window.
  double hankel_window_s = 1.5;
  /// Largest ERA order tried (the exact integrators come on top) [states].
  int max_order = 40;
  /// A realisation fits within the noise when, for every pair, the mean of ((realised a_k -
  /// a_k) / sigma_k)^2 is at most this, over all Nm coefficients and over the Hankel window.
  /// A realisation of the true plant scores about 1 (its misfit is the noise); the coefficient
  /// noise is correlated over lags (a_k sums k pulse coefficients), so one noise record's mean
  /// scatters like a chi-square of few degrees of freedom, and 9 (3 sigma in root mean square)
  /// leaves it room while a missing mode of the size of the noise fails.
  double max_mean_square = 9.0;
  /// sigma below this fraction of a pair's peak |a_k| counts as this: below it the ERA's own
  /// rounding, not the identification, limits how well a realisation can fit.
  double sigma_floor_relative = 1e-6;
};

/// A realisation whose order is chosen against the models' noise, and whether it fits them
/// within that noise.
struct NoiseRealization {
  bool fits = false;        ///< a stable realisation within the noise was found
  Realization realization;  ///< the fitting one; otherwise the last one tried
  /// Hankel singular values above the noise floor: the order the search starts from.
  Eigen::Index floor_order = 0;
  /// Noise floor of the Hankel singular values, relative to sigma_1 [-].
  double noise_floor = 0.0;
  /// n_cv x n_mv: mean squared misfit in noise standard deviations over all Nm coefficients,
  /// and over the Hankel window, of `realization`.
  Eigen::MatrixXd misfit, early_misfit;
  std::string why;  ///< what no order passed, when !fits
};

/// Realises step models with their per-coefficient noise `sigma` (same shape, Nm values per
/// pair) by the ERA of `realize`, with the order chosen against the noise:
/// - the noise floor of the Hankel singular values is the expected spectral norm of the noise
///   in the same (scaled) Hankel matrix, sigma_h sqrt(L ln L) for pulse noise of rms sigma_h
///   over an L-row-plus-column Hankel (Meckes 2007), sigma_h from sigma (a pulse coefficient is
///   the difference of two step coefficients);
/// - from the number of singular values above it, the order grows until the realisation's
///   ERA part is stable (|z| < 1; the integrators are exact) and its step responses fit every
///   pair within the noise (NoiseRealizationOptions::max_mean_square);
/// - if no order up to the cap passes, `fits` is false and `why` names the test that failed at
///   the best order tried.
/// @throws std::invalid_argument as `realize`, or on sigma of the wrong shape or negative.
/// Not real-time safe.
[[nodiscard]] NoiseRealization realize_within_noise(
    const std::vector<std::vector<StepModel>>& models,
    const std::vector<std::vector<Eigen::VectorXd>>& sigma, double ts_s,
    const NoiseRealizationOptions& options = {});

/// Unit-step response of CV i to MV j of a realisation from rest, k = 1..n: n entries.
/// @throws std::invalid_argument on an index out of range or n < 0.
[[nodiscard]] Eigen::VectorXd step_response(const Realization& r, int cv, int mv, Eigen::Index n);

/// Step model of pair (cv, mv) from the realisation's own step response over n samples.
[[nodiscard]] StepModel to_step_model(const Realization& r, int cv, int mv, Eigen::Index n,
                                      bool integrating);

}  // namespace flexctl::mpc
