#include "flexctl/mpc/realization.hpp"

#include <Eigen/QR>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace flexctl::mpc {

namespace {

void check_options(const RealizationOptions& o) {
  std::ostringstream os;
  if (!(o.relative_threshold > 0.0 && o.relative_threshold < 1.0)) {
    os << "realize: relative_threshold (" << o.relative_threshold << ") must be in (0, 1)";
  } else if (o.max_order < 1) {
    os << "realize: max_order (" << o.max_order << ") must be >= 1";
  } else if (o.hankel_blocks < 0) {
    os << "realize: hankel_blocks (" << o.hankel_blocks << ") must be >= 0 (0 = automatic)";
  } else if (o.hankel_block_rows < 0) {
    os << "realize: hankel_block_rows (" << o.hankel_block_rows << ") must be >= 0 (0 = automatic)";
  } else if (!(o.slope_threshold > 0.0 && o.slope_threshold < 1.0)) {
    os << "realize: slope_threshold (" << o.slope_threshold << ") must be in (0, 1)";
  }
  if (!os.str().empty()) throw std::invalid_argument(os.str());
}

/// Least-squares refit of B given (A, C) and then of C given (A, B) on the step coefficients
/// a (Nm blocks of p x m, row block k-1 = a_k). Both problems are linear: a_k = C S_k B with
/// S_k = sum_{j<k} A^j.
void refine(const Eigen::MatrixXd& A, Eigen::MatrixXd& B, Eigen::MatrixXd& C,
            const Eigen::MatrixXd& a, Eigen::Index p, Eigen::Index m, Eigen::Index nm) {
  const Eigen::Index n = A.rows();
  // One regressor buffer for both problems, factorised in place: each is Nm x n doubles, and
  // fresh pages are costly on a paravirtualised guest (docs/benchmarks.md, "Page faults").
  Eigen::MatrixXd buffer(nm * std::max(p, m), n);
  // B: for every MV column j, [C S_1; ...; C S_Nm] b_j = [a_1(:, j); ...]. The rows of a are
  // already stacked that way.
  {
    Eigen::Ref<Eigen::MatrixXd> Phi = buffer.topRows(nm * p);
    Eigen::MatrixXd CAk = C;  // C A^{k-1}
    Eigen::MatrixXd next(p, n);
    Eigen::MatrixXd G = Eigen::MatrixXd::Zero(p, n);
    for (Eigen::Index k = 0; k < nm; ++k) {
      G += CAk;
      Phi.middleRows(k * p, p) = G;
      next.noalias() = CAk * A;
      CAk.swap(next);
    }
    B = Eigen::ColPivHouseholderQR<Eigen::Ref<Eigen::MatrixXd>>(Phi).solve(a);
  }
  // C: for every CV row i, [(S_1 B)^T; ...] c_i^T = [a_1(i, :)^T; ...].
  {
    Eigen::Ref<Eigen::MatrixXd> Phi = buffer.topRows(nm * m);
    Eigen::MatrixXd X = Eigen::MatrixXd::Zero(n, m);  // S_k B, the state step response
    Eigen::MatrixXd next(n, m);
    for (Eigen::Index k = 0; k < nm; ++k) {
      next.noalias() = A * X;
      X = next + B;
      Phi.middleRows(k * m, m) = X.transpose();
    }
    Eigen::MatrixXd rhs(nm * m, p);
    for (Eigen::Index k = 0; k < nm; ++k)
      rhs.middleRows(k * m, m) = a.middleRows(k * p, p).transpose();
    C = Eigen::ColPivHouseholderQR<Eigen::Ref<Eigen::MatrixXd>>(Phi).solve(rhs).transpose();
  }
}

}  // namespace

Realization realize(const std::vector<std::vector<StepModel>>& models, double ts_s,
                    const RealizationOptions& options) {
  check_options(options);
  if (!(ts_s > 0.0) || !std::isfinite(ts_s)) {
    throw std::invalid_argument("realize: ts_s (" + std::to_string(ts_s) +
                                ") must be finite and > 0");
  }
  if (models.empty() || models.front().empty()) {
    throw std::invalid_argument("realize: needs at least one CV and one MV");
  }
  const auto p = static_cast<Eigen::Index>(models.size());
  const auto m = static_cast<Eigen::Index>(models.front().size());
  const Eigen::Index nm = models.front().front().length();
  for (std::size_t i = 0; i < models.size(); ++i) {
    if (static_cast<Eigen::Index>(models[i].size()) != m) {
      throw std::invalid_argument("realize: CV " + std::to_string(i) + " has " +
                                  std::to_string(models[i].size()) + " step models, CV 0 has " +
                                  std::to_string(m));
    }
    for (std::size_t j = 0; j < models[i].size(); ++j) {
      if (models[i][j].length() != nm) {
        throw std::invalid_argument("realize: step model (" + std::to_string(i) + ", " +
                                    std::to_string(j) + ") has " +
                                    std::to_string(models[i][j].length()) +
                                    " coefficients, (0, 0) has " + std::to_string(nm));
      }
    }
  }
  if (nm < 5) {
    throw std::invalid_argument("realize: step models need at least 5 coefficients, got " +
                                std::to_string(nm));
  }

  // Final slopes and the remainder's pulse and step responses, stacked: row block k-1 holds
  // the p x m matrix of sample k.
  Eigen::MatrixXd S = Eigen::MatrixXd::Zero(p, m);
  for (Eigen::Index i = 0; i < p; ++i) {
    for (Eigen::Index j = 0; j < m; ++j) {
      S(i, j) = models[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)].slope();
    }
  }
  Eigen::MatrixXd h(nm * p, m);   // remainder pulse response h_k - S
  Eigen::MatrixXd ar(nm * p, m);  // remainder step response a_k - k S
  for (Eigen::Index i = 0; i < p; ++i) {
    for (Eigen::Index j = 0; j < m; ++j) {
      const StepModel& sm = models[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)];
      for (Eigen::Index k = 1; k <= nm; ++k) {
        h((k - 1) * p + i, j) = sm.a(k) - sm.a(k - 1) - S(i, j);
        ar((k - 1) * p + i, j) = sm.a(k) - static_cast<double>(k) * S(i, j);
      }
    }
  }

  // Scale CVs, then MVs, to a unit peak pulse response so that the relative threshold means
  // the same whatever the units of each signal (V_theta per V and V_oc per V differ by orders).
  Eigen::VectorXd cv_scale = Eigen::VectorXd::Ones(p);
  Eigen::VectorXd mv_scale = Eigen::VectorXd::Ones(m);
  for (Eigen::Index i = 0; i < p; ++i) {
    double peak = 0.0;
    for (Eigen::Index k = 0; k < nm; ++k)
      peak = std::max(peak, h.row(k * p + i).cwiseAbs().maxCoeff());
    if (peak > 0.0) cv_scale(i) = 1.0 / peak;
  }
  for (Eigen::Index j = 0; j < m; ++j) {
    double peak = 0.0;
    for (Eigen::Index k = 0; k < nm; ++k) {
      peak =
          std::max(peak, (cv_scale.asDiagonal() * h.block(k * p, j, p, 1)).cwiseAbs().maxCoeff());
    }
    if (peak > 0.0) mv_scale(j) = 1.0 / peak;
  }
  for (Eigen::Index k = 0; k < nm; ++k) {
    h.middleRows(k * p, p) = cv_scale.asDiagonal() * h.middleRows(k * p, p) * mv_scale.asDiagonal();
    ar.middleRows(k * p, p) =
        cv_scale.asDiagonal() * ar.middleRows(k * p, p) * mv_scale.asDiagonal();
  }

  // ERA: H0(r, c) = h_{r + c + 1}, H1(r, c) = h_{r + c + 2} (block indices from 0).
  const Eigen::Index blocks = options.hankel_blocks > 0
                                  ? std::min<Eigen::Index>(options.hankel_blocks, (nm - 1) / 2)
                                  : std::min<Eigen::Index>(kDefaultHankelBlocks, (nm - 1) / 2);
  const Eigen::Index rows =
      options.hankel_block_rows > 0
          ? std::min<Eigen::Index>(options.hankel_block_rows, blocks)
          : std::min<Eigen::Index>(
                std::max<Eigen::Index>(kDefaultHankelBlockRows, (options.max_order + p) / p),
                blocks);
  Eigen::MatrixXd H0(rows * p, blocks * m);
  Eigen::MatrixXd H1(rows * p, blocks * m);
  for (Eigen::Index r = 0; r < rows; ++r) {
    for (Eigen::Index c = 0; c < blocks; ++c) {
      H0.block(r * p, c * m, p, m) = h.middleRows((r + c) * p, p);
      H1.block(r * p, c * m, p, m) = h.middleRows((r + c + 1) * p, p);
    }
  }
  const Eigen::BDCSVD<Eigen::MatrixXd> svd(H0, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Eigen::VectorXd& sigma = svd.singularValues();
  Eigen::Index n_era = 0;
  if (sigma.size() > 0 && sigma(0) > 0.0) {
    while (n_era < sigma.size() && n_era < options.max_order &&
           sigma(n_era) >= options.relative_threshold * sigma(0)) {
      ++n_era;
    }
  }

  // Exact integrators for the slope matrix.
  const Eigen::JacobiSVD<Eigen::MatrixXd> ssvd(S, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Index n_int = 0;
  const Eigen::VectorXd& ss = ssvd.singularValues();
  if (ss.size() > 0 && ss(0) > 0.0) {
    while (n_int < ss.size() && ss(n_int) > options.slope_threshold * ss(0)) ++n_int;
  }

  Realization out;
  out.ts_s = ts_s;
  out.integrator_states = static_cast<int>(n_int);
  out.hankel_singular_values = sigma;
  const Eigen::Index n = n_era + n_int;
  out.A = Eigen::MatrixXd::Zero(n, n);
  out.B = Eigen::MatrixXd::Zero(n, m);
  out.C = Eigen::MatrixXd::Zero(p, n);
  if (n_era > 0) {
    const Eigen::VectorXd sq = sigma.head(n_era).cwiseSqrt();
    const Eigen::VectorXd isq = sq.cwiseInverse();
    const Eigen::MatrixXd U = svd.matrixU().leftCols(n_era);
    const Eigen::MatrixXd V = svd.matrixV().leftCols(n_era);
    Eigen::MatrixXd Ae = isq.asDiagonal() * (U.transpose() * H1 * V) * isq.asDiagonal();
    Eigen::MatrixXd Be = sq.asDiagonal() * V.topRows(m).transpose();
    Eigen::MatrixXd Ce = U.topRows(p) * sq.asDiagonal();
    if (options.refine) refine(Ae, Be, Ce, ar, p, m, nm);
    out.A.topLeftCorner(n_era, n_era) = Ae;
    out.B.topRows(n_era) = Be * mv_scale.cwiseInverse().asDiagonal();
    out.C.leftCols(n_era) = cv_scale.cwiseInverse().asDiagonal() * Ce;
  }
  if (n_int > 0) {
    out.A.bottomRightCorner(n_int, n_int).setIdentity();
    out.B.bottomRows(n_int) =
        ss.head(n_int).asDiagonal() * ssvd.matrixV().leftCols(n_int).transpose();
    out.C.rightCols(n_int) = ssvd.matrixU().leftCols(n_int);
  }

  // Fit report over k = 1..Nm.
  out.fit.max_abs_error = Eigen::MatrixXd::Zero(p, m);
  out.fit.max_relative_error = Eigen::MatrixXd::Zero(p, m);
  Eigen::MatrixXd peak = Eigen::MatrixXd::Zero(p, m);
  Eigen::MatrixXd X = Eigen::MatrixXd::Zero(n, m);
  Eigen::MatrixXd next(n, m);
  Eigen::MatrixXd y(p, m);
  for (Eigen::Index k = 1; k <= nm; ++k) {
    next.noalias() = out.A * X;
    X = next + out.B;
    y.noalias() = out.C * X;
    for (Eigen::Index i = 0; i < p; ++i) {
      for (Eigen::Index j = 0; j < m; ++j) {
        const double a = models[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)].a(k);
        peak(i, j) = std::max(peak(i, j), std::abs(a));
        out.fit.max_abs_error(i, j) = std::max(out.fit.max_abs_error(i, j), std::abs(y(i, j) - a));
      }
    }
  }
  for (Eigen::Index i = 0; i < p; ++i) {
    for (Eigen::Index j = 0; j < m; ++j) {
      out.fit.max_relative_error(i, j) =
          peak(i, j) > 0.0 ? out.fit.max_abs_error(i, j) / peak(i, j) : out.fit.max_abs_error(i, j);
    }
  }
  out.fit.worst_relative_error = out.fit.max_relative_error.maxCoeff();
  return out;
}

Realization realize(const DmcModel& model, double ts_s, const RealizationOptions& options) {
  std::vector<std::vector<StepModel>> models;
  models.reserve(static_cast<std::size_t>(model.n_cv()));
  for (int i = 0; i < model.n_cv(); ++i) models.push_back(model.cv(i).models);
  return realize(models, ts_s, options);
}

namespace {

bool same_options(const RealizationOptions& a, const RealizationOptions& b) noexcept {
  return a.relative_threshold == b.relative_threshold && a.max_order == b.max_order &&
         a.hankel_blocks == b.hankel_blocks && a.hankel_block_rows == b.hankel_block_rows &&
         a.slope_threshold == b.slope_threshold && a.refine == b.refine;
}

bool same_models(const std::vector<std::vector<StepModel>>& a,
                 const std::vector<std::vector<StepModel>>& b) noexcept {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (a[i].size() != b[i].size()) return false;
    for (std::size_t j = 0; j < a[i].size(); ++j) {
      // Exact comparison on purpose: a hit must return what realize() would compute.
      if (a[i][j].integrating() != b[i][j].integrating() ||
          a[i][j].coefficients().size() != b[i][j].coefficients().size() ||
          a[i][j].coefficients() != b[i][j].coefficients()) {
        return false;
      }
    }
  }
  return true;
}

}  // namespace

Realization RealizationCache::get(const std::vector<std::vector<StepModel>>& models, double ts_s,
                                  const RealizationOptions& options) {
  std::promise<Realization> promise;
  std::shared_future<Realization> result;
  bool compute = false;
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    for (const Entry& e : entries_) {
      if (e.ts_s == ts_s && same_options(e.options, options) && same_models(e.models, models)) {
        result = e.result;
        break;
      }
    }
    if (!result.valid()) {
      result = promise.get_future().share();
      entries_.push_back(Entry{models, ts_s, options, result});
      compute = true;
    }
  }
  // Realise outside the lock so that other models need not wait for this one.
  if (compute) {
    try {
      promise.set_value(realize(models, ts_s, options));
    } catch (...) {
      promise.set_exception(std::current_exception());
    }
  }
  return result.get();
}

int RealizationCache::computed() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return static_cast<int>(entries_.size());
}

Eigen::VectorXd step_response(const Realization& r, int cv, int mv, Eigen::Index n) {
  if (cv < 0 || cv >= r.n_cv() || mv < 0 || mv >= r.n_mv() || n < 0) {
    std::ostringstream os;
    os << "step_response: pair (" << cv << ", " << mv << ") outside " << r.n_cv() << " x "
       << r.n_mv() << " or n (" << n << ") < 0";
    throw std::invalid_argument(os.str());
  }
  Eigen::VectorXd y(n);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(r.order());
  Eigen::VectorXd next(r.order());
  for (Eigen::Index k = 0; k < n; ++k) {
    next.noalias() = r.A * x;
    x = next + r.B.col(mv);
    y(k) = r.C.row(cv).dot(x);
  }
  return y;
}

StepModel to_step_model(const Realization& r, int cv, int mv, Eigen::Index n, bool integrating) {
  return StepModel(step_response(r, cv, mv, n), integrating);
}

}  // namespace flexctl::mpc
