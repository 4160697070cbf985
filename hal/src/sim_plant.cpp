#include "flexctl/hal/sim_plant.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <complex>
#include <stdexcept>
#include <string>

#include "text.hpp"

namespace flexctl::hal {

using detail::num;

namespace {

// Gear mesh deflection beyond the dead band [-half_gap, half_gap].
double dead_zone(double delta, double half_gap) noexcept {
  if (delta > half_gap) return delta - half_gap;
  if (delta < -half_gap) return delta + half_gap;
  return 0.0;
}

}  // namespace

SimPlant::SimPlant(const BeamModel& model, const SimParams& sim, const SimPlantOptions& options)
    : n_dof_(model.n_modes() + 1),
      substep_s_(sim.substep_ms * 1e-3),
      disturbance_v_(sim.motor_disturbance_v),
      C_(model.C()),
      tip_row_(model.tip_row()) {
  if (!(sim.substep_ms > 0.0) || !std::isfinite(sim.substep_ms)) {
    throw std::invalid_argument("sim.substep_ms (" + num(sim.substep_ms) +
                                ") must be finite and > 0");
  }
  if (!std::isfinite(sim.motor_disturbance_v)) {
    throw std::invalid_argument("sim.motor_disturbance_v (" + num(sim.motor_disturbance_v) +
                                ") must be finite");
  }
  if (!(sim.motor_disturbance_start_s >= 0.0) || !std::isfinite(sim.motor_disturbance_start_s)) {
    throw std::invalid_argument("sim.motor_disturbance_start_s (" +
                                num(sim.motor_disturbance_start_s) + ") must be finite and >= 0");
  }
  if (options.rk4_steps_per_substep < 0 || options.rk4_steps_per_substep > 100000) {
    throw std::invalid_argument("SimPlantOptions::rk4_steps_per_substep (" +
                                std::to_string(options.rk4_steps_per_substep) +
                                ") must be in 0..100000");
  }
  // First sub-step whose start time is at or after the disturbance start (a relative slack of
  // 1e-9 so that 1.0 s on a 1 ms grid is step 1000, not 1001).
  disturbance_start_step_ =
      static_cast<std::uint64_t>(std::ceil(sim.motor_disturbance_start_s / substep_s_ - 1e-9));

  zoh_ = discretise_zoh(model.A(), model.B(), substep_s_);
  const Eigen::Index ns = model.n_states();
  x_ = Eigen::VectorXd::Zero(ns);
  next_ = Eigen::VectorXd::Zero(ns);

  const GearParams& gear = model.params().gear;
  backlash_ = gear.backlash_rad > 0.0;
  coulomb_ = gear.coulomb_friction_nm;
  nonlinear_ = backlash_ || coulomb_ > 0.0 || options.integrator == PlantIntegrator::kRk4;
  if (!nonlinear_) return;

  const Eigen::Index n = n_dof_;
  torque_constant_ = model.params().hub.torque_constant_nm_per_v;
  motor_viscous_ = model.params().hub.viscous_friction_nm_s_per_rad;
  motor_inertia_ = gear.motor_inertia_kg_m2;
  contact_stiffness_ = gear.contact_stiffness_nm_per_rad;
  half_gap_ = 0.5 * gear.backlash_rad;
  Eigen::MatrixXd M = model.mass();
  Eigen::MatrixXd H = model.damping();
  if (backlash_) {
    // The motor side (J_m, B_m) becomes its own body; the hub keeps the rest of J_h.
    M(0, 0) -= motor_inertia_;
    H(0, 0) -= motor_viscous_;
  }
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(M);
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) {
    throw std::invalid_argument("plant.gear.motor_inertia_kg_m2 (" + num(motor_inertia_) +
                                ") leaves a hub-side mass matrix that is not positive definite");
  }
  minv_k_ = ldlt.solve(model.stiffness());
  minv_h_ = ldlt.solve(H);
  minv_e0_ = ldlt.solve(Eigen::VectorXd::Unit(n, 0));
  minv_fp_ = ldlt.solve(model.force_matrix().col(kPztInput));
  k1_ = k2_ = k3_ = k4_ = stage_ = Eigen::VectorXd::Zero(ns);

  rk4_steps_ = options.rk4_steps_per_substep;
  if (rk4_steps_ == 0) {
    // Spectral radius of the plant linearised at rest: friction at its steepest slope F_c / w_s,
    // gear engaged. States [q; q'; theta_m; theta_m'].
    const Eigen::Index nz = ns + (backlash_ ? 2 : 0);
    Eigen::MatrixXd J = Eigen::MatrixXd::Zero(nz, nz);
    J.block(0, n, n, n).setIdentity();
    J.block(n, 0, n, n) = -minv_k_;
    J.block(n, n, n, n) = -minv_h_;
    J.block(n, n, n, 1) -= minv_e0_ * (coulomb_ / kFrictionVelocityRadPerS);
    if (backlash_) {
      const Eigen::Index m = ns;
      J.block(n, 0, n, 1) -= minv_e0_ * contact_stiffness_;
      J.block(n, m, n, 1) += minv_e0_ * contact_stiffness_;
      J(m, m + 1) = 1.0;
      J(m + 1, m) = -contact_stiffness_ / motor_inertia_;
      J(m + 1, 0) = contact_stiffness_ / motor_inertia_;
      J(m + 1, m + 1) = -motor_viscous_ / motor_inertia_;
    }
    const Eigen::EigenSolver<Eigen::MatrixXd> es(J, false);
    if (es.info() != Eigen::Success) {
      throw std::runtime_error("SimPlant: eigenvalues of the linearised plant did not converge");
    }
    // Oscillatory poles set the accuracy bound; the (over)damped ones (friction at rest, the
    // motor side) only need stability, which RK4 keeps with a positive, monotone amplification
    // up to h |lambda| = 2.
    double steps = 1.0;
    for (Eigen::Index i = 0; i < es.eigenvalues().size(); ++i) {
      const std::complex<double> l = es.eigenvalues()(i);
      const double bound =
          std::abs(l.imag()) > std::abs(l.real()) ? kRk4StepBound : kRk4DampedStepBound;
      steps = std::max(steps, std::ceil(std::abs(l) * substep_s_ / bound));
    }
    rk4_steps_ = static_cast<int>(std::min(steps, 100000.0));
  }
}

void SimPlant::reset() noexcept {
  x_.setZero();
  motor_angle_ = 0.0;
  motor_rate_ = 0.0;
  applied_vm_ = 0.0;
  applied_vp_ = 0.0;
  steps_ = 0;
}

void SimPlant::set_state(const Eigen::VectorXd& x) {
  if (x.size() != x_.size()) {
    throw std::invalid_argument("SimPlant::set_state: size (" + std::to_string(x.size()) +
                                ") must be " + std::to_string(x_.size()));
  }
  x_ = x;
  motor_angle_ = x_(0);
  motor_rate_ = x_(n_dof_);
}

void SimPlant::derivative(const Eigen::VectorXd& x, double motor_angle, double motor_rate,
                          double v_m, double v_p, Eigen::VectorXd& dx, double& d_motor_angle,
                          double& d_motor_rate) const noexcept {
  const Eigen::Index n = n_dof_;
  const double hub_rate = x(n);
  double hub_torque = -coulomb_ * std::tanh(hub_rate / kFrictionVelocityRadPerS);
  if (backlash_) {
    const double mesh = contact_stiffness_ * dead_zone(motor_angle - x(0), half_gap_);
    hub_torque += mesh;
    d_motor_angle = motor_rate;
    d_motor_rate = (torque_constant_ * v_m - motor_viscous_ * motor_rate - mesh) / motor_inertia_;
  } else {
    hub_torque += torque_constant_ * v_m;
    d_motor_angle = 0.0;
    d_motor_rate = 0.0;
  }
  dx.head(n) = x.tail(n);
  dx.tail(n).noalias() = -minv_k_ * x.head(n);
  dx.tail(n).noalias() -= minv_h_ * x.tail(n);
  dx.tail(n) += minv_e0_ * hub_torque + minv_fp_ * v_p;
}

void SimPlant::rk4_step(double h, double v_m, double v_p) noexcept {
  double a1 = 0.0, r1 = 0.0, a2 = 0.0, r2 = 0.0, a3 = 0.0, r3 = 0.0, a4 = 0.0, r4 = 0.0;
  const double ma = motor_angle_;
  const double mr = motor_rate_;
  derivative(x_, ma, mr, v_m, v_p, k1_, a1, r1);
  stage_ = x_ + (0.5 * h) * k1_;
  derivative(stage_, ma + 0.5 * h * a1, mr + 0.5 * h * r1, v_m, v_p, k2_, a2, r2);
  stage_ = x_ + (0.5 * h) * k2_;
  derivative(stage_, ma + 0.5 * h * a2, mr + 0.5 * h * r2, v_m, v_p, k3_, a3, r3);
  stage_ = x_ + h * k3_;
  derivative(stage_, ma + h * a3, mr + h * r3, v_m, v_p, k4_, a4, r4);
  x_ += (h / 6.0) * (k1_ + 2.0 * k2_ + 2.0 * k3_ + k4_);
  motor_angle_ = ma + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
  motor_rate_ = mr + (h / 6.0) * (r1 + 2.0 * r2 + 2.0 * r3 + r4);
}

void SimPlant::apply_inputs(double v_m, double v_p) noexcept {
  applied_vm_ = (std::isfinite(v_m) ? v_m : 0.0) + (disturbed(steps_) ? disturbance_v_ : 0.0);
  applied_vp_ = std::isfinite(v_p) ? v_p : 0.0;
}

void SimPlant::step(double v_m, double v_p) noexcept {
  apply_inputs(v_m, v_p);
  const double vm = applied_vm_;
  const double vp = applied_vp_;
  if (nonlinear_) {
    const double h = substep_s_ / rk4_steps_;
    for (int k = 0; k < rk4_steps_; ++k) rk4_step(h, vm, vp);
  } else {
    next_.noalias() = zoh_.Ad * x_;
    next_.noalias() += zoh_.Bd.col(kMotorInput) * vm;
    next_.noalias() += zoh_.Bd.col(kPztInput) * vp;
    x_.swap(next_);
  }
  ++steps_;
}

void SimPlant::prepare_period(int substeps) {
  if (substeps < 1 || substeps > kMaxLiftedSubsteps) {
    throw std::invalid_argument("SimPlant::prepare_period: substeps (" + std::to_string(substeps) +
                                ") must be in 1.." + std::to_string(kMaxLiftedSubsteps));
  }
  const Eigen::Index ns = x_.size();
  const Eigen::Index n = substeps;
  lift_out_.resize(2 * n, ns);
  lift_in_.resize(2 * n, 2);
  Eigen::MatrixXd power = Eigen::MatrixXd::Identity(ns, ns);  // Ad^j
  Eigen::MatrixXd held = Eigen::MatrixXd::Zero(ns, 2);        // S_j
  Eigen::MatrixXd next(ns, ns);
  Eigen::MatrixXd next_held(ns, 2);
  for (Eigen::Index j = 0; j < n; ++j) {
    next.noalias() = zoh_.Ad * power;
    power.swap(next);
    next_held.noalias() = zoh_.Ad * held;
    held = next_held + zoh_.Bd;
    lift_out_.row(2 * j) = power.row(0);
    lift_out_.row(2 * j + 1).noalias() = tip_row_ * power;
    lift_in_.row(2 * j) = held.row(0);
    lift_in_.row(2 * j + 1).noalias() = tip_row_ * held;
  }
  lift_A_ = power;
  lift_B_ = held;
  lift_y_ = Eigen::VectorXd::Zero(2 * n);
  lift_n_ = n;
}

void SimPlant::step_period(double v_m, double v_p, std::span<PlantTruth> out) noexcept {
  const auto n = static_cast<std::uint64_t>(out.size());
  if (n == 0) return;
  // The disturbance is per sub-step: lifted only if every sub-step of the period has the same.
  if (nonlinear_ || static_cast<Eigen::Index>(n) != lift_n_ ||
      disturbed(steps_) != disturbed(steps_ + n - 1)) {
    for (PlantTruth& t : out) {
      step(v_m, v_p);
      t = truth();
    }
    return;
  }
  apply_inputs(v_m, v_p);
  const Eigen::Vector2d u(applied_vm_, applied_vp_);
  lift_y_.noalias() = lift_out_ * x_;
  lift_y_.noalias() += lift_in_ * u;
  next_.noalias() = lift_A_ * x_;
  next_.noalias() += lift_B_ * u;
  x_.swap(next_);
  for (std::uint64_t k = 0; k < n; ++k) {
    const auto r = static_cast<Eigen::Index>(2 * k);
    out[k] = PlantTruth{static_cast<double>(steps_ + k + 1) * substep_s_, lift_y_(r),
                        lift_y_(r + 1), applied_vm_, applied_vp_};
  }
  steps_ += n;
}

}  // namespace flexctl::hal
