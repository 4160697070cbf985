#pragma once

/// @file
/// Assumed-modes model of the flexible one-link manipulator (Hassan et al. 2007, Eqs. 1-24):
/// generalised coordinates [theta, q_1..q_N], clamped-free mode shapes, hub-beam coupling,
/// PZT actuator films, PVDF or strain-gauge vibration sensor. Built once, immutable afterwards.

#include <Eigen/Core>
#include <vector>

#include "flexctl/hal/plant_params.hpp"

namespace flexctl::hal {

/// Inputs of the plant, column order of B.
enum PlantInput : int { kMotorInput = 0, kPztInput = 1 };
/// Outputs of the plant, row order of C.
enum PlantOutput : int { kThetaOutput = 0, kVibrationOutput = 1 };

/// The linear plant x' = A x + B u, y = C x with x = [q; q'] (n = 2 (N + 1)), u = [v_m; v_p]
/// in actuator volts, y = [V_theta; V_vib] in sensor volts.
///
/// Construction validates the parameters and throws std::invalid_argument with the name and value
/// of the offending one. Not real-time safe (allocates); all accessors are const and cheap.
class BeamModel {
 public:
  explicit BeamModel(const PlantParams& params);

  [[nodiscard]] const PlantParams& params() const noexcept { return params_; }
  [[nodiscard]] int n_modes() const noexcept { return params_.modes; }
  /// n = 2 (N + 1).
  [[nodiscard]] Eigen::Index n_states() const noexcept { return A_.rows(); }

  /// Mass matrix M (Eq. 7), (N+1) x (N+1) [kg m^2 | kg m | kg].
  [[nodiscard]] const Eigen::MatrixXd& mass() const noexcept { return M_; }
  /// Total stiffness K_s + K_P (Eqs. 8, 16), (N+1) x (N+1).
  [[nodiscard]] const Eigen::MatrixXd& stiffness() const noexcept { return K_; }
  /// Damping H (Eq. 9), (N+1) x (N+1).
  [[nodiscard]] const Eigen::MatrixXd& damping() const noexcept { return H_; }
  /// PZT passive stiffness K_P over the elastic coordinates, N x N (Eq. 12 summed over films).
  [[nodiscard]] const Eigen::MatrixXd& pzt_stiffness() const noexcept { return KP_; }
  /// Generalised force per actuator volt, (N+1) x 2: column 0 = [k_u, 0..], column 1 = [0, f_P].
  [[nodiscard]] const Eigen::MatrixXd& force_matrix() const noexcept { return F_; }
  /// PZT modal force per volt f_P, N (Eq. 14 summed over films) [N / V in modal units].
  [[nodiscard]] Eigen::VectorXd pzt_force() const { return F_.col(kPztInput).tail(params_.modes); }
  /// Vibration sensor output per modal coordinate, N [V per modal unit] (W_V or the gauge row).
  [[nodiscard]] const Eigen::VectorXd& vibration_coefficients() const noexcept { return Wv_; }
  /// phi_i(L), N: tip elastic deflection per modal coordinate [m per modal unit].
  [[nodiscard]] const Eigen::VectorXd& tip_mode_values() const noexcept { return tip_; }

  /// State matrix A (Eq. 22), n x n.
  [[nodiscard]] const Eigen::MatrixXd& A() const noexcept { return A_; }
  /// Input matrix B (Eq. 23), n x 2 [per actuator volt].
  [[nodiscard]] const Eigen::MatrixXd& B() const noexcept { return B_; }
  /// Output matrix C (Eq. 24), 2 x n: rows V_theta [V], V_vib [V].
  [[nodiscard]] const Eigen::MatrixXd& C() const noexcept { return C_; }
  /// Row giving the elastic tip deflection w(L) [m] from x, 1 x n.
  [[nodiscard]] const Eigen::RowVectorXd& tip_row() const noexcept { return tip_row_; }

  /// Bare-beam cantilever (clamped-free) frequencies sqrt(Ks_ii / M_ii) / 2 pi, Ks the Eq. 8
  /// beam stiffness without the PZT films: the omega_i of Eq. 9 (damping_model cantilever), N [Hz].
  [[nodiscard]] std::vector<double> cantilever_frequencies_hz() const;
  /// Undamped coupled hub-beam frequencies of (M, K) without the rigid mode, N [Hz], ascending.
  [[nodiscard]] std::vector<double> coupled_frequencies_hz() const;

 private:
  PlantParams params_;
  Eigen::MatrixXd M_, K_, H_, KP_, F_, A_, B_, C_;
  Eigen::VectorXd Wv_, tip_;
  Eigen::VectorXd cantilever_omega_;  // sqrt(Ks_ii / M_ii), N [rad / s]
  Eigen::RowVectorXd tip_row_;
};

/// Zero-order-hold discretisation x+ = Ad x + Bd u over dt_s.
struct ZohPlant {
  Eigen::MatrixXd Ad;  ///< n x n
  Eigen::MatrixXd Bd;  ///< n x m
  double dt_s = 0.0;   ///< [s]
};

/// ZOH by the augmented matrix exponential expm([[A, B], [0, 0]] dt) (A may be singular).
/// @throws std::invalid_argument on dt_s <= 0 or mismatched shapes. Not real-time safe.
[[nodiscard]] ZohPlant discretise_zoh(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                                      double dt_s);

/// Exact ZOH unit-step responses of both outputs to one input from rest, sampled at
/// t = k ts_s for k = 1..n: n x 2 (column kThetaOutput [V / V], kVibrationOutput [V / V]).
[[nodiscard]] Eigen::MatrixXd step_responses(const BeamModel& model, PlantInput input, double ts_s,
                                             int n);

}  // namespace flexctl::hal
