#include "flexctl/mpc/observer.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

namespace flexctl::mpc {

namespace {

/// PBH rank test at z = 1 of the disturbance state: [Aa - I; Ca] loses rank (relative to its
/// largest singular value) when a constant w is invisible in every CV.
constexpr double kObservabilityTolerance = 1e-9;

/// The DARE residual accepted after convergence, relative to ||P||.
constexpr double kDareResidualTolerance = 1e-8;

/// The estimator must be stable by this margin: a Jordan block at z = 1 left without gain
/// splits into 1 +- sqrt(eps) numerically, and a radius within 1e-9 of 1 is useless anyway.
constexpr double kEstimatorMargin = 1e-9;

double spectral_radius(const Eigen::MatrixXd& A) {
  const Eigen::EigenSolver<Eigen::MatrixXd> es(A, false);
  return es.eigenvalues().cwiseAbs().maxCoeff();
}

/// Solves the filter DARE P = A P A^T - A P C^T (C P C^T + R)^-1 C P A^T + Q by the structured
/// doubling algorithm (Chu, Fan, Lin 2005) on the dual control problem (A^T, C^T). After k
/// steps it has the Riccati difference equation iterated 2^k times, so a lightly damped beam
/// mode (|p| = 0.999) needs about 15 steps where the plain iteration needs ~10^4.
Eigen::MatrixXd solve_filter_dare(const Eigen::MatrixXd& A, const Eigen::MatrixXd& C,
                                  const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R,
                                  int max_iterations, double tolerance, int& iterations) {
  const Eigen::Index n = A.rows();
  const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(n, n);
  Eigen::MatrixXd Ak = A.transpose();
  Eigen::MatrixXd Gk = C.transpose() * R.llt().solve(C);
  Eigen::MatrixXd Hk = Q;
  for (iterations = 1; iterations <= max_iterations; ++iterations) {
    const Eigen::PartialPivLU<Eigen::MatrixXd> lu(I + Gk * Hk);
    const Eigen::MatrixXd WA = lu.solve(Ak);  // (I + G H)^-1 A
    const Eigen::MatrixXd WG = lu.solve(Gk);  // (I + G H)^-1 G
    Eigen::MatrixXd H1 = Hk + Ak.transpose() * Hk * WA;
    Eigen::MatrixXd G1 = Gk + Ak * WG * Ak.transpose();
    Ak = Ak * WA;
    H1 = 0.5 * (H1 + H1.transpose()).eval();
    G1 = 0.5 * (G1 + G1.transpose()).eval();
    const double change = (H1 - Hk).norm();
    Hk = std::move(H1);
    Gk = std::move(G1);
    if (!Hk.allFinite()) break;
    if (change <= tolerance * Hk.norm()) return Hk;
  }
  std::ostringstream os;
  os << "observer: the Kalman filter DARE did not converge in " << max_iterations
     << " doubling steps (is every mode on the unit circle driven by process noise and "
        "observable?)";
  throw std::invalid_argument(os.str());
}

}  // namespace

double measurement_noise_v(double sensor_noise_v, double lsb_v) noexcept {
  return std::sqrt(sensor_noise_v * sensor_noise_v + lsb_v * lsb_v / 12.0);
}

DisturbanceObserver::DisturbanceObserver(const Realization& model, int horizon,
                                         const ObserverParams& params)
    : horizon_(horizon), n_z_(model.order()), C_(model.C) {
  const Eigen::Index n = model.order();
  const Eigen::Index p = model.n_cv();
  const Eigen::Index m = model.n_mv();
  std::ostringstream err;
  if (n == 0 || model.A.rows() != n || model.A.cols() != n || model.B.rows() != n ||
      model.C.cols() != n || p == 0 || m == 0) {
    err << "observer: realisation A (" << model.A.rows() << " x " << model.A.cols() << "), B ("
        << model.B.rows() << " x " << model.B.cols() << "), C (" << model.C.rows() << " x "
        << model.C.cols() << ") is empty or inconsistent";
  } else if (horizon < 1) {
    err << "observer: horizon (" << horizon << ") must be >= 1";
  } else if (params.disturbance_mv < -1 || params.disturbance_mv >= m) {
    err << "observer: disturbance_mv (" << params.disturbance_mv << ") must be -1 or in [0, "
        << m - 1 << "]";
  } else if (!(params.disturbance_noise_v >= 0.0) || !std::isfinite(params.disturbance_noise_v)) {
    err << "observer: disturbance_noise_v (" << params.disturbance_noise_v
        << ") must be finite and >= 0";
  } else if (!(params.input_noise_v >= 0.0) || !std::isfinite(params.input_noise_v)) {
    err << "observer: input_noise_v (" << params.input_noise_v << ") must be finite and >= 0";
  } else if (!params.sensor_noise_v.empty() &&
             static_cast<Eigen::Index>(params.sensor_noise_v.size()) != p) {
    err << "observer: sensor_noise_v has " << params.sensor_noise_v.size() << " entries for " << p
        << " CVs";
  } else if (!(params.adc_lsb_v >= 0.0) || !std::isfinite(params.adc_lsb_v)) {
    err << "observer: adc_lsb_v (" << params.adc_lsb_v << ") must be finite and >= 0";
  } else if (params.max_iterations < 1 || !(params.tolerance > 0.0)) {
    err << "observer: max_iterations (" << params.max_iterations << ") must be >= 1 and tolerance ("
        << params.tolerance << ") > 0";
  }
  if (!err.str().empty()) throw std::invalid_argument(err.str());

  Eigen::MatrixXd R = Eigen::MatrixXd::Zero(p, p);
  for (Eigen::Index i = 0; i < p; ++i) {
    const double s = params.sensor_noise_v.empty()
                         ? kDefaultSensorNoiseV
                         : params.sensor_noise_v[static_cast<std::size_t>(i)];
    if (!(s >= 0.0) || !std::isfinite(s)) {
      std::ostringstream os;
      os << "observer: sensor_noise_v[" << i << "] (" << s << ") must be finite and >= 0";
      throw std::invalid_argument(os.str());
    }
    const double sigma = measurement_noise_v(s, params.adc_lsb_v);
    if (!(sigma > 0.0)) {
      std::ostringstream os;
      os << "observer: CV " << i
         << " has zero measurement noise (sensor_noise_v and adc_lsb_v both 0): the Kalman gain "
            "would be singular";
      throw std::invalid_argument(os.str());
    }
    R(i, i) = sigma * sigma;
  }

  // Augment with w if asked and observable.
  has_w_ = params.disturbance_mv >= 0;
  if (has_w_) {
    Eigen::MatrixXd pbh = Eigen::MatrixXd::Zero(n + 1 + p, n + 1);
    pbh.topLeftCorner(n, n) = model.A - Eigen::MatrixXd::Identity(n, n);
    pbh.block(0, n, n, 1) = model.B.col(params.disturbance_mv);
    pbh.bottomLeftCorner(p, n) = model.C;
    const Eigen::JacobiSVD<Eigen::MatrixXd> svd(pbh);
    const Eigen::VectorXd& s = svd.singularValues();
    const double ratio = s(0) > 0.0 ? s(s.size() - 1) / s(0) : 0.0;
    if (ratio < kObservabilityTolerance) {
      if (params.require_disturbance) {
        std::ostringstream os;
        os << "observer: an input disturbance on MV " << params.disturbance_mv
           << " is not observable from the CVs (PBH test at z = 1: sigma_min / sigma_max = "
           << ratio << " < " << kObservabilityTolerance << "; its DC gain into every CV is zero)";
        throw std::invalid_argument(os.str());
      }
      has_w_ = false;
    }
  }
  const Eigen::Index na = n + (has_w_ ? 1 : 0);
  Aa_ = Eigen::MatrixXd::Zero(na, na);
  Aa_.topLeftCorner(n, n) = model.A;
  Ca_ = Eigen::MatrixXd::Zero(p, na);
  Ca_.leftCols(n) = model.C;
  Eigen::MatrixXd Q = Eigen::MatrixXd::Zero(na, na);
  Q.topLeftCorner(n, n) =
      params.input_noise_v * params.input_noise_v * model.B * model.B.transpose();
  if (has_w_) {
    Aa_.block(0, n, n, 1) = model.B.col(params.disturbance_mv);
    Aa_(n, n) = 1.0;
    Q(n, n) = params.disturbance_noise_v * params.disturbance_noise_v;
  }

  P_ = solve_filter_dare(Aa_, Ca_, Q, R, params.max_iterations, params.tolerance, dare_iterations_);
  const Eigen::MatrixXd S = Ca_ * P_ * Ca_.transpose() + R;
  const Eigen::MatrixXd PCt = P_ * Ca_.transpose();
  const Eigen::MatrixXd residual = Aa_ * P_ * Aa_.transpose() -
                                   Aa_ * PCt * S.llt().solve(PCt.transpose()) * Aa_.transpose() +
                                   Q - P_;
  const double rel = residual.norm() / std::max(P_.norm(), std::numeric_limits<double>::min());
  if (!(rel < kDareResidualTolerance)) {
    std::ostringstream os;
    os << "observer: DARE solution has relative residual " << rel << " (> "
       << kDareResidualTolerance << ") after " << dare_iterations_ << " doubling steps";
    throw std::invalid_argument(os.str());
  }
  M_ = S.llt().solve(PCt.transpose()).transpose();
  const Eigen::MatrixXd L = Aa_ * M_;
  estimator_radius_ = spectral_radius(Aa_ - L * Ca_);
  if (!(estimator_radius_ < 1.0 - kEstimatorMargin)) {
    std::ostringstream os;
    os << "observer: estimator A - L C is not stable (spectral radius " << estimator_radius_
       << "): a mode on or outside the unit circle is not driven by process noise";
    throw std::invalid_argument(os.str());
  }

  // Prediction rows [C_i A^k, C_i Gamma_k B_m] for k = 0..horizon.
  F_ = Eigen::MatrixXd::Zero(p * (horizon_ + 1), na);
  Eigen::MatrixXd CAk = model.C;                      // C A^k
  Eigen::MatrixXd CGk = Eigen::MatrixXd::Zero(p, n);  // C Gamma_k
  for (int k = 0; k <= horizon_; ++k) {
    for (Eigen::Index i = 0; i < p; ++i) {
      const Eigen::Index row = i * (horizon_ + 1) + k;
      F_.block(row, 0, 1, n) = CAk.row(i);
      if (has_w_) F_(row, n) = CGk.row(i).dot(model.B.col(params.disturbance_mv));
    }
    CGk += CAk;
    CAk = CAk * model.A;
  }

  x_ = Eigen::VectorXd::Zero(na);
  pred_ = Eigen::VectorXd::Zero(F_.rows());
  next_ = Eigen::VectorXd::Zero(na);
  innovation_ = Eigen::VectorXd::Zero(p);
}

void DisturbanceObserver::reset() noexcept {
  x_.setZero();
  pred_.setZero();
  innovation_.setZero();
}

bool DisturbanceObserver::update(const Eigen::Ref<const Eigen::VectorXd>& r) noexcept {
  if (!r.allFinite()) return false;
  innovation_ = r;
  innovation_.noalias() -= Ca_ * x_;
  x_.noalias() += M_ * innovation_;
  pred_.noalias() = F_ * x_;
  return true;
}

double DisturbanceObserver::correction(int i, int k) const noexcept {
  if (i < 0 || i >= n_cv() || k < 0 || k > horizon_) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  return pred_(static_cast<Eigen::Index>(i) * (horizon_ + 1) + k);
}

void DisturbanceObserver::advance() noexcept {
  next_.noalias() = Aa_ * x_;
  x_.swap(next_);
}

}  // namespace flexctl::mpc
