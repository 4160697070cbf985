#pragma once

/// @file
/// Tuning of the predictive controllers (`controller.*` in the configuration). Plain structs with
/// the paper-simulation defaults (README, "How close to the paper"); presets override what differs.

#include <array>
#include <cstdint>
#include <string_view>

namespace flexctl::mpc {

/// Control schemes of the paper's section 4, plus the centralised 2x2.
enum class SchemeKind : std::uint8_t {
  kNC,    ///< SISO[A11]: theta <- v_m; no vibration control
  kMC,    ///< MIMO[A11; A21]: (theta, vib) <- v_m
  kPC,    ///< SISO[A11] + SISO[A22] (vib <- v_p)
  kMP,    ///< MIMO[A11; A21] <- v_m plus SISO[A22] <- v_p
  kMIMO,  ///< centralised [A11 A12; A21 A22] <- (v_m, v_p)
};

/// Every scheme: the paper's four, then the centralised one.
inline constexpr std::array<SchemeKind, 5> kAllSchemes = {
    SchemeKind::kNC, SchemeKind::kMC, SchemeKind::kPC, SchemeKind::kMP, SchemeKind::kMIMO};
/// The schemes' names, the one spelling of them (configuration, command line, protocol, JSON),
/// indexed like kAllSchemes.
inline constexpr std::array<std::string_view, 5> kSchemeNames = {"NC", "MC", "PC", "MP", "MIMO"};

/// Prediction horizon P per CV [samples]. The configuration may give each in seconds instead
/// (`theta_s`, ...); it then resolves the sample count from the loop period, and the controllers
/// only ever read the samples.
struct PredictionHorizons {
  int theta = 10;            ///< P for V_theta [samples]
  int vibration = 16;        ///< P for the vibration CV [samples]
  double theta_s = 0.0;      ///< P for V_theta [s]; 0 = given in samples
  double vibration_s = 0.0;  ///< P for the vibration CV [s]; 0 = given in samples
};

/// Move (control) horizon nu per MV [samples], or in seconds as PredictionHorizons.
struct MoveHorizons {
  int motor = 2;         ///< nu for v_m [samples]
  int pzt = 3;           ///< nu for v_p [samples]
  double motor_s = 0.0;  ///< nu for v_m [s]; 0 = given in samples
  double pzt_s = 0.0;    ///< nu for v_p [s]; 0 = given in samples
};

/// Shape of the projected desired trajectory (Eq. 32).
enum class PdtShape : std::uint8_t {
  kFirstOrder,        ///< s_k = alpha^k y + (1 - alpha^k) y_sp (the paper's Eq. 32)
  kCriticallyDamped,  ///< critically damped second order from y with zero initial slope
};

/// PDT time constants; alpha = exp(-Ts / tau), tau = 0 gives alpha = 0 (setpoint step).
struct PdtParams {
  PdtShape shape = PdtShape::kFirstOrder;
  double theta_tau_s = 2.5;      ///< tau on V_theta [s]
  double vibration_tau_s = 0.0;  ///< tau on the vibration CV [s]
};

/// Output weights: Q is diagonal, one value per CV repeated over its P rows.
struct OutputWeights {
  double theta = 1.0;      ///< Q entry for V_theta rows [1 / V^2]
  double vibration = 1.0;  ///< Q entry for vibration rows [1 / V^2]
};

/// Move suppression factors rho: lambda_m = rho_m * sum_{k<=P_theta} a_{theta,m,k}^2 and
/// lambda_p = rho_p * sum_{k<=P_vib} a_{vib,p,k}^2, the same in every scheme.
struct MoveSuppression {
  double motor = 0.1;  ///< rho_m [-]
  double pzt = 0.1;    ///< rho_p [-]
};

/// Disturbance correction of the predicted profile.
enum class Correction : std::uint8_t {
  kBias,      ///< d = y - yhat(t|t-1) on the whole profile (Eqs. 30-31)
  kSlope,     ///< bias plus the slope of d extrapolated on integrating CVs
  kObserver,  ///< steady-state Kalman filter with an input-disturbance state on v_m
};

/// Noise model of the `observer` correction's steady-state Kalman filter
/// (`controller.observer.*`); only the ratios set the gain. The disturbance step trades how fast
/// a v_m disturbance is taken out against how much sensor noise and ADC steps it turns into motor
/// jitter: on lab-rig (0.5 mV rms, 16 bits) 2e-3 V per sample takes a 0.5 V step out within a
/// second but leaves MP 0.10 mm of tip vibration at 14-15 s, 1e-4 leaves 0.025 mm (bias: 0.021)
/// and still holds the angle within 0.01 deg 20 s after the step.
struct ObserverTuning {
  double disturbance_noise_v = 1e-4;  ///< random-walk step of the v_m disturbance [V / sample]
  double input_noise_v = 1e-3;        ///< unmodelled noise on every MV driving the model [V]
  double sensor_noise_v = 5e-4;       ///< potentiometer noise std dev [V]
};

/// Limits on the MVs and soft limits on the CVs (`controller.constraints.*`).
struct ConstraintParams {
  bool enabled = false;            ///< false = the paper's unconstrained law
  double motor_rate_v = 1e9;       ///< |du_m| per sample at the actuator [V]
  double pzt_rate_v = 1e9;         ///< |du_p| per sample at the actuator [V]
  double theta_min_deg = -1e9;     ///< soft lower limit on the joint angle [deg]
  double theta_max_deg = 1e9;      ///< soft upper limit on the joint angle [deg]
  double vibration_limit_v = 1e9;  ///< soft |vibration signal| limit [V]
  double soft_penalty = 1e4;       ///< exact (L1) penalty weight on soft-limit violations
  int max_iterations = 50;         ///< active-set iteration cap per sample
};

/// All controller settings.
struct ControllerParams {
  SchemeKind scheme = SchemeKind::kMP;
  double model_length_s = 30.0;  ///< Nm * Ts: step-response length kept [s]
  PredictionHorizons prediction_horizon;
  MoveHorizons move_horizon;
  PdtParams pdt;
  OutputWeights output_weight;
  MoveSuppression move_suppression;
  Correction correction = Correction::kBias;
  ObserverTuning observer;
  ConstraintParams constraints;
};

}  // namespace flexctl::mpc
