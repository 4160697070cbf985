#pragma once

/// @file
/// The constrained move problem of one DMC controller (README, "Constraints"; issue 5): hard
/// amplitude and rate limits on its MVs, soft limits on its CVs with an exact L1 penalty, solved
/// two-tier: the unconstrained move when the whole planned sequence meets every limit, else a
/// warm-started dual active-set QP (qp.hpp) on the Hessian factored once at setup.

#include <Eigen/Core>
#include <limits>
#include <vector>

#include "flexctl/mpc/dmc_model.hpp"
#include "flexctl/mpc/dmc_status.hpp"
#include "flexctl/mpc/qp.hpp"

namespace flexctl::mpc {

/// Hard limits on one MV of a controller, at the actuator [V]. An infinite value is no limit.
struct MvLimits {
  double min_v = -std::numeric_limits<double>::infinity();  ///< lowest output u [V]
  double max_v = std::numeric_limits<double>::infinity();   ///< highest output u [V]
  double rate_v = std::numeric_limits<double>::infinity();  ///< |du| per sample [V], > 0
};

/// Soft limits on one CV of a controller over its prediction horizon, in the CV's units
/// (V_theta, vibration signal [V]). An infinite side is no limit (and costs no QP row).
struct CvLimits {
  double min = -std::numeric_limits<double>::infinity();  ///< lower soft limit
  double max = std::numeric_limits<double>::infinity();   ///< upper soft limit
};

/// Everything the constrained problem of one controller needs besides its DmcModel.
struct DmcLimits {
  std::vector<MvLimits> mvs;  ///< one per MV of the model, in the model's order
  std::vector<CvLimits> cvs;  ///< one per CV of the model, in the model's order
  /// rho: cost, in units of the DMC cost J = ||e - A du||_Q^2 + ||du||_R^2, of one unit of the
  /// largest violation of one soft limit side over the horizon. The penalty is exact (the soft
  /// limits hold whenever they can) while rho exceeds that side's multiplier sum, > 0.
  double soft_penalty = 1e4;
  int max_iterations = 50;  ///< active-set iteration cap per solve (QpSettings), >= 0
};

/// The constrained move problem of one DMC controller, built once on its model.
///
/// Variables x = [du; s]: du the model's cols() moves (MV by MV, nu_j each), s one slack per
/// finite soft-limit side (CV by CV, upper before lower). The QP is J / 2 over the moves plus
/// the penalty:
///
///     minimise 0.5 du' H du - (A' Q e)' du + sum_c (rho / 2) s_c + (eps / 2) s_c^2
///     subject to  |du_jk| <= rate_j,                     (bounds)
///                 min_j <= u_prev_j + sum_{l<=k} du_jl <= max_j,  k = 1..nu_j
///                 f_ik + (A du)_ik - s_c <= max_i,  f_ik + (A du)_ik + s_c' >= min_i,
///                 k = 1..P_i,  s >= 0,
///
/// with H = A' Q A + R the model's Hessian, e = s_pdt - f the error and f the free response of
/// the controller (DmcController::error / free_response). The amplitude limit of each MV's first
/// move is folded into that move's bound (O(1) in the dual method instead of a row). eps is
/// lambda_min(H): the slack curvature keeps the QP Hessian positive definite without worsening
/// its condition number, and it cannot make the penalty inexact (at s = 0 the slope is rho).
///
/// Per sample (`solve`), in tiers that each return the same optimum when they apply:
/// 1. du_plan = K e, the whole unconstrained sequence (K = H^-1 A' Q); if it meets every hard and
///    soft limit exactly it is the QP optimum (s = 0 is then optimal too, the objective being
///    separable): its first moves are returned with kUnconstrained.
/// 2. If it breaks a hard limit: the QP over the moves alone with the hard limits (no slack, no
///    soft row). Its optimum, if it meets the soft limits, is the whole problem's (kConstrained).
/// 3. Otherwise the QP above with the slacks and soft rows (kConstrained).
/// Both QPs are warm-started from their own previous active set and capped at max_iterations
/// each. A cold start of tier 3 is the expensive case: it must first bring every slack up from
/// its unconstrained -rho / (2 eps) and then walks the active set along the horizon's nearly
/// parallel soft rows (tens of iterations when a soft limit starts to bind).
///
/// Fallback (kIterationLimit): a truncated QP iterate is not feasible and is never applied; the
/// first moves are the unconstrained ones clipped into the box that the rate and amplitude
/// limits leave for them. That box is never empty while u_prev lies within [min_v, max_v] (0 is
/// in it), so the fallback always meets the hard limits; it ignores the soft limits and the
/// later moves.
///
/// Lifecycle: construct (allocates, throws), `reset()` on arming, `solve()` per sample.
class ConstrainedDmc {
 public:
  /// @throws std::invalid_argument when the limits do not match the model (counts), a rate is
  /// not > 0, min_v > max_v or a soft min > max, soft_penalty is not > 0 or max_iterations < 0,
  /// with the numbers in the message; from QpSolver on a bad Hessian. Not real-time safe.
  ConstrainedDmc(const DmcModel& model, DmcLimits limits);

  ConstrainedDmc(const ConstrainedDmc&) = delete;
  ConstrainedDmc& operator=(const ConstrainedDmc&) = delete;

  /// First moves du (n_mv) for the error e (rows()), free response f (rows()) and the outputs
  /// held since the last sample u_prev (n_mv) [V]. Precondition: e and f finite (the scheme
  /// checks the measurements), u_prev within [min_v, max_v] of each MV (it is what the
  /// actuator applied). Returns kUnconstrained, kConstrained or kIterationLimit (see the class).
  /// @note Real-time safe: noexcept, allocation-free (tested).
  [[nodiscard]] DmcStatus solve(const Eigen::Ref<const Eigen::VectorXd>& e,
                                const Eigen::Ref<const Eigen::VectorXd>& f,
                                const Eigen::Ref<const Eigen::VectorXd>& u_prev,
                                Eigen::Ref<Eigen::VectorXd> du) noexcept;

  /// Forgets both QPs' active sets (the next solves start cold). @note Real-time safe.
  void reset() noexcept {
    hard_qp_.reset();
    qp_.reset();
  }

  /// Active-set iterations of the last `solve`, both QP tiers together (0 when the unconstrained
  /// move was taken); each tier's solve is capped at max_iterations.
  [[nodiscard]] int iterations() const noexcept { return iterations_; }
  /// The planned move sequence of the last `solve`, cols(): the QP solution (kConstrained),
  /// else the unconstrained K e (kUnconstrained, and the fallback's source on kIterationLimit).
  /// @note Real-time safe.
  [[nodiscard]] const Eigen::VectorXd& planned_moves() const noexcept { return plan_; }
  /// Slacks of the last QP solution (one per finite soft-limit side); zero after an
  /// unconstrained sample. @note Real-time safe.
  [[nodiscard]] const Eigen::VectorXd& slacks() const noexcept { return slack_; }
  /// Number of slack variables (finite soft-limit sides).
  [[nodiscard]] Eigen::Index num_slacks() const noexcept { return slack_.size(); }
  /// eps, the curvature of every slack in the QP (lambda_min of the model's Hessian).
  [[nodiscard]] double slack_curvature() const noexcept { return eps_; }
  [[nodiscard]] const DmcLimits& limits() const noexcept { return limits_; }
  [[nodiscard]] const DmcModel& model() const noexcept { return *model_; }
  [[nodiscard]] const QpSolver& qp() const noexcept { return qp_; }

 private:
  /// One finite soft-limit side: CV i, upper (sign +1) or lower (-1), its slack column.
  struct SoftSide {
    int cv = 0;
    double sign = 1.0;
    Eigen::Index slack = 0;
    Eigen::Index first_row = 0;  // its first row in the QP's row list
  };

  [[nodiscard]] bool meets_hard_limits(
      const Eigen::VectorXd& plan, const Eigen::Ref<const Eigen::VectorXd>& u_prev) const noexcept;
  /// Fills y_ = f + A plan and checks every soft side.
  [[nodiscard]] bool meets_soft_limits(const Eigen::VectorXd& plan,
                                       const Eigen::Ref<const Eigen::VectorXd>& f) noexcept;
  /// The documented fallback: the unconstrained first moves clipped into their hard box.
  DmcStatus fallback(Eigen::Ref<Eigen::VectorXd> du) noexcept;
  /// Box for the first move of MV j: rate and amplitude [lo, hi]; see the class on emptiness.
  void first_move_box(int j, double u_prev, double& lo, double& hi) const noexcept;

  const DmcModel* model_;
  DmcLimits limits_;
  std::vector<SoftSide> sides_;
  std::vector<Eigen::Index> amplitude_row_;  // n_mv: first amplitude row of MV j (moves 2..nu)
  std::vector<double> row_norm_max_;         // n_cv: max over CV i's rows of A of ||A_k||_1
  double eps_ = 0.0;
  QpSolver hard_qp_;               // moves only, amplitude rows only (tier 2)
  QpSolver qp_;                    // moves and slacks, amplitude and soft rows (tier 3)
  Eigen::Index n_amplitude_rows_;  // the first rows of both QPs
  Eigen::MatrixXd AtQ_;            // cols() x rows(): A' Q, for the QP's linear term
  // Per-sample workspace, sized at construction.
  Eigen::VectorXd unconstrained_;  // cols(): K e
  Eigen::VectorXd plan_;           // cols(): the sequence the first moves came from
  Eigen::VectorXd y_;              // rows(): f + A du_plan
  Eigen::VectorXd g_, lb_, ub_;    // n = cols() + slacks
  Eigen::VectorXd l_, u_;          // QP rows
  Eigen::VectorXd slack_;          // slacks of the last QP solution
  int iterations_ = 0;
};

}  // namespace flexctl::mpc
