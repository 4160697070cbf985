#pragma once

/// @file
/// Small dense strictly convex QP solver for the constrained DMC: the dual active-set method of
/// Goldfarb and Idnani (Math. Programming 27, 1983) on a Hessian factored once at setup,
/// warm-started from the previous sample's active set.
///
/// Problem (n variables, m general rows):
///
///     minimise 0.5 x' H x + g' x   subject to   lb <= x <= ub,   l <= A x <= u
///
/// H (n x n, symmetric positive definite) and A (m x n) are fixed at construction; g, lb, ub, l, u
/// change every sample. An infinite limit means no constraint on that side; lb_k == ub_k or
/// l_i == u_i is an equality. Bounds are the rows a = e_k, kept apart so that testing and adding
/// them costs O(1) and O(n) instead of O(n) and O(n^2).
///
/// Two-tier use in the controller: compute the unconstrained minimiser with `unconstrained()`,
/// apply it as-is if `satisfies()` says it meets every limit (it is then the optimum), otherwise
/// call `solve()`.

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

namespace flexctl::mpc {

/// Outcome of one QP solve. Every status is a normal outcome, not an error; what `x()` holds
/// differs (see `QpSolver::solve`).
enum class QpStatus : std::uint8_t {
  kSolved,          ///< x is the constrained minimiser (KKT conditions hold within tolerance)
  kIterationLimit,  ///< the iteration cap came first; x is NOT primal feasible
  kInfeasible,      ///< no x meets every limit (or the data are not finite); x is NOT feasible
};
inline constexpr int kQpStatusCount = 3;

/// "solved", "iteration_limit", "infeasible". @note Real-time safe.
[[nodiscard]] std::string_view to_string(QpStatus s) noexcept;

/// Which limit of a two-sided constraint holds.
enum class QpSide : std::uint8_t {
  kLower,  ///< x_k = lb_k, or a_i' x = l_i
  kUpper,  ///< x_k = ub_k, or a_i' x = u_i
};

/// One limit of the QP: a bound on a variable or a general row, and which side of it.
struct QpConstraint {
  bool is_bound = false;  ///< true: lb/ub on x[index]; false: l/u on row `index` of A
  int index = -1;         ///< variable index in [0, n) or row index in [0, m); -1 = none
  QpSide side = QpSide::kLower;
  friend bool operator==(const QpConstraint&, const QpConstraint&) = default;
};

/// Solver settings, fixed at construction.
struct QpSettings {
  /// Cap on active-set changes (one constraint added or dropped = one iteration) per solve.
  /// The warm-start check does not count. Must be >= 0.
  int max_iterations = 50;
  /// Relative feasibility tolerance [-]. With every row scaled to unit 2-norm, a limit b counts
  /// as violated when it is exceeded by more than tolerance * (1 + |b|). The same relative
  /// tolerance accepts a warm start's multipliers and checks its consistency. In (0, 1e-3].
  double tolerance = 1e-9;
  /// Linear-dependence tolerance [-]. A constraint (unit normal n_p) counts as linearly
  /// dependent on the active ones when the part of J' n_p outside their span has 2-norm
  /// <= dependence_tolerance / sqrt(lambda_min(H)) (1 / sqrt(lambda_min) bounds ||J' n_p||, so
  /// this is relative to the scale of H^-1). In (0, 1e-3].
  double dependence_tolerance = 1e-10;
  /// Try the previous solve's active set first (see `QpSolver::solve`).
  bool warm_start = true;
};

/// Summary of one solve; x, multipliers and the active set are read from the solver.
struct QpResult {
  QpStatus status = QpStatus::kSolved;
  int iterations = 0;         ///< active-set changes this solve (<= settings.max_iterations)
  bool warm_started = false;  ///< true if the previous active set was accepted as the start
  double objective = 0.0;     ///< 0.5 x' H x + g' x of x() [units of g' x]
  /// kIterationLimit, kInfeasible: the violated constraint the method was adding when it
  /// stopped; for data rejected before any step, the contradictory limit (side kLower), or
  /// index -1 for non-finite data. kSolved: index -1.
  QpConstraint blocking;
};

/// Dense dual active-set (Goldfarb-Idnani) QP solver with a constant Hessian.
///
/// Lifecycle: construct once with H and A (allocates every workspace, factors H = L L', forms
/// J = L^-T; may throw), then call `solve()` once per sample. The solver keeps the factorisation
/// J, R of the last active set, so a sample whose active set is unchanged costs no iteration.
/// `reset()` forgets it (the next solve starts cold), e.g. when the controller is re-armed.
/// Copyable (a copy allocates; assigning to a solver of the same sizes does not).
///
/// Sizes are preconditions: g, lb, ub, x have n entries, l and u have m; arguments must be
/// contiguous vectors (an Eigen expression would be evaluated into a heap temporary).
class QpSolver {
 public:
  /// @param H n x n symmetric positive definite Hessian, n >= 1 (dense; meant for n <= ~20).
  /// @param A m x n general constraint rows (m may be 0); no row may be zero.
  /// @throws std::invalid_argument with the numbers: H not square, empty, not finite, not
  /// symmetric (relative 1e-10), not numerically positive definite (lambda_min <= n eps
  /// lambda_max); A with n columns violated, not finite, or a zero row; settings out of range.
  /// Not real-time safe.
  QpSolver(const Eigen::Ref<const Eigen::MatrixXd>& H, const Eigen::Ref<const Eigen::MatrixXd>& A,
           QpSettings settings = {});

  [[nodiscard]] Eigen::Index num_variables() const noexcept { return n_; }
  [[nodiscard]] Eigen::Index num_rows() const noexcept { return m_; }
  [[nodiscard]] const QpSettings& settings() const noexcept { return settings_; }
  /// 2-norm condition number of H (lambda_max / lambda_min), for the caller's setup warning.
  [[nodiscard]] double hessian_condition() const noexcept { return lambda_max_ / lambda_min_; }
  /// H as given (symmetrised), n x n.
  [[nodiscard]] const Eigen::MatrixXd& hessian() const noexcept { return H_; }

  /// Unconstrained minimiser x = -H^-1 g (n) from the precomputed factor.
  /// @note Real-time safe: noexcept, allocation-free.
  void unconstrained(const Eigen::Ref<const Eigen::VectorXd>& g,
                     Eigen::Ref<Eigen::VectorXd> x) const noexcept;

  /// True if x (n) meets every bound (lb, ub: n) and row limit (l, u: m) within
  /// settings().tolerance, measured as `solve` does; false for a non-finite x.
  /// @note Real-time safe: noexcept, allocation-free.
  [[nodiscard]] bool satisfies(const Eigen::Ref<const Eigen::VectorXd>& x,
                               const Eigen::Ref<const Eigen::VectorXd>& lb,
                               const Eigen::Ref<const Eigen::VectorXd>& ub,
                               const Eigen::Ref<const Eigen::VectorXd>& l,
                               const Eigen::Ref<const Eigen::VectorXd>& u) const noexcept;

  /// Solves the QP for linear term g (n), bounds lb, ub (n) and row limits l, u (m).
  ///
  /// Start: with settings().warm_start, the previous solve's active set is tried first (its
  /// factorisation is kept, so this costs O(n^2) and no iteration): the minimiser on it, with
  /// those limits as equalities, is accepted when every remembered limit is still finite, its
  /// inequality multipliers are >= 0 (dual feasible, the start the dual method needs) and it
  /// reproduces its own constraints within tolerance. Otherwise the solve starts cold from
  /// x = -H^-1 g with no active constraint. Against rounding drift in the kept factors, the solve
  /// after 10^6 Givens rotations since the last cold start starts cold too (this restores
  /// J = L^-T exactly; at a few rotations per sample, once in hours). The dual method then adds the
  /// most violated limit (distance to the limit with rows at unit norm) until none is violated;
  /// every step keeps the dual iterate feasible.
  ///
  /// What x() holds:
  /// - kSolved: the constrained minimiser. Multipliers and active set are valid.
  /// - kIterationLimit: the last dual iterate. It meets the limits in active_set() with equality
  ///   but violates at least one other (`blocking`); its objective is a LOWER bound on the
  ///   constrained optimum. It is NOT primal feasible: do not apply it as a move.
  /// - kInfeasible: the last dual iterate (as above, NOT primal feasible; `blocking` is a limit
  ///   that cannot be met together with the active ones), or, when the data were rejected before
  ///   any step, -H^-1 g (l_i > u_i beyond tolerance, l_i = +inf, u_i = -inf, likewise for
  ///   lb/ub) or NaN (g not finite, or a NaN limit).
  ///
  /// Degeneracy: a limit that is linearly dependent on the active ones (duplicated or parallel
  /// rows) is handled by a pure dual step that drops an active limit; equalities are never
  /// dropped and their multipliers have either sign. Between two strict increases of the dual
  /// objective at most n drops can occur, so the method cannot cycle; the cap bounds the work.
  ///
  /// @note Real-time safe: noexcept, allocation-free (tested). Cost O(n^2 + m n) per iteration.
  [[nodiscard]] QpResult solve(const Eigen::Ref<const Eigen::VectorXd>& g,
                               const Eigen::Ref<const Eigen::VectorXd>& lb,
                               const Eigen::Ref<const Eigen::VectorXd>& ub,
                               const Eigen::Ref<const Eigen::VectorXd>& l,
                               const Eigen::Ref<const Eigen::VectorXd>& u) noexcept;

  /// Forgets the active set: the next solve starts cold. @note Real-time safe.
  void reset() noexcept;

  /// Solution (or last iterate, see `solve`) of the last solve, n. @note Real-time safe.
  [[nodiscard]] const Eigen::VectorXd& x() const noexcept { return x_; }
  /// Limits active at x() after the last solve, in the order they were added. For an equality
  /// the side is the one it was first violated from. Valid until the next solve or reset.
  /// @note Real-time safe.
  [[nodiscard]] std::span<const QpConstraint> active_set() const noexcept {
    return {active_public_.data(), static_cast<std::size_t>(q_)};
  }
  /// Multipliers of the bounds (n) and rows (m) of the last solve, valid for kSolved: with them
  /// H x + g + bound_multipliers + A' row_multipliers = 0, each multiplier >= 0 at an upper
  /// limit, <= 0 at a lower limit, 0 if inactive (either sign for an equality).
  /// @note Real-time safe.
  [[nodiscard]] const Eigen::VectorXd& bound_multipliers() const noexcept { return lambda_b_; }
  [[nodiscard]] const Eigen::VectorXd& row_multipliers() const noexcept { return lambda_r_; }

 private:
  // A constraint of the unified list: id < n is the bound on x[id], id >= n row id - n. The
  // normal of an active constraint is sign * e_id or sign * a_(id-n) / ||a||, sign = +1 for the
  // lower side (n' x >= b) and -1 for the upper side, so every active multiplier u_j >= 0.
  struct Active {
    Eigen::Index id = -1;
    double sign = 1.0;
    bool equality = false;
  };
  enum class LimitCheck : std::uint8_t { kOk, kContradictory, kNaN };

  [[nodiscard]] double normal_dot(Eigen::Index id, const Eigen::VectorXd& v) const noexcept;
  [[nodiscard]] double target(const Active& a) const noexcept;
  [[nodiscard]] LimitCheck load_limits(const Eigen::Ref<const Eigen::VectorXd>& lb,
                                       const Eigen::Ref<const Eigen::VectorXd>& ub,
                                       const Eigen::Ref<const Eigen::VectorXd>& l,
                                       const Eigen::Ref<const Eigen::VectorXd>& u,
                                       Eigen::Index& bad) noexcept;
  [[nodiscard]] bool try_warm_start(const Eigen::Ref<const Eigen::VectorXd>& g) noexcept;
  void cold_start() noexcept;
  /// d = J' n_p, z = J2 d2, r = R^-1 d1; returns ||d2||^2 = z' n_p.
  [[nodiscard]] double compute_step(const Active& p) noexcept;
  void add_constraint(const Active& p, double u_p) noexcept;
  void drop_constraint(Eigen::Index k) noexcept;
  void rotate_columns(Eigen::Index a, Eigen::Index b, double c, double s) noexcept;
  [[nodiscard]] QpConstraint to_public(const Active& a) const noexcept;
  void publish(const Eigen::Ref<const Eigen::VectorXd>& g, QpResult& result) noexcept;

  Eigen::Index n_ = 0;
  Eigen::Index m_ = 0;
  QpSettings settings_;
  Eigen::MatrixXd H_;     // n x n
  Eigen::MatrixXd J0_;    // n x n: L^-T (upper triangular)
  Eigen::MatrixXd Hinv_;  // n x n: J0 J0' = H^-1, for the unconstrained minimiser
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> A_;  // m x n, unit rows
  Eigen::VectorXd row_inv_norm_;                                              // m: 1 / ||a_i||
  double lambda_min_ = 0.0;
  double lambda_max_ = 0.0;
  double h_norm_inf_ = 0.0;
  double dependence_threshold_ = 0.0;

  // Per-solve workspace, sized at construction.
  Eigen::MatrixXd J_;           // n x n: L^-T Q; the first q_ columns belong to the active normals
  Eigen::MatrixXd R_;           // n x n: upper-triangular q_ x q_ block, J1' N = R
  std::vector<Active> active_;  // n slots, q_ used
  std::vector<QpConstraint> active_public_;                // n slots, q_ used
  Eigen::Array<std::int8_t, Eigen::Dynamic, 1> state_;     // n + m: 0, or sign of active side
  Eigen::Array<std::int8_t, Eigen::Dynamic, 1> equality_;  // n + m: 1 if lo == hi
  Eigen::VectorXd lo_, hi_;                                // n + m: limits in unit-row scale
  Eigen::VectorXd lo_tol_, hi_tol_;                        // n + m: limits widened by the tolerance
  Eigen::VectorXd u_;                       // n: multipliers of the active constraints
  Eigen::VectorXd x_, x0_, d_, z_, r_, w_;  // n
  Eigen::VectorXd lambda_b_, lambda_r_;     // n, m
  Eigen::Index q_ = 0;                      // number of active constraints
  std::int64_t rotations_ = 0;              // Givens rotations on J_ since the last cold start
};

}  // namespace flexctl::mpc
