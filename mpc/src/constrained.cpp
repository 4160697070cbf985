#include "flexctl/mpc/constrained.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <utility>

#include "flexctl/mpc/text.hpp"

namespace flexctl::mpc {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

using text::num;

std::size_t at(int i) { return static_cast<std::size_t>(i); }

/// A limit with the held output taken off: the same side of the limit for the cumulative move.
double minus(double limit, double u_prev) noexcept {
  return std::isfinite(limit) ? limit - u_prev : limit;
}

bool has_amplitude_limit(const MvLimits& m) {
  return std::isfinite(m.min_v) || std::isfinite(m.max_v);
}

/// Validates the limits against the model; returns them for the member initialiser.
DmcLimits checked(const DmcModel& model, DmcLimits limits) {
  if (limits.mvs.size() != at(model.n_mv()) || limits.cvs.size() != at(model.n_cv())) {
    throw std::invalid_argument("constrained DMC: limits for " + std::to_string(limits.mvs.size()) +
                                " MVs and " + std::to_string(limits.cvs.size()) +
                                " CVs, but the model has " + std::to_string(model.n_mv()) +
                                " MVs and " + std::to_string(model.n_cv()) + " CVs");
  }
  for (std::size_t j = 0; j < limits.mvs.size(); ++j) {
    const MvLimits& m = limits.mvs[j];
    const std::string name = "constrained DMC: MV " + std::to_string(j);
    if (!(m.rate_v > 0.0)) {
      throw std::invalid_argument(name + ": rate limit " + num(m.rate_v) + " V must be > 0");
    }
    if (!(m.min_v <= m.max_v) || m.min_v == kInf || m.max_v == -kInf) {
      throw std::invalid_argument(name + ": output range [" + num(m.min_v) + ", " + num(m.max_v) +
                                  "] V is empty");
    }
  }
  for (std::size_t i = 0; i < limits.cvs.size(); ++i) {
    const CvLimits& c = limits.cvs[i];
    if (!(c.min <= c.max) || c.min == kInf || c.max == -kInf) {
      throw std::invalid_argument("constrained DMC: CV " + std::to_string(i) + ": soft limits [" +
                                  num(c.min) + ", " + num(c.max) + "] are empty");
    }
  }
  if (!(limits.soft_penalty > 0.0) || !std::isfinite(limits.soft_penalty)) {
    throw std::invalid_argument("constrained DMC: soft penalty " + num(limits.soft_penalty) +
                                " must be finite and > 0");
  }
  if (limits.max_iterations < 0) {
    throw std::invalid_argument("constrained DMC: max_iterations " +
                                std::to_string(limits.max_iterations) + " must be >= 0");
  }
  return limits;
}

Eigen::Index count_slacks(const DmcLimits& limits) {
  Eigen::Index n = 0;
  for (const CvLimits& c : limits.cvs) {
    n += (std::isfinite(c.max) ? 1 : 0) + (std::isfinite(c.min) ? 1 : 0);
  }
  return n;
}

/// Blockdiag(H, eps I): the moves' Hessian and the slacks' curvature.
Eigen::MatrixXd qp_hessian(const DmcModel& model, Eigen::Index slacks, double eps) {
  const Eigen::Index nc = model.cols();
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(nc + slacks, nc + slacks);
  H.topLeftCorner(nc, nc) = model.hessian();
  H.diagonal().tail(slacks).setConstant(eps);
  return H;
}

/// The QP's rows: cumulative moves 2..nu of every MV with an amplitude limit, then (with_soft)
/// for every finite soft side the CV's P rows of A with the side's slack (-1 upper, +1 lower).
Eigen::MatrixXd qp_rows(const DmcModel& model, const DmcLimits& limits, bool with_soft) {
  const Eigen::Index nc = model.cols();
  const Eigen::Index ns = with_soft ? count_slacks(limits) : 0;
  std::vector<Eigen::VectorXd> rows;
  for (int j = 0; j < model.n_mv(); ++j) {
    if (!has_amplitude_limit(limits.mvs[at(j)])) continue;
    for (int k = 2; k <= model.mv(j).move_horizon; ++k) {
      Eigen::VectorXd r = Eigen::VectorXd::Zero(nc + ns);
      r.segment(model.col_offset(j), k).setOnes();
      rows.push_back(std::move(r));
    }
  }
  Eigen::Index slack = nc;
  for (int i = 0; with_soft && i < model.n_cv(); ++i) {
    const CvLimits& c = limits.cvs[at(i)];
    for (const double sign : {1.0, -1.0}) {
      if (!std::isfinite(sign > 0.0 ? c.max : c.min)) continue;
      for (int k = 0; k < model.cv(i).prediction_horizon; ++k) {
        Eigen::VectorXd r = Eigen::VectorXd::Zero(nc + ns);
        r.head(nc) = model.A().row(model.row_offset(i) + k).transpose();
        r(slack) = -sign;
        rows.push_back(std::move(r));
      }
      ++slack;
    }
  }
  Eigen::MatrixXd A(static_cast<Eigen::Index>(rows.size()), nc + ns);
  for (std::size_t r = 0; r < rows.size(); ++r) {
    A.row(static_cast<Eigen::Index>(r)) = rows[r].transpose();
  }
  return A;
}

QpSettings qp_settings(const DmcLimits& limits) {
  QpSettings s;
  s.max_iterations = limits.max_iterations;
  return s;
}

}  // namespace

ConstrainedDmc::ConstrainedDmc(const DmcModel& model, DmcLimits limits)
    : model_(&model),
      limits_(checked(model, std::move(limits))),
      eps_(model.hessian_min_eigenvalue()),
      hard_qp_(model.hessian(), qp_rows(model, limits_, false), qp_settings(limits_)),
      qp_(qp_hessian(model, count_slacks(limits_), eps_), qp_rows(model, limits_, true),
          qp_settings(limits_)),
      n_amplitude_rows_(hard_qp_.num_rows()),
      AtQ_(model.A().transpose() * model.q().asDiagonal()),
      unconstrained_(Eigen::VectorXd::Zero(model.cols())),
      plan_(Eigen::VectorXd::Zero(model.cols())),
      y_(Eigen::VectorXd::Zero(model.rows())),
      g_(Eigen::VectorXd::Zero(qp_.num_variables())),
      lb_(Eigen::VectorXd::Zero(qp_.num_variables())),
      ub_(Eigen::VectorXd::Zero(qp_.num_variables())),
      l_(Eigen::VectorXd::Zero(qp_.num_rows())),
      u_(Eigen::VectorXd::Zero(qp_.num_rows())),
      slack_(Eigen::VectorXd::Zero(count_slacks(limits_))) {
  const Eigen::Index nc = model.cols();
  Eigen::Index row = 0;
  for (int j = 0; j < model.n_mv(); ++j) {
    amplitude_row_.push_back(row);
    if (has_amplitude_limit(limits_.mvs[at(j)])) row += model.mv(j).move_horizon - 1;
  }
  Eigen::Index slack = nc;
  for (int i = 0; i < model.n_cv(); ++i) {
    row_norm_max_.push_back(model.A()
                                .middleRows(model.row_offset(i), model.cv(i).prediction_horizon)
                                .rowwise()
                                .lpNorm<1>()
                                .maxCoeff());
    const CvLimits& c = limits_.cvs[at(i)];
    for (const double sign : {1.0, -1.0}) {
      if (!std::isfinite(sign > 0.0 ? c.max : c.min)) continue;
      sides_.push_back(SoftSide{.cv = i, .sign = sign, .slack = slack++, .first_row = row});
      row += model.cv(i).prediction_horizon;
    }
  }
  // What never changes between samples: the slacks' cost, bounds and the open side of every
  // one-sided row (the QP reads infinite limits as no constraint).
  const Eigen::Index ns = slack_.size();
  g_.tail(ns).setConstant(0.5 * limits_.soft_penalty);
  lb_.tail(ns).setZero();
  ub_.tail(ns).setConstant(kInf);
  for (const SoftSide& s : sides_) {
    const Eigen::Index p = model.cv(s.cv).prediction_horizon;
    (s.sign > 0.0 ? l_ : u_).segment(s.first_row, p).setConstant(s.sign > 0.0 ? -kInf : kInf);
  }
}

void ConstrainedDmc::first_move_box(int j, double u_prev, double& lo, double& hi) const noexcept {
  const MvLimits& m = limits_.mvs[at(j)];
  lo = std::max(-m.rate_v, minus(m.min_v, u_prev));
  hi = std::min(m.rate_v, minus(m.max_v, u_prev));
  if (lo > hi) {
    // u_prev lies outside [min_v, max_v] by more than one rate step (a precondition violated):
    // the rate limit wins and the move heads for the range at full rate.
    lo = hi = u_prev > m.max_v ? -m.rate_v : m.rate_v;
  }
}

bool ConstrainedDmc::meets_hard_limits(
    const Eigen::VectorXd& plan, const Eigen::Ref<const Eigen::VectorXd>& u_prev) const noexcept {
  // Negated comparisons so that a NaN anywhere sends the sample to the QP, which reports it.
  for (int j = 0; j < model_->n_mv(); ++j) {
    const MvLimits& m = limits_.mvs[at(j)];
    const Eigen::Index off = model_->col_offset(j);
    double u = u_prev(j);
    for (int k = 0; k < model_->mv(j).move_horizon; ++k) {
      const double du = plan(off + k);
      u += du;
      if (!(std::abs(du) <= m.rate_v) || !(u >= m.min_v && u <= m.max_v)) return false;
    }
  }
  return true;
}

bool ConstrainedDmc::meets_soft_limits(const Eigen::VectorXd& plan,
                                       const Eigen::Ref<const Eigen::VectorXd>& f) noexcept {
  if (sides_.empty()) return true;
  // |(A du)_k| <= max_k ||A_k||_1 ||du||_inf: when the free response clears every soft limit
  // by that much, the outputs do too, without the rows() x cols() product (the usual case on
  // the rig, whose soft limits sit far from the operating range).
  const double du_max = plan.cwiseAbs().maxCoeff();
  bool clear = true;
  for (const SoftSide& s : sides_) {
    const CvLimits& c = limits_.cvs[at(s.cv)];
    const auto fi = f.segment(model_->row_offset(s.cv), model_->cv(s.cv).prediction_horizon);
    const double reach = row_norm_max_[at(s.cv)] * du_max;
    clear =
        clear && (s.sign > 0.0 ? fi.maxCoeff() + reach <= c.max : fi.minCoeff() - reach >= c.min);
  }
  if (clear) return true;
  y_.noalias() = model_->A() * plan;
  y_ += f;
  for (const SoftSide& s : sides_) {
    const CvLimits& c = limits_.cvs[at(s.cv)];
    const auto y = y_.segment(model_->row_offset(s.cv), model_->cv(s.cv).prediction_horizon);
    if (s.sign > 0.0 ? !(y.maxCoeff() <= c.max) : !(y.minCoeff() >= c.min)) return false;
  }
  return true;
}

DmcStatus ConstrainedDmc::solve(const Eigen::Ref<const Eigen::VectorXd>& e,
                                const Eigen::Ref<const Eigen::VectorXd>& f,
                                const Eigen::Ref<const Eigen::VectorXd>& u_prev,
                                Eigen::Ref<Eigen::VectorXd> du) noexcept {
  iterations_ = 0;
  slack_.setZero();
  // Tier 1: the unconstrained sequence K e.
  unconstrained_.noalias() = model_->gain() * e;
  const bool hard_ok = meets_hard_limits(unconstrained_, u_prev);
  if (hard_ok && meets_soft_limits(unconstrained_, f)) {
    plan_ = unconstrained_;
    for (int j = 0; j < model_->n_mv(); ++j) du(j) = plan_(model_->col_offset(j));
    return DmcStatus::kUnconstrained;
  }

  // QP data of this sample: the linear term from e, the move bounds and the amplitude rows
  // from u_prev, the soft rows from f.
  const Eigen::Index nc = model_->cols();
  g_.head(nc).setZero();
  g_.head(nc).noalias() -= AtQ_ * e;
  for (int j = 0; j < model_->n_mv(); ++j) {
    const MvLimits& m = limits_.mvs[at(j)];
    const Eigen::Index off = model_->col_offset(j);
    const int nu = model_->mv(j).move_horizon;
    first_move_box(j, u_prev(j), lb_(off), ub_(off));
    lb_.segment(off + 1, nu - 1).setConstant(-m.rate_v);
    ub_.segment(off + 1, nu - 1).setConstant(m.rate_v);
    if (has_amplitude_limit(m)) {
      l_.segment(amplitude_row_[at(j)], nu - 1).setConstant(minus(m.min_v, u_prev(j)));
      u_.segment(amplitude_row_[at(j)], nu - 1).setConstant(minus(m.max_v, u_prev(j)));
    }
  }
  for (const SoftSide& s : sides_) {
    const CvLimits& c = limits_.cvs[at(s.cv)];
    const Eigen::Index p = model_->cv(s.cv).prediction_horizon;
    const auto fi = f.segment(model_->row_offset(s.cv), p);
    if (s.sign > 0.0) {
      u_.segment(s.first_row, p).array() = c.max - fi.array();
    } else {
      l_.segment(s.first_row, p).array() = c.min - fi.array();
    }
  }

  bool done = false;
  if (!hard_ok) {
    // Tier 2: the moves alone under the hard limits. When its optimum also meets the soft limits
    // it is the whole problem's (s = 0 costs nothing there and the soft rows only shrink the
    // feasible set); far cheaper than the QP with slacks, whose cold start must first bring
    // every slack up from -rho / (2 eps).
    const QpResult r = hard_qp_.solve(g_.head(nc), lb_.head(nc), ub_.head(nc),
                                      l_.head(n_amplitude_rows_), u_.head(n_amplitude_rows_));
    iterations_ += r.iterations;
    if (r.status != QpStatus::kSolved) return fallback(du);
    plan_ = hard_qp_.x();
    done = meets_soft_limits(plan_, f);
  }
  if (!done) {
    // Tier 3: a soft limit binds; the QP with slacks, feasible whatever the soft limits.
    const QpResult r = qp_.solve(g_, lb_, ub_, l_, u_);
    iterations_ += r.iterations;
    if (r.status != QpStatus::kSolved) return fallback(du);
    plan_ = qp_.x().head(nc);
    slack_ = qp_.x().tail(slack_.size());
  }
  for (int j = 0; j < model_->n_mv(); ++j) {
    const Eigen::Index off = model_->col_offset(j);
    // The solver meets its limits to a relative 1e-9; the clamp takes off that rounding so a
    // planned output never exceeds its actuator's limit at all.
    du(j) = std::clamp(plan_(off), lb_(off), ub_(off));
  }
  return DmcStatus::kConstrained;
}

DmcStatus ConstrainedDmc::fallback(Eigen::Ref<Eigen::VectorXd> du) noexcept {
  // The iterate of a truncated (or infeasible) solve violates some limit and is never applied:
  // the first moves are the unconstrained plan's, clipped into their hard box.
  plan_ = unconstrained_;
  slack_.setZero();
  for (int j = 0; j < model_->n_mv(); ++j) {
    const Eigen::Index off = model_->col_offset(j);
    du(j) = std::clamp(plan_(off), lb_(off), ub_(off));
  }
  return DmcStatus::kIterationLimit;
}

}  // namespace flexctl::mpc
