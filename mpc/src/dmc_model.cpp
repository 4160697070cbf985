#include "flexctl/mpc/dmc_model.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>

namespace flexctl::mpc {

double pdt_alpha(double ts_s, double tau_s) noexcept {
  if (!(tau_s > 0.0)) return 0.0;
  return std::exp(-ts_s / tau_s);
}

double pdt_value(PdtShape shape, double alpha, int k, double y, double y_sp) noexcept {
  if (alpha <= 0.0) return y_sp;
  const double ak = std::pow(alpha, k);
  switch (shape) {
    case PdtShape::kFirstOrder:
      return ak * y + (1.0 - ak) * y_sp;
    case PdtShape::kCriticallyDamped: {
      // Critically damped second order from y at rest: y_sp + (y - y_sp)(1 + k Ts/tau) e^{-k
      // Ts/tau}, with k Ts / tau = -k ln(alpha).
      const double x = -static_cast<double>(k) * std::log(alpha);
      return y_sp + (y - y_sp) * (1.0 + x) * ak;
    }
  }
  return y_sp;
}

Eigen::MatrixXd build_dynamic_matrix(const StepModel& model, int P, int nu) {
  if (P < 1 || nu < 1) {
    throw std::invalid_argument("dynamic matrix needs P >= 1 and nu >= 1, got P = " +
                                std::to_string(P) + ", nu = " + std::to_string(nu));
  }
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(P, nu);
  for (int m = 0; m < nu; ++m) {
    for (int k = m; k < P; ++k) A(k, m) = model.a(k - m + 1);
  }
  return A;
}

DmcModel::DmcModel(std::vector<CvSpec> cvs, std::vector<MvSpec> mvs)
    : cvs_(std::move(cvs)), mvs_(std::move(mvs)) {
  if (cvs_.empty() || mvs_.empty()) {
    throw std::invalid_argument("DMC model needs at least one CV and one MV");
  }
  model_length_ = cvs_.front().models.empty() ? 0 : cvs_.front().models.front().length();
  Eigen::Index rows = 0;
  Eigen::Index cols = 0;
  int max_p = 0;
  for (std::size_t i = 0; i < cvs_.size(); ++i) {
    const CvSpec& cv = cvs_[i];
    const std::string name = "CV " + std::to_string(i);
    if (cv.models.size() != mvs_.size()) {
      throw std::invalid_argument(name + " has " + std::to_string(cv.models.size()) +
                                  " step models for " + std::to_string(mvs_.size()) + " MVs");
    }
    for (const StepModel& m : cv.models) {
      if (m.length() != model_length_) {
        throw std::invalid_argument(name + ": step models differ in length (" +
                                    std::to_string(m.length()) + " vs " +
                                    std::to_string(model_length_) + ")");
      }
    }
    if (cv.prediction_horizon < 1 || cv.prediction_horizon > model_length_) {
      throw std::invalid_argument(name + ": prediction horizon " +
                                  std::to_string(cv.prediction_horizon) + " must be in [1, " +
                                  std::to_string(model_length_) + "] (the model length)");
    }
    if (!(cv.weight >= 0.0) || !std::isfinite(cv.weight)) {
      throw std::invalid_argument(name + ": weight " + std::to_string(cv.weight) +
                                  " must be finite and >= 0");
    }
    if (!(cv.pdt_alpha >= 0.0 && cv.pdt_alpha < 1.0)) {
      throw std::invalid_argument(name + ": PDT alpha " + std::to_string(cv.pdt_alpha) +
                                  " must be in [0, 1)");
    }
    row_offset_.push_back(rows);
    rows += cv.prediction_horizon;
    max_p = std::max(max_p, cv.prediction_horizon);
  }
  for (std::size_t j = 0; j < mvs_.size(); ++j) {
    const MvSpec& mv = mvs_[j];
    if (mv.move_horizon < 1 || mv.move_horizon > max_p) {
      throw std::invalid_argument("MV " + std::to_string(j) + ": move horizon " +
                                  std::to_string(mv.move_horizon) + " must be in [1, " +
                                  std::to_string(max_p) + "] (the longest prediction horizon)");
    }
    if (!(mv.lambda >= 0.0) || !std::isfinite(mv.lambda)) {
      throw std::invalid_argument("MV " + std::to_string(j) + ": move suppression " +
                                  std::to_string(mv.lambda) + " must be finite and >= 0");
    }
    col_offset_.push_back(cols);
    cols += mv.move_horizon;
  }

  A_ = Eigen::MatrixXd::Zero(rows, cols);
  q_.resize(rows);
  r_.resize(cols);
  for (std::size_t i = 0; i < cvs_.size(); ++i) {
    const CvSpec& cv = cvs_[i];
    q_.segment(row_offset_[i], cv.prediction_horizon).setConstant(cv.weight);
    for (std::size_t j = 0; j < mvs_.size(); ++j) {
      A_.block(row_offset_[i], col_offset_[j], cv.prediction_horizon, mvs_[j].move_horizon) =
          build_dynamic_matrix(cv.models[j], cv.prediction_horizon, mvs_[j].move_horizon);
      Eigen::VectorXd p(model_length_ + 1);
      p(0) = 0.0;
      p.tail(model_length_) = cv.models[j].coefficients();
      padded_.push_back(std::move(p));
      slopes_.push_back(cv.models[j].slope());
    }
  }
  for (std::size_t j = 0; j < mvs_.size(); ++j) {
    r_.segment(col_offset_[j], mvs_[j].move_horizon).setConstant(mvs_[j].lambda);
  }

  const Eigen::MatrixXd AtQ = A_.transpose() * q_.asDiagonal();
  H_ = AtQ * A_;
  H_.diagonal() += r_;
  ldlt_.compute(H_);
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(H_, Eigen::EigenvaluesOnly);
  const double lmin = eig.eigenvalues().minCoeff();
  const double lmax = eig.eigenvalues().maxCoeff();
  if (ldlt_.info() != Eigen::Success || !(lmin > 0.0)) {
    throw std::invalid_argument(
        "DMC Hessian A^T Q A + R is not positive definite (smallest eigenvalue " +
        std::to_string(lmin) + "): raise the move suppression or check the step models");
  }
  condition_ = lmax / lmin;
  lambda_min_ = lmin;
  K_ = ldlt_.solve(AtQ);
  K1_.resize(n_mv(), rows);
  for (int j = 0; j < n_mv(); ++j) K1_.row(j) = K_.row(col_offset_[static_cast<std::size_t>(j)]);
}

}  // namespace flexctl::mpc
