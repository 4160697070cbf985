#pragma once

/// @file
/// What `flexctl model` prints about the plant: frequencies, poles, PZT and sensor coefficients,
/// static gains; and the open-loop step responses as CSV for `--out`. Not real-time code.

#include <Eigen/Core>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "flexctl/hal/beam_model.hpp"

namespace flexctl::hal {

/// One eigenvalue of A (Eq. 22).
struct PoleInfo {
  double re = 0.0;       ///< real part [1 / s]
  double im = 0.0;       ///< imaginary part [rad / s]
  double freq_hz = 0.0;  ///< natural frequency |lambda| / 2 pi [Hz]
  double damping = 1.0;  ///< -re / |lambda| [-]; a pole at the origin reports 1 (non-oscillatory)
};

/// The plant summary of `flexctl model`.
struct ModelReport {
  int n_modes = 0;  ///< N
  VibrationSensor sensor = VibrationSensor::kPvdf;
  std::vector<double> modes_hz;            ///< coupled hub-beam frequencies, N, ascending [Hz]
  std::vector<double> cantilever_hz;       ///< sqrt(K_ii / M_ii) / 2 pi, N [Hz]
  std::vector<PoleInfo> poles;             ///< all 2 (N + 1) eigenvalues of A, by frequency
  Eigen::MatrixXd pzt_stiffness;           ///< K_P, N x N (modal units of the normalisation)
  Eigen::VectorXd pzt_force;               ///< f_P, N [per PZT volt]
  Eigen::VectorXd vibration_coefficients;  ///< W_V or the gauge row, N [V per modal unit]
  Eigen::VectorXd tip_mode_values;         ///< phi_i(L), N [m per modal unit]
  double vib_per_pzt_v_per_v = 0.0;        ///< static v_p -> V_vib, C K_qq^-1 f_P [V / V]
  double tip_per_pzt_m_per_v = 0.0;        ///< static v_p -> w(L), phi(L) K_qq^-1 f_P [m / V]
  /// Late slope of V_theta per motor volt, k_theta k_u / B_m [V / (V s)]; empty when B_m = 0.
  std::optional<double> motor_slope_v_per_v_s;
  /// Lag of the motor-angle ramp, M_00 / B_m [s]; empty when B_m = 0.
  std::optional<double> motor_lag_s;
};

/// Builds the report from a model. Not real-time safe.
[[nodiscard]] ModelReport make_model_report(const BeamModel& model);

/// Writes the exact ZOH open-loop unit-step responses from rest, t = 0, ts_s, .., duration_s:
/// `#` comment lines (sampling, sensor), then the header
/// `t_s,v_theta_per_v_m,v_vib_per_v_m,v_theta_per_v_p,v_vib_per_v_p` [s, V / V].
/// @throws std::invalid_argument on ts_s <= 0 or duration_s < ts_s, std::runtime_error if the
/// stream fails. Not real-time safe.
void write_step_responses_csv(std::ostream& out, const BeamModel& model, double ts_s,
                              double duration_s);
/// Same, to a file (created or truncated). @throws std::runtime_error naming the path.
void write_step_responses_csv(const std::string& path, const BeamModel& model, double ts_s,
                              double duration_s);

}  // namespace flexctl::hal
