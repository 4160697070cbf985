#pragma once

// Step models and DMC models for the mpc tests: damped second-order responses (optionally
// integrating) drawn at random, and a DmcModel on them with Q_i = 1 + i.

#include <Eigen/Core>
#include <cmath>
#include <random>
#include <vector>

#include "flexctl/mpc/dmc_model.hpp"
#include "flexctl/mpc/step_model.hpp"

namespace flexctl::mpc {

/// Step response of a damped second-order system (gain g, natural frequency w rad/sample,
/// damping z), optionally in series with an integrator; Nm samples.
inline StepModel second_order(double g, double w, double z, Eigen::Index nm, bool integrating) {
  Eigen::VectorXd a(nm);
  const double wd = w * std::sqrt(1.0 - z * z);
  double integral = 0.0;
  for (Eigen::Index k = 1; k <= nm; ++k) {
    const double t = static_cast<double>(k);
    const double s =
        g * (1.0 - std::exp(-z * w * t) * (std::cos(wd * t) + z * w / wd * std::sin(wd * t)));
    integral += s;
    a(k - 1) = integrating ? integral : s;
  }
  return StepModel(a, integrating);
}

/// Random but well-posed step models: one per (CV, MV), the first CV integrating on MV 0.
inline std::vector<std::vector<StepModel>> random_models(std::mt19937& rng, int n_cv, int n_mv,
                                                         Eigen::Index nm,
                                                         double min_damping = 0.02) {
  std::uniform_real_distribution<double> gain(0.2, 2.0), w(0.1, 0.8), z(min_damping, 0.7);
  std::vector<std::vector<StepModel>> m(static_cast<std::size_t>(n_cv));
  for (int i = 0; i < n_cv; ++i) {
    for (int j = 0; j < n_mv; ++j) {
      const bool integ = (i == 0 && j == 0);
      // Off-diagonal pairs weaker than the diagonal, as on the rig (A12 is almost zero).
      const double scale = (integ ? 0.05 : 1.0) * (i == j ? 1.0 : 0.3);
      m[static_cast<std::size_t>(i)].push_back(
          second_order(gain(rng) * scale, w(rng), z(rng), nm, integ));
    }
  }
  return m;
}

inline DmcModel make_model(const std::vector<std::vector<StepModel>>& models,
                           const std::vector<int>& P, const std::vector<int>& nu, double lambda,
                           double alpha = 0.0) {
  std::vector<CvSpec> cvs;
  for (std::size_t i = 0; i < models.size(); ++i) {
    CvSpec s;
    s.models = models[i];
    s.prediction_horizon = P[i];
    s.weight = 1.0 + static_cast<double>(i);
    s.pdt_alpha = alpha;
    cvs.push_back(s);
  }
  std::vector<MvSpec> mvs;
  for (const int n : nu) mvs.push_back(MvSpec{n, lambda});
  return DmcModel(std::move(cvs), std::move(mvs));
}

}  // namespace flexctl::mpc
