#include "flexctl/mpc/analysis.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

#include "flexctl/mpc/scheme.hpp"

namespace flexctl::mpc {

namespace {

/// Krylov steps used to fit the embedding of a model in the plant: 2 s at Ts = 10 ms, enough to
/// see every beam mode turn through a good part of a period.
constexpr Eigen::Index kEmbeddingSteps = 200;

/// A column of Acl counts as a unit vector (an exact rigid-body offset state) within this
/// relative tolerance; by construction it is exact to the last bit.
constexpr double kUnitColumnTolerance = 1e-12;

std::vector<std::complex<double>> sorted_eigenvalues(const Eigen::MatrixXd& A) {
  std::vector<std::complex<double>> out;
  if (A.rows() == 0) return out;
  const Eigen::EigenSolver<Eigen::MatrixXd> es(A, false);
  if (es.info() != Eigen::Success) {
    throw std::invalid_argument("analyze: eigenvalue solver failed on the " +
                                std::to_string(A.rows()) + "-state closed loop");
  }
  out.assign(es.eigenvalues().data(), es.eigenvalues().data() + es.eigenvalues().size());
  std::sort(out.begin(), out.end(), [](std::complex<double> a, std::complex<double> b) {
    if (std::abs(a) != std::abs(b)) return std::abs(a) > std::abs(b);
    return a.imag() > b.imag();
  });
  return out;
}

double spectral_radius_of(const std::vector<std::complex<double>>& poles) {
  double r = 0.0;
  for (const auto& p : poles) r = std::max(r, std::abs(p));
  return r;
}

/// One pole of each conjugate pair above kVibrationMinFreqHz and damped less than
/// kVibrationMaxDampingPct; real poles (negative ones included) are not vibration.
bool is_vibration(std::complex<double> p, double ts_s) noexcept {
  if (!(p.imag() > 0.0)) return false;
  const VibrationMode m = pole_mode(p, ts_s);
  return m.natural_freq_hz > kVibrationMinFreqHz && m.damping_pct < kVibrationMaxDampingPct;
}

/// The pair counted as vibration (is_vibration) that is least damped (smallest zeta).
std::optional<VibrationMode> least_damped(const std::vector<std::complex<double>>& poles,
                                          double ts_s) {
  std::optional<VibrationMode> best;
  for (const auto& p : poles) {
    if (!is_vibration(p, ts_s)) continue;
    const VibrationMode m = pole_mode(p, ts_s);
    if (!best || m.damping_pct < best->damping_pct) best = m;
  }
  return best;
}

/// sum_{k<K} (p q*)^k for |p q*| possibly 1 (then K).
std::complex<double> geometric_sum(std::complex<double> r, double K) {
  const std::complex<double> one(1.0, 0.0);
  if (std::abs(one - r) < 1e-12) return {K, 0.0};
  return (one - std::pow(r, K)) / (one - r);
}

/// Embedding M (n_p x n_c) of a model in the plant: M Ah^k Bh = Ap^k Bp_c for k < K by least
/// squares; returns the worst relative residual of Ap M = M Ah, M Bh = Bp_c and Cp_c M = Ch.
double embed(const DiscretePlant& plant, const Realization& r, const SchemeController& c,
             Eigen::MatrixXd& M) {
  const Eigen::Index np = plant.A.rows();
  const Eigen::Index n = r.order();
  const auto m = static_cast<Eigen::Index>(c.mvs.size());
  Eigen::MatrixXd Bp(np, m);
  for (Eigen::Index j = 0; j < m; ++j) Bp.col(j) = plant.B.col(c.mvs[static_cast<std::size_t>(j)]);
  Eigen::MatrixXd Cp(static_cast<Eigen::Index>(c.cvs.size()), np);
  for (std::size_t i = 0; i < c.cvs.size(); ++i) {
    Cp.row(static_cast<Eigen::Index>(i)) = plant.C.row(c.cvs[i]);
  }
  Eigen::MatrixXd Km(n, kEmbeddingSteps * m);
  Eigen::MatrixXd Kp(np, kEmbeddingSteps * m);
  Eigen::MatrixXd xm = r.B;
  Eigen::MatrixXd xp = Bp;
  for (Eigen::Index k = 0; k < kEmbeddingSteps; ++k) {
    Km.middleCols(k * m, m) = xm;
    Kp.middleCols(k * m, m) = xp;
    xm = r.A * xm;
    xp = plant.A * xp;
  }
  M = Km.transpose().colPivHouseholderQr().solve(Kp.transpose()).transpose();
  auto rel = [](const Eigen::MatrixXd& d, const Eigen::MatrixXd& ref) {
    const double s = ref.norm();
    return s > 0.0 ? d.norm() / s : d.norm();
  };
  const Eigen::MatrixXd MA = M * r.A;
  const double r_dyn = rel(plant.A * M - MA, MA);
  const double r_in = rel(M * r.B - Bp, Bp);
  const double r_out = rel(Cp * M - r.C, r.C);
  const double worst = std::max({r_dyn, r_in, r_out});
  return std::isfinite(worst) ? worst : std::numeric_limits<double>::infinity();
}

}  // namespace

VibrationMode pole_mode(std::complex<double> p, double ts_s) noexcept {
  const std::complex<double> s = std::log(p) / ts_s;
  const double wn = std::abs(s);
  VibrationMode m;
  m.pole = p;
  m.damped_freq_hz = std::abs(s.imag()) / (2.0 * std::numbers::pi);
  m.natural_freq_hz = wn / (2.0 * std::numbers::pi);
  m.damping_pct = wn > 0.0 ? -100.0 * s.real() / wn : 0.0;
  return m;
}

std::optional<VibrationMode> dominant_vibration(const Eigen::MatrixXd& A, const Eigen::VectorXd& b,
                                                const Eigen::RowVectorXd& c, double ts_s) {
  const Eigen::Index n = A.rows();
  if (A.cols() != n || b.size() != n || c.size() != n || !(ts_s > 0.0)) {
    std::ostringstream os;
    os << "dominant_vibration: A (" << A.rows() << " x " << A.cols() << "), b (" << b.size()
       << "), c (" << c.size() << ") must be n x n, n, 1 x n, and Ts (" << ts_s << ") > 0";
    throw std::invalid_argument(os.str());
  }
  if (n == 0) return std::nullopt;
  const Eigen::EigenSolver<Eigen::MatrixXd> es(A, true);
  if (es.info() != Eigen::Success) {
    throw std::invalid_argument("dominant_vibration: eigen-decomposition of the " +
                                std::to_string(n) + "-state loop failed");
  }
  const Eigen::VectorXcd& lambda = es.eigenvalues();
  const Eigen::MatrixXcd V = es.eigenvectors();
  // Left eigenvectors: the rows of V^-1. u_i^T b for every i at once.
  const Eigen::VectorXcd ub = V.partialPivLu().solve(b.cast<std::complex<double>>());
  const Eigen::RowVectorXcd cv = c.cast<std::complex<double>>() * V;
  const std::complex<double> one(1.0, 0.0);

  // The oscillatory poles, grouped into clusters of near-equal poles.
  std::vector<Eigen::Index> osc;
  for (Eigen::Index i = 0; i < n; ++i) {
    if (is_vibration(lambda(i), ts_s)) osc.push_back(i);
  }
  if (osc.empty()) return std::nullopt;
  std::vector<std::complex<double>> rho(osc.size());
  for (std::size_t k = 0; k < osc.size(); ++k) {
    const Eigen::Index i = osc[k];
    rho[k] = cv(i) * ub(i) / (lambda(i) - one);
  }
  std::vector<int> cluster(osc.size(), -1);
  int clusters = 0;
  for (std::size_t k = 0; k < osc.size(); ++k) {
    if (cluster[k] >= 0) continue;
    cluster[k] = clusters;
    for (std::size_t l = k + 1; l < osc.size(); ++l) {
      if (cluster[l] < 0 && std::abs(lambda(osc[k]) - lambda(osc[l])) < kPoleClusterTolerance) {
        cluster[l] = clusters;
      }
    }
    ++clusters;
  }
  // Energy of each cluster's term sum_j rho_j p_j^k over the window: sum over pairs (j, l) of
  // rho_j conj(rho_l) sum_k (p_j conj(p_l))^k.
  const double K = std::ceil(kTipEnergyWindowS / ts_s);
  std::vector<double> energy(static_cast<std::size_t>(clusters), 0.0);
  std::vector<std::size_t> lead(static_cast<std::size_t>(clusters), 0);
  std::vector<double> lead_energy(static_cast<std::size_t>(clusters), -1.0);
  for (std::size_t k = 0; k < osc.size(); ++k) {
    const auto ck = static_cast<std::size_t>(cluster[k]);
    for (std::size_t l = 0; l < osc.size(); ++l) {
      if (cluster[l] != cluster[k]) continue;
      const std::complex<double> e =
          rho[k] * std::conj(rho[l]) * geometric_sum(lambda(osc[k]) * std::conj(lambda(osc[l])), K);
      energy[ck] += e.real();
      if (l == k && e.real() > lead_energy[ck]) {
        lead_energy[ck] = e.real();
        lead[ck] = k;
      }
    }
  }
  double total = 0.0;
  std::size_t best = 0;
  for (std::size_t q = 0; q < energy.size(); ++q) {
    energy[q] = std::max(energy[q], 0.0);
    total += energy[q];
    if (energy[q] > energy[best]) best = q;
  }
  VibrationMode m = pole_mode(lambda(osc[lead[best]]), ts_s);
  m.tip_energy_share = total > 0.0 ? energy[best] / total : 0.0;
  return m;
}

namespace {

const DisturbanceObserver* observer_of(const std::vector<ControllerObserver>& observers,
                                       std::size_t c) noexcept {
  return observers.empty() ? nullptr : observers[c].observer.get();
}

/// Why a model integrator state of controller c gives a marginal pole, in words.
std::string offset_cause(const SchemeController& ctrl, std::size_t c, bool observer) {
  auto names = [](const std::vector<int>& v, const char* zero, const char* one) {
    std::string out;
    for (const int i : v) out += (out.empty() ? "" : ", ") + std::string(i == 0 ? zero : one);
    return out;
  };
  return "integrator of controller " + std::to_string(c + 1) + "'s model (" +
         names(ctrl.cvs, "theta", "vib") + " <- " + names(ctrl.mvs, "v_m", "v_p") +
         "): the model's absolute angle, which the bias correction" +
         (observer ? " and the observer's integrator take" : " takes") + " out; no move acts on it";
}

/// build_closed_loop on the scheme's DmcModels (build_scheme_models), built once by the caller.
ClosedLoop closed_loop(const ControllerParams& params, const std::vector<DmcModel>& dms,
                       const DiscretePlant& plant, const std::vector<Realization>& realizations,
                       const std::vector<ControllerObserver>& observers) {
  const std::vector<SchemeController> ctrls = scheme_controllers(params.scheme);
  const Eigen::Index np = plant.A.rows();
  if (np == 0 || plant.A.cols() != np || plant.B.rows() != np || plant.B.cols() != 2 ||
      plant.C.rows() != 2 || plant.C.cols() != np) {
    std::ostringstream os;
    os << "analyze: plant A (" << plant.A.rows() << " x " << plant.A.cols() << "), B ("
       << plant.B.rows() << " x " << plant.B.cols() << "), C (" << plant.C.rows() << " x "
       << plant.C.cols() << ") must be n x n, n x 2, 2 x n";
    throw std::invalid_argument(os.str());
  }
  if (realizations.size() != ctrls.size()) {
    throw std::invalid_argument("analyze: scheme " + std::string(to_string(params.scheme)) +
                                " has " + std::to_string(ctrls.size()) + " controllers but " +
                                std::to_string(realizations.size()) + " realisations were given");
  }
  if (!observers.empty() && observers.size() != ctrls.size()) {
    throw std::invalid_argument("analyze: scheme " + std::string(to_string(params.scheme)) +
                                " has " + std::to_string(ctrls.size()) + " controllers but " +
                                std::to_string(observers.size()) + " observer entries were given");
  }
  ClosedLoop L;
  L.plant_states = np;
  std::array<int, 2> pos{-1, -1};
  for (const SchemeController& c : ctrls) {
    for (const int mv : c.mvs) pos[static_cast<std::size_t>(mv)] = 0;
  }
  for (int j = 0; j < 2; ++j) {
    if (pos[static_cast<std::size_t>(j)] == 0) {
      pos[static_cast<std::size_t>(j)] = static_cast<int>(L.driven_mvs.size());
      L.driven_mvs.push_back(j);
    }
  }
  const auto nd = static_cast<Eigen::Index>(L.driven_mvs.size());
  Eigen::Index N = np;
  for (std::size_t c = 0; c < ctrls.size(); ++c) {
    const Realization& r = realizations[c];
    if (r.n_cv() != static_cast<Eigen::Index>(ctrls[c].cvs.size()) ||
        r.n_mv() != static_cast<Eigen::Index>(ctrls[c].mvs.size()) || r.A.cols() != r.order() ||
        r.B.rows() != r.order() || r.C.cols() != r.order()) {
      std::ostringstream os;
      os << "analyze: realisation of controller " << c << " of " << to_string(params.scheme)
         << " is " << r.n_cv() << " x " << r.n_mv() << " with " << r.order()
         << " states; the controller has " << ctrls[c].cvs.size() << " CVs and "
         << ctrls[c].mvs.size() << " MVs";
      throw std::invalid_argument(os.str());
    }
    L.model_offset.push_back(N);
    N += r.order();
  }
  for (std::size_t c = 0; c < ctrls.size(); ++c) {
    const DisturbanceObserver* o = observer_of(observers, c);
    if (o == nullptr) {
      L.observer_offset.push_back(-1);
      continue;
    }
    if (observers[c].observed_cvs.size() != ctrls[c].cvs.size()) {
      throw std::invalid_argument("analyze: observer of controller " + std::to_string(c) +
                                  " maps " + std::to_string(observers[c].observed_cvs.size()) +
                                  " CVs, the controller has " +
                                  std::to_string(ctrls[c].cvs.size()));
    }
    L.observer_offset.push_back(N);
    N += o->augmented_a().rows();
  }
  L.u_offset = N;
  N += nd;

  // u(t) = U X + V y_sp over the driven MVs: u_prev plus each controller's first moves.
  Eigen::MatrixXd U = Eigen::MatrixXd::Zero(nd, N);
  Eigen::MatrixXd V = Eigen::MatrixXd::Zero(nd, 2);
  U.middleCols(L.u_offset, nd).setIdentity();
  for (std::size_t c = 0; c < ctrls.size(); ++c) {
    const SchemeController& ctrl = ctrls[c];
    const DmcModel& dm = dms[c];
    const Realization& r = realizations[c];
    const Eigen::Index n = r.order();
    const auto p = static_cast<Eigen::Index>(ctrl.cvs.size());
    const auto m = static_cast<Eigen::Index>(ctrl.mvs.size());
    const Eigen::Index rows = dm.rows();
    Eigen::MatrixXd Psi(rows, n), Gb(rows, m);
    Eigen::MatrixXd E = Eigen::MatrixXd::Zero(rows, p);
    Eigen::MatrixXd Phi = Eigen::MatrixXd::Zero(rows, p);
    for (int i = 0; i < dm.n_cv(); ++i) {
      const CvSpec& cv = dm.cv(i);
      Eigen::RowVectorXd CAk = r.C.row(i);               // Ch_i Ah^k
      Eigen::MatrixXd Xs = Eigen::MatrixXd::Zero(n, m);  // Gamma_k Bh
      for (int k = 1; k <= cv.prediction_horizon; ++k) {
        const Eigen::Index row = dm.row_offset(i) + k - 1;
        CAk = CAk * r.A;
        Xs = r.A * Xs + r.B;
        Psi.row(row) = CAk;
        Gb.row(row) = r.C.row(i) * Xs;
        E(row, i) = 1.0;
        Phi(row, i) = pdt_value(cv.pdt_shape, cv.pdt_alpha, k, 1.0, 0.0);
      }
    }
    Eigen::MatrixXd Sc = Eigen::MatrixXd::Zero(p, 2);  // controller CVs from plant outputs
    for (Eigen::Index i = 0; i < p; ++i) Sc(i, ctrl.cvs[static_cast<std::size_t>(i)]) = 1.0;
    Eigen::MatrixXd Tc = Eigen::MatrixXd::Zero(m, nd);  // controller MVs from u_prev
    for (Eigen::Index j = 0; j < m; ++j) {
      Tc(j, pos[static_cast<std::size_t>(ctrl.mvs[static_cast<std::size_t>(j)])]) = 1.0;
    }
    const Eigen::MatrixXd& K1 = dm.first_move_gain();
    const Eigen::MatrixXd Gx = K1 * (Phi - E) * Sc * plant.C;
    const Eigen::MatrixXd Gh = -K1 * (Psi - E * r.C);
    const Eigen::MatrixXd Gu = -K1 * Gb * Tc;
    const Eigen::MatrixXd Gsp = K1 * (Eigen::MatrixXd::Ones(rows, p) - Phi).cwiseProduct(E) * Sc;
    const Eigen::MatrixXd TcT = Tc.transpose();
    U.leftCols(np) += TcT * Gx;
    U.middleCols(L.model_offset[c], n) += TcT * Gh;
    U.middleCols(L.u_offset, nd) += TcT * Gu;
    V += TcT * Gsp;
    if (const DisturbanceObserver* o = observer_of(observers, c)) {
      // x(t|t) = Kx x_o + M r with r = Ro X; the observed rows of f gain Delta x(t|t).
      const Eigen::MatrixXd& F = o->prediction_matrix();
      const Eigen::Index na = o->augmented_a().rows();
      const auto h1 = static_cast<Eigen::Index>(o->horizon()) + 1;
      Eigen::MatrixXd Ro = Eigen::MatrixXd::Zero(o->n_cv(), N);
      Eigen::MatrixXd Delta = Eigen::MatrixXd::Zero(rows, na);
      for (int i = 0; i < dm.n_cv(); ++i) {
        const int oi = observers[c].observed_cvs[static_cast<std::size_t>(i)];
        if (oi < 0) continue;
        Ro.row(oi).head(np) = plant.C.row(ctrl.cvs[static_cast<std::size_t>(i)]);
        Ro.row(oi).segment(L.model_offset[c], n) = -r.C.row(i);
        for (int k = 1; k <= dm.cv(i).prediction_horizon; ++k) {
          Delta.row(dm.row_offset(i) + k - 1) = F.row(oi * h1 + k) - F.row(oi * h1);
        }
      }
      const Eigen::MatrixXd Kx = Eigen::MatrixXd::Identity(na, na) - o->gain() * o->augmented_c();
      const Eigen::MatrixXd KD = TcT * K1 * Delta;
      U -= KD * o->gain() * Ro;
      U.middleCols(L.observer_offset[c], na) -= KD * Kx;
    }
  }

  // X+ = A0 X + Bu u.
  Eigen::MatrixXd A0 = Eigen::MatrixXd::Zero(N, N);
  Eigen::MatrixXd Bu = Eigen::MatrixXd::Zero(N, nd);
  A0.topLeftCorner(np, np) = plant.A;
  for (Eigen::Index d = 0; d < nd; ++d) {
    Bu.block(0, d, np, 1) = plant.B.col(L.driven_mvs[static_cast<std::size_t>(d)]);
  }
  for (std::size_t c = 0; c < ctrls.size(); ++c) {
    const Realization& r = realizations[c];
    A0.block(L.model_offset[c], L.model_offset[c], r.order(), r.order()) = r.A;
    for (std::size_t j = 0; j < ctrls[c].mvs.size(); ++j) {
      Bu.block(L.model_offset[c], pos[static_cast<std::size_t>(ctrls[c].mvs[j])], r.order(), 1) =
          r.B.col(static_cast<Eigen::Index>(j));
    }
  }
  for (std::size_t c = 0; c < ctrls.size(); ++c) {
    const DisturbanceObserver* o = observer_of(observers, c);
    if (o == nullptr) continue;
    // x_o+ = Aa x(t|t): the known moves are already in the profile, so u does not drive it.
    const Eigen::MatrixXd& Aa = o->augmented_a();
    const Eigen::Index na = Aa.rows();
    const Eigen::Index n = realizations[c].order();
    const Eigen::Index off = L.observer_offset[c];
    const Eigen::MatrixXd AM = Aa * o->gain();
    A0.block(off, off, na, na) = Aa - AM * o->augmented_c();
    for (std::size_t i = 0; i < ctrls[c].cvs.size(); ++i) {
      const int oi = observers[c].observed_cvs[i];
      if (oi < 0) continue;
      A0.block(off, 0, na, np) += AM.col(oi) * plant.C.row(ctrls[c].cvs[i]);
      A0.block(off, L.model_offset[c], na, n) -=
          AM.col(oi) * realizations[c].C.row(static_cast<Eigen::Index>(i));
    }
  }
  Bu.bottomRows(nd).setIdentity();
  L.A = A0 + Bu * U;
  L.B = Bu * V;
  L.Cy = Eigen::MatrixXd::Zero(2, N);
  L.Cy.leftCols(np) = plant.C;
  L.Cu = Eigen::MatrixXd::Zero(2, N);
  L.Du = Eigen::MatrixXd::Zero(2, 2);
  for (Eigen::Index d = 0; d < nd; ++d) {
    L.Cu.row(L.driven_mvs[static_cast<std::size_t>(d)]) = U.row(d);
    L.Du.row(L.driven_mvs[static_cast<std::size_t>(d)]) = V.row(d);
  }
  return L;
}

/// analyze on the scheme's DmcModels, built once by the caller.
AnalysisResult analyze_models(const ControllerParams& params, const std::vector<DmcModel>& dms,
                              double ts_s, const DiscretePlant& plant,
                              std::vector<Realization> realizations,
                              const ObserverSetup& observer) {
  AnalysisResult res;
  const std::vector<SchemeController> ctrls = scheme_controllers(params.scheme);
  std::vector<ControllerObserver> observers;
  if (params.correction == Correction::kObserver) {
    for (std::size_t c = 0; c < ctrls.size(); ++c) {
      observers.push_back(make_controller_observer(params, ctrls[c], dms[c], ts_s, observer));
      if (const DisturbanceObserver* o = observers.back().observer.get()) {
        ++res.observers;
        res.estimator_spectral_radius =
            std::max(res.estimator_spectral_radius, o->estimator_spectral_radius());
      }
    }
  }
  res.loop = closed_loop(params, dms, plant, realizations, observers);
  const ClosedLoop& L = res.loop;
  const Eigen::Index N = L.A.rows();
  const Eigen::Index np = L.plant_states;
  res.poles = sorted_eigenvalues(L.A);

  // Nominal loop on e = x - sum_c M_c xh_c = 0 (observer estimates and u_prev free).
  const Eigen::Index nr = N - np;
  Eigen::MatrixXd T = Eigen::MatrixXd::Zero(N, nr);
  T.bottomRows(nr).setIdentity();
  res.embedding_residual = 0.0;
  for (std::size_t c = 0; c < ctrls.size(); ++c) {
    Eigen::MatrixXd M;
    res.embedding_residual =
        std::max(res.embedding_residual, embed(plant, realizations[c], ctrls[c], M));
    T.block(0, L.model_offset[c] - np, np, M.cols()) = M;
  }
  res.exact_models = res.embedding_residual < kEmbeddingTolerance;

  // The model integrator states: exact eigenvectors with eigenvalue 1 (rigid-body offset).
  // Without an observer each is a unit column of Acl; with one, the observer integrator with
  // the same output absorbs the offset of r, and the vector carries that state too.
  const double scale = std::max(1.0, L.A.cwiseAbs().maxCoeff());
  std::vector<Eigen::VectorXd> offsets;
  for (std::size_t c = 0; c < realizations.size(); ++c) {
    const Realization& r = realizations[c];
    const DisturbanceObserver* o = observer_of(observers, c);
    // Integrator states of the observer's z: unit columns of its augmented A.
    std::vector<Eigen::Index> obs_int;
    if (o != nullptr) {
      const Eigen::MatrixXd& Aa = o->augmented_a();
      const Eigen::Index nz = Aa.rows() - (o->has_disturbance() ? 1 : 0);
      for (Eigen::Index j = 0; j < nz; ++j) {
        Eigen::VectorXd d = Aa.col(j);
        d(j) -= 1.0;
        if (d.cwiseAbs().maxCoeff() <= kUnitColumnTolerance * scale) obs_int.push_back(j);
      }
    }
    for (Eigen::Index q = r.era_order(); q < r.order(); ++q) {
      Eigen::VectorXd v = Eigen::VectorXd::Zero(N);
      v(L.model_offset[c] + q) = 1.0;
      if (o != nullptr && !obs_int.empty()) {
        // Ca_int alpha = dr / d xh_q, so that the innovation r - Ca x_o does not change.
        const Eigen::MatrixXd& Ca = o->augmented_c();
        Eigen::MatrixXd Ci(Ca.rows(), static_cast<Eigen::Index>(obs_int.size()));
        for (std::size_t j = 0; j < obs_int.size(); ++j) {
          Ci.col(static_cast<Eigen::Index>(j)) = Ca.col(obs_int[j]);
        }
        Eigen::VectorXd dr = Eigen::VectorXd::Zero(Ca.rows());
        for (std::size_t i = 0; i < ctrls[c].cvs.size(); ++i) {
          const int oi = observers[c].observed_cvs[i];
          if (oi >= 0) dr(oi) = -r.C(static_cast<Eigen::Index>(i), q);
        }
        const Eigen::VectorXd alpha = Ci.colPivHouseholderQr().solve(dr);
        for (std::size_t j = 0; j < obs_int.size(); ++j) {
          v(L.observer_offset[c] + obs_int[j]) = alpha(static_cast<Eigen::Index>(j));
        }
      }
      // Only a verified eigenvector is taken out.
      if ((L.A * v - v).cwiseAbs().maxCoeff() <= kUnitColumnTolerance * scale * v.norm()) {
        offsets.push_back(v);
        res.marginal_poles.push_back(
            {std::complex<double>(1.0, 0.0), offset_cause(ctrls[c], c, o != nullptr)});
      }
    }
  }
  // span(V) is invariant (A V = V), so with Q = [Q1 Q2] orthonormal and range(Q1) = span(V),
  // Q^T A Q is block upper triangular and Q2^T A Q2 holds the rest of the spectrum. For a unit
  // vector e_q this is deleting row and column q.
  if (offsets.empty()) {
    res.counted_poles = res.poles;
  } else {
    Eigen::MatrixXd Vm(N, static_cast<Eigen::Index>(offsets.size()));
    for (std::size_t j = 0; j < offsets.size(); ++j) {
      Vm.col(static_cast<Eigen::Index>(j)) = offsets[j];
    }
    const Eigen::HouseholderQR<Eigen::MatrixXd> qr(Vm);
    const Eigen::MatrixXd Q = qr.householderQ();
    const Eigen::MatrixXd Q2 = Q.rightCols(N - Vm.cols());
    res.counted_poles = sorted_eigenvalues(Q2.transpose() * L.A * Q2);
  }
  // Every pole is either counted or marginal, so the radius covers the whole loop.
  res.spectral_radius = spectral_radius_of(res.counted_poles);
  res.stable = res.spectral_radius < 1.0 - kStabilityMargin;

  // The tip row of the plant (the vibration sensor if none is given).
  const Eigen::RowVectorXd tip = plant.tip.size() == np ? plant.tip : plant.C.row(1);
  const Eigen::VectorXd b_sp = L.B.col(0);  // the V_theta setpoint step
  if (res.exact_models) {
    // The nominal loop in the reduced coordinates z (x = T_top z): e = 0 stays 0 under the
    // setpoint, so the tip's response lives there entirely.
    const Eigen::MatrixXd Ared = L.A.bottomRows(nr) * T;
    res.nominal_poles = sorted_eigenvalues(Ared);
    res.vibration = least_damped(res.nominal_poles, ts_s);
    res.dominant_vibration = dominant_vibration(Ared, b_sp.tail(nr), tip * T.topRows(np), ts_s);
  } else {
    res.nominal_poles = res.poles;
    res.vibration = least_damped(res.counted_poles, ts_s);
    Eigen::RowVectorXd tip_x = Eigen::RowVectorXd::Zero(N);
    tip_x.head(np) = tip;
    res.dominant_vibration = dominant_vibration(L.A, b_sp, tip_x, ts_s);
  }
  res.realizations = std::move(realizations);
  return res;
}

}  // namespace

ClosedLoop build_closed_loop(const ControllerParams& params, const PlantStepModels& models,
                             double ts_s, const DiscretePlant& plant,
                             const std::vector<Realization>& realizations,
                             const std::vector<ControllerObserver>& observers) {
  return closed_loop(params, build_scheme_models(params, models, ts_s), plant, realizations,
                     observers);
}

AnalysisResult analyze(const ControllerParams& params, const PlantStepModels& models, double ts_s,
                       const DiscretePlant& plant, const RealizationOptions& options,
                       const ObserverSetup& observer) {
  const std::vector<DmcModel> dms = build_scheme_models(params, models, ts_s);
  std::vector<Realization> rs;
  rs.reserve(dms.size());
  for (const DmcModel& dm : dms) rs.push_back(realize(dm, ts_s, options));
  return analyze_models(params, dms, ts_s, plant, std::move(rs), observer);
}

AnalysisResult analyze(const ControllerParams& params, const PlantStepModels& models, double ts_s,
                       const DiscretePlant& plant, std::vector<Realization> realizations,
                       const ObserverSetup& observer) {
  return analyze_models(params, build_scheme_models(params, models, ts_s), ts_s, plant,
                        std::move(realizations), observer);
}

}  // namespace flexctl::mpc
