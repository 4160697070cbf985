#pragma once

/// @file
/// The beam plant stepped in time on the sub-step grid, independent of any DAQ model (the sim
/// backend and the fake Comedi board both drive it).

#include <Eigen/Core>
#include <cstdint>
#include <span>

#include "flexctl/hal/beam_model.hpp"
#include "flexctl/hal/plant_params.hpp"

namespace flexctl::hal {

/// What the plant really does at one instant (not visible to the controller).
struct PlantTruth {
  double t_s = 0.0;        ///< time since the start of the run [s]
  double theta_rad = 0.0;  ///< hub (beam root) angle [rad]
  double tip_m = 0.0;      ///< elastic tip deflection w(L) [m]
  double v_m_v = 0.0;      ///< voltage at the motor, disturbance included [V]
  double v_p_v = 0.0;      ///< voltage at the PZT films [V]
};

/// How SimPlant advances one sub-step.
enum class PlantIntegrator : std::uint8_t {
  kAuto,  ///< exact ZOH of the linear model unless the gear has backlash or Coulomb friction
  kRk4,   ///< always the nonlinear RK4 path (used to validate it against the exact ZOH)
};

/// Construction options of SimPlant beyond the configuration.
struct SimPlantOptions {
  PlantIntegrator integrator = PlantIntegrator::kAuto;
  /// RK4 steps per sub-step on the nonlinear path; 0 = chosen from the poles of the plant
  /// linearised at rest (SimPlant::kRk4StepBound, SimPlant::kRk4DampedStepBound).
  int rk4_steps_per_substep = 0;
};

/// The plant of BeamModel stepped on a fixed sub-grid with inputs held over each sub-step.
///
/// Linear path (no backlash, no Coulomb friction): x+ = Ad x + Bd u with the exact ZOH of one
/// sub-step, precomputed at construction.
///
/// Nonlinear path (`plant.gear`): classical RK4 with a fixed number of steps per sub-step.
/// - Coulomb friction at the hub is regularised as F_c tanh(theta' / kFrictionVelocityRadPerS).
///   tanh is smooth, so RK4 keeps its fourth order; a stuck hub creeps at
///   w_s atanh(tau / F_c) (0.55e-4 rad/s at half the friction level), below the potentiometer's
///   resolution over a run. The steep slope F_c / w_s at rest is a fast real pole, which is why
///   the RK4 step count comes from the poles of the linearised plant (stability, not accuracy,
///   bounds the step for such poles).
/// - Backlash is a dead-band spring: the motor-side inertia J_m (`motor_inertia_kg_m2`, taken out
///   of J_h so the engaged gear has the linear model's inertia) drives the hub through
///   k_c dz(theta_m - theta) with a dead band of +-backlash/2. The motor viscous friction B_m
///   acts on the motor side, which also damps the mesh mode (zeta = B_m / (2 sqrt(k_c J_m)),
///   about 0.1 at the defaults). The dead band is only C0, so RK4 drops to low order at contact
///   instants; the step bound keeps those errors small against the mesh dynamics.
/// RK4 instead of a semi-implicit scheme: the beam modes are lightly damped (1 %) and
/// semi-implicit Euler would distort their damping and phase at any affordable step, while RK4
/// at y = h rho <= 0.25 adds a numerical damping ratio of y^5 / 144 ~ 7e-6 and a relative
/// frequency error of y^4 / 120 ~ 3e-5 to the fastest mode only (less to the slower ones).
///
/// The motor disturbance (`sim.motor_disturbance_v`) is added to v_m on every sub-step that starts
/// at or after `sim.motor_disturbance_start_s`. Time is the sub-step count times the sub-step.
class SimPlant {
 public:
  /// Regularisation velocity of the Coulomb friction [rad / s].
  static constexpr double kFrictionVelocityRadPerS = 1e-4;
  /// Largest h |lambda| of an RK4 step over the oscillatory poles of the linearised plant [-].
  static constexpr double kRk4StepBound = 0.25;
  /// Largest h |lambda| over its non-oscillatory poles (stability only; RK4's limit is 2.78) [-].
  static constexpr double kRk4DampedStepBound = 2.0;
  /// Most sub-steps prepare_period lifts (its matrices grow with the count).
  static constexpr int kMaxLiftedSubsteps = 1000;

  /// Uses `sim.substep_ms`, `sim.motor_disturbance_v`, `sim.motor_disturbance_start_s` and
  /// `model.params().gear`. Not real-time safe (allocates, computes the matrix exponential).
  /// @throws std::invalid_argument on a non-positive sub-step or a non-finite disturbance.
  SimPlant(const BeamModel& model, const SimParams& sim, const SimPlantOptions& options = {});

  /// Back to rest at t = 0, inputs 0. @note Real-time safe.
  void reset() noexcept;

  /// Advances one sub-step with v_m [V] (at the motor, before the disturbance) and v_p [V] held.
  /// Non-finite inputs are treated as 0 V (the DAQ wrapper never passes them).
  /// @note Real-time safe: noexcept, allocation-free.
  void step(double v_m, double v_p) noexcept;

  /// Precomputes the lifted form of `substeps` linear sub-steps with inputs held, which
  /// step_period uses to advance a whole sample period in one step. Setup: allocates (the 2
  /// rows of each sub-step's truth, ~2 x substeps x (n + 2) doubles). No effect on the
  /// nonlinear path. @throws std::invalid_argument unless 1 <= substeps <= kMaxLiftedSubsteps.
  void prepare_period(int substeps);

  /// Advances out.size() sub-steps with v_m [V] (before the disturbance) and v_p [V] held and
  /// writes the truth after each to out: what out.size() calls of step() and truth() give, up to
  /// rounding. On the linear path with the prepared count it lifts the period: with
  /// S_j = sum_{i<j} Ad^i Bd, [theta; w(L)] after sub-step j is [e_0; tip] (Ad^j x + S_j u) and
  /// the state after n is Ad^n x + S_n u, about a quarter of the work of n sub-steps. Otherwise
  /// (nonlinear path, another count, the motor disturbance starting inside the period) it steps
  /// one by one. @note Real-time safe: noexcept, allocation-free.
  void step_period(double v_m, double v_p, std::span<PlantTruth> out) noexcept;

  /// Time of the current state [s]. @note Real-time safe.
  [[nodiscard]] double t_s() const noexcept { return static_cast<double>(steps_) * substep_s_; }
  /// Sub-steps taken since reset. @note Real-time safe.
  [[nodiscard]] std::uint64_t steps() const noexcept { return steps_; }
  /// Sub-step length h [s].
  [[nodiscard]] double substep_s() const noexcept { return substep_s_; }
  /// Hub (joint) angle theta [rad]. @note Real-time safe.
  [[nodiscard]] double theta_rad() const noexcept { return x_(0); }
  /// Hub angular velocity [rad / s]. @note Real-time safe.
  [[nodiscard]] double theta_rate_rad_s() const noexcept { return x_(n_dof_); }
  /// Motor-side angle [rad]: equals theta unless backlash separates motor and hub.
  /// @note Real-time safe.
  [[nodiscard]] double motor_angle_rad() const noexcept { return backlash_ ? motor_angle_ : x_(0); }
  /// Elastic tip deflection w(L) [m]. @note Real-time safe.
  [[nodiscard]] double tip_m() const noexcept { return tip_row_.dot(x_); }
  /// Potentiometer signal k_theta theta [V], before the DAQ. @note Real-time safe.
  [[nodiscard]] double v_theta_v() const noexcept { return C_.row(kThetaOutput).dot(x_); }
  /// Vibration sensor signal (V_oc or the bridge amplifier output) [V], before the DAQ.
  /// @note Real-time safe.
  [[nodiscard]] double v_vib_v() const noexcept { return C_.row(kVibrationOutput).dot(x_); }
  /// Motor voltage of the last sub-step, disturbance included [V]. @note Real-time safe.
  [[nodiscard]] double applied_motor_v() const noexcept { return applied_vm_; }
  /// PZT voltage of the last sub-step [V]. @note Real-time safe.
  [[nodiscard]] double applied_pzt_v() const noexcept { return applied_vp_; }
  /// Truth at the current instant (inputs: those of the last sub-step). @note Real-time safe.
  [[nodiscard]] PlantTruth truth() const noexcept {
    return PlantTruth{t_s(), theta_rad(), tip_m(), applied_vm_, applied_vp_};
  }
  /// Beam state x = [q; q'], n = 2 (N + 1) (units of BeamModel). @note Real-time safe.
  [[nodiscard]] const Eigen::VectorXd& state() const noexcept { return x_; }
  /// Sets the beam state (motor side engaged at theta, at rest relative to it). For tests and
  /// initial conditions. @throws std::invalid_argument on a size mismatch. Not real-time safe.
  void set_state(const Eigen::VectorXd& x);

  /// True when the nonlinear RK4 path is used.
  [[nodiscard]] bool nonlinear() const noexcept { return nonlinear_; }
  /// RK4 steps per sub-step on the nonlinear path (0 on the linear path).
  [[nodiscard]] int rk4_steps_per_substep() const noexcept { return rk4_steps_; }
  /// The exact ZOH of one sub-step (valid on both paths).
  [[nodiscard]] const ZohPlant& zoh() const noexcept { return zoh_; }

 private:
  void derivative(const Eigen::VectorXd& x, double motor_angle, double motor_rate, double v_m,
                  double v_p, Eigen::VectorXd& dx, double& d_motor_angle,
                  double& d_motor_rate) const noexcept;
  void rk4_step(double h, double v_m, double v_p) noexcept;
  // Sets applied_vm_ and applied_vp_ for a sub-step starting at steps_: non-finite inputs as
  // 0 V, the motor disturbance added once it has started.
  void apply_inputs(double v_m, double v_p) noexcept;
  [[nodiscard]] bool disturbed(std::uint64_t step) const noexcept {
    return step >= disturbance_start_step_;
  }

  Eigen::Index n_dof_ = 0;  // N + 1
  double substep_s_ = 1e-3;
  double disturbance_v_ = 0.0;
  std::uint64_t disturbance_start_step_ = 0;
  ZohPlant zoh_;
  Eigen::MatrixXd C_;
  Eigen::RowVectorXd tip_row_;
  Eigen::VectorXd x_;
  Eigen::VectorXd next_;

  // Lifted period (prepare_period); empty until prepared.
  Eigen::Index lift_n_ = 0;   // sub-steps per lifted period
  Eigen::MatrixXd lift_out_;  // 2 lift_n_ x n: rows 2(j-1), 2j-1: e_0^T Ad^j, tip Ad^j
  Eigen::MatrixXd lift_in_;   // 2 lift_n_ x 2: the same rows of S_j
  Eigen::MatrixXd lift_A_;    // n x n: Ad^lift_n_
  Eigen::MatrixXd lift_B_;    // n x 2: S_lift_n_
  Eigen::VectorXd lift_y_;    // 2 lift_n_: work space of step_period

  // Nonlinear path.
  bool nonlinear_ = false;
  bool backlash_ = false;
  int rk4_steps_ = 0;
  double torque_constant_ = 0.0;
  double motor_viscous_ = 0.0;
  double motor_inertia_ = 0.0;
  double contact_stiffness_ = 0.0;
  double half_gap_ = 0.0;
  double coulomb_ = 0.0;
  Eigen::MatrixXd minv_k_;   // M'^-1 K, (N+1) x (N+1)
  Eigen::MatrixXd minv_h_;   // M'^-1 H', (N+1) x (N+1)
  Eigen::VectorXd minv_e0_;  // M'^-1 e_0 (hub torque)
  Eigen::VectorXd minv_fp_;  // M'^-1 [0; f_P] (per PZT volt)
  Eigen::VectorXd k1_, k2_, k3_, k4_, stage_;
  double motor_angle_ = 0.0;
  double motor_rate_ = 0.0;

  double applied_vm_ = 0.0;
  double applied_vp_ = 0.0;
  std::uint64_t steps_ = 0;
};

}  // namespace flexctl::hal
