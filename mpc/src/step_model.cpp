#include "flexctl/mpc/step_model.hpp"

#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>

namespace flexctl::mpc {

StepModel::StepModel(Eigen::VectorXd coefficients, bool integrating)
    : a_(std::move(coefficients)), integrating_(integrating) {
  if (a_.size() < 2) {
    throw std::invalid_argument("step model needs at least 2 coefficients, got " +
                                std::to_string(a_.size()));
  }
  for (Eigen::Index k = 0; k < a_.size(); ++k) {
    if (!std::isfinite(a_(k))) {
      throw std::invalid_argument("step model coefficient a_" + std::to_string(k + 1) +
                                  " is not finite");
    }
  }
}

double StepModel::a(Eigen::Index k) const noexcept {
  if (k <= 0) return 0.0;
  const Eigen::Index n = a_.size();
  if (k <= n) return a_(k - 1);
  return a_(n - 1) + static_cast<double>(k - n) * slope();
}

double StepModel::slope() const noexcept {
  const Eigen::Index n = a_.size();
  return integrating_ ? a_(n - 1) - a_(n - 2) : 0.0;
}

}  // namespace flexctl::mpc
