#include "flexctl/mpc/realization.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>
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

/// What every order of one ERA shares: the slopes, the scaled remainder responses and the SVD
/// of their Hankel matrix.
struct EraBasis {
  Eigen::Index p = 0, m = 0, nm = 0;
  double ts_s = 0.0;
  Eigen::MatrixXd S;   // p x m final slopes
  Eigen::MatrixXd ar;  // scaled remainder step response a_k - k S, row block k-1
  Eigen::VectorXd cv_scale, mv_scale;
  Eigen::Index rows = 0, blocks = 0;  // Hankel block rows and columns
  Eigen::MatrixXd H1;                 // shifted Hankel
  Eigen::MatrixXd U, V;               // thin singular vectors of H0
  Eigen::VectorXd sigma;              // singular values of H0, descending
  Eigen::MatrixXd int_B, int_C;       // the exact integrators of S (unscaled), r columns / rows
};

void check_models(const std::vector<std::vector<StepModel>>& models, double ts_s) {
  if (!(ts_s > 0.0) || !std::isfinite(ts_s)) {
    throw std::invalid_argument("realize: ts_s (" + std::to_string(ts_s) +
                                ") must be finite and > 0");
  }
  if (models.empty() || models.front().empty()) {
    throw std::invalid_argument("realize: needs at least one CV and one MV");
  }
  const std::size_t m = models.front().size();
  const Eigen::Index nm = models.front().front().length();
  for (std::size_t i = 0; i < models.size(); ++i) {
    if (models[i].size() != m) {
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
}

EraBasis era_basis(const std::vector<std::vector<StepModel>>& models, double ts_s,
                   const RealizationOptions& options) {
  EraBasis b;
  b.ts_s = ts_s;
  b.p = static_cast<Eigen::Index>(models.size());
  b.m = static_cast<Eigen::Index>(models.front().size());
  b.nm = models.front().front().length();
  const Eigen::Index p = b.p, m = b.m, nm = b.nm;

  // Final slopes and the remainder's pulse and step responses, stacked: row block k-1 holds
  // the p x m matrix of sample k.
  b.S = Eigen::MatrixXd::Zero(p, m);
  for (Eigen::Index i = 0; i < p; ++i) {
    for (Eigen::Index j = 0; j < m; ++j) {
      b.S(i, j) = models[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)].slope();
    }
  }
  Eigen::MatrixXd h(nm * p, m);  // remainder pulse response h_k - S
  b.ar.resize(nm * p, m);        // remainder step response a_k - k S
  for (Eigen::Index i = 0; i < p; ++i) {
    for (Eigen::Index j = 0; j < m; ++j) {
      const StepModel& sm = models[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)];
      for (Eigen::Index k = 1; k <= nm; ++k) {
        h((k - 1) * p + i, j) = sm.a(k) - sm.a(k - 1) - b.S(i, j);
        b.ar((k - 1) * p + i, j) = sm.a(k) - static_cast<double>(k) * b.S(i, j);
      }
    }
  }

  // Scale CVs, then MVs, to a unit peak pulse response so that the relative threshold means
  // the same whatever the units of each signal (V_theta per V and V_oc per V differ by orders).
  b.cv_scale = Eigen::VectorXd::Ones(p);
  b.mv_scale = Eigen::VectorXd::Ones(m);
  for (Eigen::Index i = 0; i < p; ++i) {
    double peak = 0.0;
    for (Eigen::Index k = 0; k < nm; ++k)
      peak = std::max(peak, h.row(k * p + i).cwiseAbs().maxCoeff());
    if (peak > 0.0) b.cv_scale(i) = 1.0 / peak;
  }
  for (Eigen::Index j = 0; j < m; ++j) {
    double peak = 0.0;
    for (Eigen::Index k = 0; k < nm; ++k) {
      peak =
          std::max(peak, (b.cv_scale.asDiagonal() * h.block(k * p, j, p, 1)).cwiseAbs().maxCoeff());
    }
    if (peak > 0.0) b.mv_scale(j) = 1.0 / peak;
  }
  for (Eigen::Index k = 0; k < nm; ++k) {
    h.middleRows(k * p, p) =
        b.cv_scale.asDiagonal() * h.middleRows(k * p, p) * b.mv_scale.asDiagonal();
    b.ar.middleRows(k * p, p) =
        b.cv_scale.asDiagonal() * b.ar.middleRows(k * p, p) * b.mv_scale.asDiagonal();
  }

  // ERA: H0(r, c) = h_{r + c + 1}, H1(r, c) = h_{r + c + 2} (block indices from 0).
  b.blocks = options.hankel_blocks > 0 ? std::min<Eigen::Index>(options.hankel_blocks, (nm - 1) / 2)
                                       : std::min<Eigen::Index>(kDefaultHankelBlocks, (nm - 1) / 2);
  b.rows = options.hankel_block_rows > 0
               ? std::min<Eigen::Index>(options.hankel_block_rows, b.blocks)
               : std::min<Eigen::Index>(
                     std::max<Eigen::Index>(kDefaultHankelBlockRows, (options.max_order + p) / p),
                     b.blocks);
  Eigen::MatrixXd H0(b.rows * p, b.blocks * m);
  b.H1.resize(b.rows * p, b.blocks * m);
  for (Eigen::Index r = 0; r < b.rows; ++r) {
    for (Eigen::Index c = 0; c < b.blocks; ++c) {
      H0.block(r * p, c * m, p, m) = h.middleRows((r + c) * p, p);
      b.H1.block(r * p, c * m, p, m) = h.middleRows((r + c + 1) * p, p);
    }
  }
  const Eigen::BDCSVD<Eigen::MatrixXd> svd(H0, Eigen::ComputeThinU | Eigen::ComputeThinV);
  b.sigma = svd.singularValues();
  b.U = svd.matrixU();
  b.V = svd.matrixV();

  // Exact integrators for the slope matrix.
  const Eigen::JacobiSVD<Eigen::MatrixXd> ssvd(b.S, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Index n_int = 0;
  const Eigen::VectorXd& ss = ssvd.singularValues();
  if (ss.size() > 0 && ss(0) > 0.0) {
    while (n_int < ss.size() && ss(n_int) > options.slope_threshold * ss(0)) ++n_int;
  }
  b.int_B = ss.head(n_int).asDiagonal() * ssvd.matrixV().leftCols(n_int).transpose();
  b.int_C = ssvd.matrixU().leftCols(n_int);
  return b;
}

/// The realisation of order n_era (ERA part) of `b`, with its fit report against `models`.
Realization era_realization(const EraBasis& b, Eigen::Index n_era, bool refined,
                            const std::vector<std::vector<StepModel>>& models) {
  const Eigen::Index p = b.p, m = b.m, nm = b.nm;
  const auto n_int = b.int_B.rows();
  Realization out;
  out.ts_s = b.ts_s;
  out.integrator_states = static_cast<int>(n_int);
  out.hankel_singular_values = b.sigma;
  const Eigen::Index n = n_era + n_int;
  out.A = Eigen::MatrixXd::Zero(n, n);
  out.B = Eigen::MatrixXd::Zero(n, m);
  out.C = Eigen::MatrixXd::Zero(p, n);
  if (n_era > 0) {
    const Eigen::VectorXd sq = b.sigma.head(n_era).cwiseSqrt();
    const Eigen::VectorXd isq = sq.cwiseInverse();
    const Eigen::MatrixXd U = b.U.leftCols(n_era);
    const Eigen::MatrixXd V = b.V.leftCols(n_era);
    Eigen::MatrixXd Ae = isq.asDiagonal() * (U.transpose() * b.H1 * V) * isq.asDiagonal();
    Eigen::MatrixXd Be = sq.asDiagonal() * V.topRows(m).transpose();
    Eigen::MatrixXd Ce = U.topRows(p) * sq.asDiagonal();
    if (refined) refine(Ae, Be, Ce, b.ar, p, m, nm);
    out.A.topLeftCorner(n_era, n_era) = Ae;
    out.B.topRows(n_era) = Be * b.mv_scale.cwiseInverse().asDiagonal();
    out.C.leftCols(n_era) = b.cv_scale.cwiseInverse().asDiagonal() * Ce;
  }
  if (n_int > 0) {
    out.A.bottomRightCorner(n_int, n_int).setIdentity();
    out.B.bottomRows(n_int) = b.int_B;
    out.C.rightCols(n_int) = b.int_C;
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

}  // namespace

Realization realize(const std::vector<std::vector<StepModel>>& models, double ts_s,
                    const RealizationOptions& options) {
  check_options(options);
  check_models(models, ts_s);
  const EraBasis b = era_basis(models, ts_s, options);
  Eigen::Index n_era = 0;
  if (b.sigma.size() > 0 && b.sigma(0) > 0.0) {
    while (n_era < b.sigma.size() && n_era < options.max_order &&
           b.sigma(n_era) >= options.relative_threshold * b.sigma(0)) {
      ++n_era;
    }
  }
  return era_realization(b, n_era, options.refine, models);
}

NoiseRealization realize_within_noise(const std::vector<std::vector<StepModel>>& models,
                                      const std::vector<std::vector<Eigen::VectorXd>>& sigma,
                                      double ts_s, const NoiseRealizationOptions& options) {
  check_models(models, ts_s);
  const auto p = static_cast<Eigen::Index>(models.size());
  const auto m = static_cast<Eigen::Index>(models.front().size());
  const Eigen::Index nm = models.front().front().length();
  bool shape_ok = static_cast<Eigen::Index>(sigma.size()) == p;
  for (std::size_t i = 0; shape_ok && i < sigma.size(); ++i) {
    shape_ok = static_cast<Eigen::Index>(sigma[i].size()) == m;
    for (std::size_t j = 0; shape_ok && j < sigma[i].size(); ++j) {
      shape_ok = sigma[i][j].size() == nm && sigma[i][j].allFinite() &&
                 (nm == 0 || sigma[i][j].minCoeff() >= 0.0);
    }
  }
  if (!shape_ok) {
    throw std::invalid_argument("realize_within_noise: sigma must hold " + std::to_string(nm) +
                                " finite values >= 0 for each of the " + std::to_string(p) + " x " +
                                std::to_string(m) + " pairs");
  }
  if (!(options.hankel_window_s > 0.0) || options.max_order < 1 ||
      !(options.max_mean_square > 0.0) || !(options.sigma_floor_relative >= 0.0)) {
    throw std::invalid_argument("realize_within_noise: bad options");
  }
  RealizationOptions ro;
  ro.max_order = options.max_order;
  ro.hankel_blocks = std::max(5, static_cast<int>(std::lround(options.hankel_window_s / ts_s)));
  const EraBasis b = era_basis(models, ts_s, ro);

  // sigma with its floor, per pair.
  std::vector<std::vector<Eigen::VectorXd>> sd(static_cast<std::size_t>(p));
  for (Eigen::Index i = 0; i < p; ++i) {
    for (Eigen::Index j = 0; j < m; ++j) {
      const StepModel& sm = models[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)];
      const double floor = options.sigma_floor_relative * sm.coefficients().cwiseAbs().maxCoeff();
      sd[static_cast<std::size_t>(i)].push_back(
          sigma[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)].cwiseMax(
              std::max(floor, std::numeric_limits<double>::min())));
    }
  }

  NoiseRealization out;
  // Noise floor of the scaled Hankel: rms pulse noise over the lags it holds, times the
  // spectral norm of a random Hankel of unit entries.
  const Eigen::Index lags = std::min(nm, b.rows + b.blocks);
  double sum2 = 0.0;
  for (Eigen::Index i = 0; i < p; ++i) {
    for (Eigen::Index j = 0; j < m; ++j) {
      const Eigen::VectorXd& s_ij = sd[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)];
      const double scale = b.cv_scale(i) * b.mv_scale(j);
      for (Eigen::Index k = 0; k < lags; ++k) {
        const double prev = k > 0 ? s_ij(k - 1) : 0.0;
        sum2 += scale * scale * (s_ij(k) * s_ij(k) + prev * prev);
      }
    }
  }
  const double rms = std::sqrt(sum2 / static_cast<double>(lags * p * m));
  const auto L = static_cast<double>(b.rows * p + b.blocks * m);
  const double tau = rms * std::sqrt(L * std::log(L));
  out.noise_floor = b.sigma.size() > 0 && b.sigma(0) > 0.0 ? tau / b.sigma(0) : 0.0;
  while (out.floor_order < b.sigma.size() && b.sigma(out.floor_order) > tau) ++out.floor_order;

  const Eigen::Index window = std::min(nm, b.rows + b.blocks);
  const Eigen::Index last = std::min<Eigen::Index>(options.max_order, b.sigma.size());
  double best_score = std::numeric_limits<double>::infinity();
  std::string best_why = std::to_string(out.floor_order) +
                         " Hankel singular values are above the noise floor, more than the cap";
  for (Eigen::Index n = std::max<Eigen::Index>(1, out.floor_order); n <= last; ++n) {
    Realization r = era_realization(b, n, true, models);
    double radius = 0.0;
    const Eigen::EigenSolver<Eigen::MatrixXd> es(r.A.topLeftCorner(n, n), false);
    for (Eigen::Index q = 0; q < n; ++q) radius = std::max(radius, std::abs(es.eigenvalues()(q)));
    Eigen::MatrixXd misfit = Eigen::MatrixXd::Zero(p, m);
    Eigen::MatrixXd early = Eigen::MatrixXd::Zero(p, m);
    Eigen::MatrixXd X = Eigen::MatrixXd::Zero(r.order(), m);
    Eigen::MatrixXd next(r.order(), m);
    for (Eigen::Index k = 1; k <= nm; ++k) {
      next.noalias() = r.A * X;
      X = next + r.B;
      const Eigen::MatrixXd y = r.C * X;
      for (Eigen::Index i = 0; i < p; ++i) {
        for (Eigen::Index j = 0; j < m; ++j) {
          const double a = models[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)].a(k);
          const double z =
              (y(i, j) - a) / sd[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)](k - 1);
          misfit(i, j) += z * z;
          if (k <= window) early(i, j) += z * z;
        }
      }
    }
    misfit /= static_cast<double>(nm);
    early /= static_cast<double>(window);
    const double worst = std::max(misfit.maxCoeff(), early.maxCoeff());
    const bool stable = radius < 1.0;
    if (stable && worst <= options.max_mean_square) {
      out.fits = true;
      out.realization = std::move(r);
      out.misfit = std::move(misfit);
      out.early_misfit = std::move(early);
      return out;
    }
    if (worst < best_score) {
      best_score = worst;
      Eigen::Index wi = 0, wj = 0;
      const bool whole = misfit.maxCoeff() >= early.maxCoeff();
      (whole ? misfit : early).maxCoeff(&wi, &wj);
      std::ostringstream os;
      os << "at ERA order " << n << " (" << out.floor_order
         << " Hankel singular values above the noise floor) pair (" << wi << ", " << wj
         << ") misfits by " << std::sqrt((whole ? misfit : early)(wi, wj))
         << " noise standard deviations rms over "
         << (whole ? "all " + std::to_string(nm) : "the first " + std::to_string(window))
         << " coefficients";
      if (!stable) os << ", and the realisation has a pole at |z| = " << radius;
      best_why = os.str();
      out.realization = std::move(r);
      out.misfit = std::move(misfit);
      out.early_misfit = std::move(early);
    }
  }
  std::ostringstream os;
  os << "no stable realisation of ERA order up to " << last << " fits within the noise (limit "
     << std::sqrt(options.max_mean_square) << " rms): " << best_why;
  out.why = os.str();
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
