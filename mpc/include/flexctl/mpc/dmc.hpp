#pragma once

/// @file
/// The per-run state of dynamic matrix control (Hassan et al. 2007, section 3): correction,
/// PDT, first move and commit of the applied move, on a shared immutable DmcModel.

#include <Eigen/Core>
#include <vector>

#include "flexctl/mpc/dmc_model.hpp"
#include "flexctl/mpc/dmc_status.hpp"
#include "flexctl/mpc/observer.hpp"
#include "flexctl/mpc/profile.hpp"

namespace flexctl::mpc {

class ConstrainedDmc;

/// Per-run state of a DMC controller: the predicted-output profiles of its CVs, the PDT and
/// error workspace. Sized from the model at construction; every
/// per-sample method is noexcept and allocation-free.
///
/// Per sample: `correct(y)` (Eqs. 30-31), `compute(y_sp, du)` (Eqs. 32, 36), then
/// `commit(du_applied)` with the moves the actuators really received, which adds their step
/// responses to the profiles and shifts them one sample (Eq. 29 kept in recursive form).
class DmcController {
 public:
  /// `correction` selects Eqs. 30-31 (kBias) or bias plus a ramp on integrating CVs (kSlope);
  /// kObserver needs an observer and is built by the scheme.
  /// @throws std::invalid_argument for kObserver here.
  explicit DmcController(const DmcModel& model, Correction correction = Correction::kBias);

  /// Observer correction on some CVs: `observed_cvs[i]` is the observer output of CV i, or -1
  /// for a CV with the bias of Eqs. 30-31 alone. Every CV keeps the bias, which carries the
  /// present deviation; for an observed CV the observer, fed the deviation from the pure effect
  /// of the committed moves, adds its predicted change over the horizon (the ramp a constant
  /// v_m disturbance makes on the integrating angle). The observer becomes this controller's
  /// per-run state and must outlive it.
  /// @throws std::invalid_argument unless observed_cvs has n_cv entries mapping every observer
  /// output to exactly one CV, and the observer's horizon covers those CVs' prediction horizons.
  DmcController(const DmcModel& model, DisturbanceObserver& observer,
                std::vector<int> observed_cvs);

  [[nodiscard]] const DmcModel& model() const noexcept { return *model_; }

  /// Solves this controller's moves under the limits of `constrained` (built on the same model)
  /// instead of the paper's unconstrained gain. The solver becomes this controller's per-run state
  /// and must outlive it. Setup only. @throws std::invalid_argument if it is for another model.
  void constrain(ConstrainedDmc& constrained);

  /// One control step, the protocol a scheme runs for each of its controllers: the correction
  /// from the measurement y (n_cv), then the first moves du (n_mv) toward the setpoints y_sp
  /// (n_cv), by the gain K1 (kUnconstrained) or, when constrained, by the constrained solve from
  /// the outputs held so far u_prev (n_mv) [V]. The moves are not committed: `commit` them with
  /// what the actuators really got. @note Real-time safe: noexcept, allocation-free (tested).
  [[nodiscard]] DmcStatus update(const Eigen::Ref<const Eigen::VectorXd>& y,
                                 const Eigen::Ref<const Eigen::VectorXd>& y_sp,
                                 const Eigen::Ref<const Eigen::VectorXd>& u_prev,
                                 Eigen::Ref<Eigen::VectorXd> du) noexcept;

  /// Active-set iterations the last `update` spent (0 when unconstrained).
  /// @note Real-time safe.
  [[nodiscard]] int last_iterations() const noexcept { return iterations_; }

  /// Bumpless arm: every profile sample equals the measured output y (n_cv), no past moves; a
  /// constrained solve starts cold. @note Real-time safe.
  void reset(const Eigen::Ref<const Eigen::VectorXd>& y) noexcept;

  /// Disturbance correction: d_i = y_i - yhat_i(t|t-1) added to CV i's whole profile; with
  /// kSlope, integrating CVs also extrapolate the filtered d as a ramp over the horizon (an input
  /// disturbance on an integrating channel is a ramp at the output). With the observer,
  /// r = y - yhat(t|t-1) is its measurement and d_i its filtered estimate of the present
  /// deviation. @note Real-time safe.
  void correct(const Eigen::Ref<const Eigen::VectorXd>& y) noexcept;

  /// Unconstrained first moves du (n_mv) toward the setpoints y_sp (n_cv) from the corrected
  /// profile, measured y (n_cv) for the PDT: `compute_error(y, y_sp)`, then du = K1 e.
  /// @note Real-time safe.
  void compute(const Eigen::Ref<const Eigen::VectorXd>& y,
               const Eigen::Ref<const Eigen::VectorXd>& y_sp,
               Eigen::Ref<Eigen::VectorXd> du) noexcept;

  /// Free response f (rows(): CV by CV, k = 1..P) from the corrected profile and the error
  /// e = s - f against the PDT s (Eq. 32) from y (n_cv) toward y_sp (n_cv); read them with
  /// `free_response()` and `error()`. The constrained solve starts here instead of `compute`.
  /// @note Real-time safe.
  void compute_error(const Eigen::Ref<const Eigen::VectorXd>& y,
                     const Eigen::Ref<const Eigen::VectorXd>& y_sp) noexcept;

  /// Commits the applied moves du (n_mv) and advances the profiles one sample.
  /// @note Real-time safe.
  void commit(const Eigen::Ref<const Eigen::VectorXd>& du) noexcept;

  /// Predicted output of CV i, k samples ahead (0 <= k <= min(max P + 1, Nm): the profiles'
  /// exact read window), from past moves and bias corrections (without the observer's change).
  /// @note Real-time safe.
  [[nodiscard]] double predicted(int i, Eigen::Index k) const noexcept {
    return profiles_.at(i, k);
  }

  /// Error vector s - f of the last `compute` (rows()), for the constrained solve.
  [[nodiscard]] const Eigen::VectorXd& error() const noexcept { return e_; }

  /// Free response f of the last `compute` (rows()): the outputs predicted k = 1..P samples
  /// ahead with no further move, in the CVs' units; the soft output limits act on f + A du.
  [[nodiscard]] const Eigen::VectorXd& free_response() const noexcept { return f_; }

  /// Last correction d per CV (n_cv).
  [[nodiscard]] const Eigen::VectorXd& last_correction() const noexcept { return d_; }

  /// The observer of the kObserver correction, else nullptr.
  [[nodiscard]] const DisturbanceObserver* observer() const noexcept { return observer_; }

 private:
  const DmcModel* model_;
  ConstrainedDmc* constrained_ = nullptr;  // null: the paper's unconstrained gain
  int iterations_ = 0;
  PredictedProfiles profiles_;
  Correction correction_;
  DisturbanceObserver* observer_ = nullptr;
  std::vector<int> observed_;  // n_cv: observer output of each CV, -1 = bias (empty: none)
  Eigen::VectorXd r_;          // observer n_cv: y - move-only profile of the observed CVs
  Eigen::VectorXd bias_sum_;   // n_cv: sum of the biases folded into each observed profile
  // pdt_value() with alpha^k and 1 + x precomputed; the expressions keep its evaluation order.
  [[nodiscard]] double pdt(const CvSpec& cv, Eigen::Index row, double y,
                           double y_sp) const noexcept {
    if (cv.pdt_alpha <= 0.0) return y_sp;
    const double ak = pdt_ak_(row);
    switch (cv.pdt_shape) {
      case PdtShape::kFirstOrder:
        return ak * y + (1.0 - ak) * y_sp;
      case PdtShape::kCriticallyDamped:
        return y_sp + (y - y_sp) * pdt_growth_(row) * ak;
    }
    return y_sp;
  }
  [[nodiscard]] int observed(int i) const noexcept {
    return observed_.empty() ? -1 : observed_[static_cast<std::size_t>(i)];
  }
  Eigen::VectorXd d_;     // n_cv
  Eigen::VectorXd ramp_;  // n_cv: filtered d per sample of integrating CVs (kSlope), else 0
  std::vector<bool> integrating_;  // n_cv: any of the CV's models integrates
  Eigen::VectorXd e_;              // rows(): s - f
  Eigen::VectorXd f_;              // rows(): free response f
  // rows(): alpha^k and (1 + k Ts / tau) of the PDT at each row's lead k, so that the per-sample
  // error needs no pow() or log() (same operands, so the same bits as pdt_value).
  Eigen::VectorXd pdt_ak_;
  Eigen::VectorXd pdt_growth_;
};

}  // namespace flexctl::mpc
