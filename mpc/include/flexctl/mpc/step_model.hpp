#pragma once

/// @file
/// Step-response models: the coefficients a_1..a_Nm of one (CV, MV) pair, as identified on the
/// rig or computed from the exact plant, with the tail rule DMC needs beyond Nm.

#include <Eigen/Core>
#include <array>

namespace flexctl::mpc {

/// Step response of one CV to a unit step of one MV, sampled at Ts.
///
/// `a(k)` for k = 1..Nm are the stored coefficients; beyond Nm an integrating CV continues with
/// constant slope a_Nm + l (a_Nm - a_{Nm-1}), a self-regulating one holds a_Nm.
class StepModel {
 public:
  StepModel() = default;
  /// @throws std::invalid_argument if fewer than 2 coefficients or any is not finite.
  StepModel(Eigen::VectorXd coefficients, bool integrating);

  /// Nm, the number of stored coefficients.
  [[nodiscard]] Eigen::Index length() const noexcept { return a_.size(); }
  [[nodiscard]] bool integrating() const noexcept { return integrating_; }
  /// Stored coefficients a_1..a_Nm [CV units per MV unit].
  [[nodiscard]] const Eigen::VectorXd& coefficients() const noexcept { return a_; }
  /// a_k for any k >= 1 (k > Nm by the tail rule); a_0 = 0. @note Real-time safe.
  [[nodiscard]] double a(Eigen::Index k) const noexcept;
  /// Final slope a_Nm - a_{Nm-1} of an integrating model, 0 otherwise.
  [[nodiscard]] double slope() const noexcept;

 private:
  Eigen::VectorXd a_;
  bool integrating_ = false;
};

/// The four pairs of the two-by-two plant, [cv][mv]: cv 0 = V_theta, 1 = vibration; mv 0 = v_m,
/// 1 = v_p. All share one Ts and Nm.
struct PlantStepModels {
  std::array<std::array<StepModel, 2>, 2> pair;
  double ts_s = 0.01;  ///< sample time the coefficients were taken at [s]
  /// Identified (noisy) rather than the exact plant's: a realisation of them needs
  /// kIdentifiedRelativeThreshold instead of the exact models' default.
  bool identified = false;
  /// Identified models: per pair [cv][mv], the standard deviation of each coefficient's
  /// estimation error, Nm values [CV units per MV unit]; empty when unknown (and for exact
  /// models).
  std::array<std::array<Eigen::VectorXd, 2>, 2> coefficient_sigma;
};

}  // namespace flexctl::mpc
