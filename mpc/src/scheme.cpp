#include "flexctl/mpc/scheme.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "flexctl/mpc/constrained.hpp"
#include "flexctl/mpc/dmc.hpp"
#include "flexctl/mpc/units.hpp"

namespace flexctl::mpc {

std::string_view to_string(SchemeKind k) noexcept {
  const auto i = static_cast<std::size_t>(k);
  return i < kSchemeNames.size() ? kSchemeNames[i] : std::string_view("unknown");
}

std::string_view to_string(Correction c) noexcept {
  switch (c) {
    case Correction::kBias:
      return "bias";
    case Correction::kSlope:
      return "slope";
    case Correction::kObserver:
      return "observer";
  }
  return "unknown";
}

SchemeKind parse_scheme(std::string_view name) {
  for (const SchemeKind k : kAllSchemes) {
    if (name == to_string(k)) return k;
  }
  throw std::invalid_argument("unknown scheme '" + std::string(name) + "' (expected " +
                              scheme_name_list() + ")");
}

std::string scheme_name_list() {
  std::string s;
  for (std::size_t i = 0; i < kSchemeNames.size(); ++i) {
    if (i > 0) s += i + 1 == kSchemeNames.size() ? " or " : ", ";
    s += kSchemeNames[i];
  }
  return s;
}

namespace {

constexpr int kTheta = 0;
constexpr int kVib = 1;
constexpr int kMotor = 0;
constexpr int kPzt = 1;

/// One DMC controller of a scheme and which plant CVs / MVs it sees.
struct Loop {
  std::unique_ptr<DmcModel> model;
  std::unique_ptr<DisturbanceObserver> observer;  // kObserver on a motor-driving controller
  std::unique_ptr<DmcController> controller;
  std::unique_ptr<ConstrainedDmc> constrained;  // null: the paper's unconstrained law
  std::vector<int> cvs;                         // plant CV index of each controller CV
  std::vector<int> mvs;                         // plant MV index of each controller MV
  Eigen::VectorXd y, y_sp, du;
  Eigen::VectorXd u_prev;  // n_mv: held outputs of the controller's MVs [V]
};

/// The paper's schemes as one or two decentralised DMC controllers; each models only its own
/// MVs, so the other controller's action reaches it through the correction d.
class ComposedScheme final : public Scheme {
 public:
  ComposedScheme(SchemeKind kind, std::vector<Loop> loops, double theta_sp_v)
      : kind_(kind), loops_(std::move(loops)), theta_sp_v_(theta_sp_v) {
    for (Loop& l : loops_) {
      for (const int mv : l.mvs) driven_[static_cast<std::size_t>(mv)] = true;
    }
    set_setpoint(theta_sp_v);
  }

  void reset(const Vec2& y, const Vec2& u_held) noexcept override {
    for (std::size_t j = 0; j < 2; ++j) u_prev_[j] = driven_[j] ? u_held[j] : 0.0;
    for (Loop& l : loops_) {
      for (std::size_t i = 0; i < l.cvs.size(); ++i) {
        l.y(static_cast<Eigen::Index>(i)) = y[static_cast<std::size_t>(l.cvs[i])];
      }
      l.controller->reset(l.y);
    }
    qp_iterations_ = 0;
  }

  DmcStatus update(const Vec2& y, Vec2& u) noexcept override {
    if (!std::isfinite(y[0]) || !std::isfinite(y[1])) {
      u = u_prev_;
      nonfinite_ = true;
      qp_iterations_ = 0;
      return DmcStatus::kNonFiniteInput;
    }
    nonfinite_ = false;
    u = {0.0, 0.0};
    qp_iterations_ = 0;
    DmcStatus status = DmcStatus::kUnconstrained;
    for (Loop& l : loops_) {
      for (std::size_t i = 0; i < l.cvs.size(); ++i) {
        l.y(static_cast<Eigen::Index>(i)) = y[static_cast<std::size_t>(l.cvs[i])];
      }
      for (std::size_t j = 0; j < l.mvs.size(); ++j) {
        l.u_prev(static_cast<Eigen::Index>(j)) = u_prev_[static_cast<std::size_t>(l.mvs[j])];
      }
      // Each controller solves its own problem; the scheme reports the worst outcome.
      status = std::max(status, l.controller->update(l.y, l.y_sp, l.u_prev, l.du));
      qp_iterations_ = std::max(qp_iterations_, l.controller->last_iterations());
      for (std::size_t j = 0; j < l.mvs.size(); ++j) {
        const auto mv = static_cast<std::size_t>(l.mvs[j]);
        u[mv] = u_prev_[mv] + l.du(static_cast<Eigen::Index>(j));
      }
    }
    return status;
  }

  void commit(const Vec2& u_applied) noexcept override {
    for (Loop& l : loops_) {
      for (std::size_t j = 0; j < l.mvs.size(); ++j) {
        const auto mv = static_cast<std::size_t>(l.mvs[j]);
        // A non-finite sample never moved the actuators: commit no move for it.
        l.du(static_cast<Eigen::Index>(j)) = nonfinite_ ? 0.0 : u_applied[mv] - u_prev_[mv];
      }
      l.controller->commit(l.du);
    }
    if (!nonfinite_) {
      for (std::size_t j = 0; j < 2; ++j) u_prev_[j] = driven_[j] ? u_applied[j] : 0.0;
    }
  }

  void set_setpoint(double theta_sp_v) noexcept override {
    theta_sp_v_ = theta_sp_v;
    for (Loop& l : loops_) {
      for (std::size_t i = 0; i < l.cvs.size(); ++i) {
        l.y_sp(static_cast<Eigen::Index>(i)) = l.cvs[i] == kTheta ? theta_sp_v : 0.0;
      }
    }
  }

  [[nodiscard]] SchemeKind kind() const noexcept override { return kind_; }

  [[nodiscard]] double hessian_condition() const noexcept override {
    double worst = 0.0;
    for (const Loop& l : loops_) worst = std::max(worst, l.model->hessian_condition());
    return worst;
  }

  [[nodiscard]] int last_qp_iterations() const noexcept override { return qp_iterations_; }

 private:
  SchemeKind kind_;
  std::vector<Loop> loops_;
  double theta_sp_v_;
  Vec2 u_prev_{0.0, 0.0};
  std::array<bool, 2> driven_{false, false};
  bool nonfinite_ = false;
  int qp_iterations_ = 0;
};

double sum_squares(const StepModel& m, int P) {
  double s = 0.0;
  for (int k = 1; k <= P; ++k) s += m.a(k) * m.a(k);
  return s;
}

/// The limits of one controller seeing plant CVs `cvs` and MVs `mvs` (controller.constraints.*
/// and the actuators' reach).
DmcLimits controller_limits(const ConstraintParams& c, const RigLimits& rig,
                            const std::vector<int>& cvs, const std::vector<int>& mvs) {
  DmcLimits limits;
  for (const int mv : mvs) {
    const ActuatorRange& range = rig.actuators[static_cast<std::size_t>(mv)];
    limits.mvs.push_back(MvLimits{.min_v = range.min_v,
                                  .max_v = range.max_v,
                                  .rate_v = mv == kMotor ? c.motor_rate_v : c.pzt_rate_v});
  }
  for (const int cv : cvs) {
    if (cv == kTheta) {
      // A potentiometer wired the other way round (k_theta < 0) swaps the sides in V_theta.
      const double a = v_theta_of(c.theta_min_deg, rig.theta_gain_v_per_rad);
      const double b = v_theta_of(c.theta_max_deg, rig.theta_gain_v_per_rad);
      limits.cvs.push_back(CvLimits{.min = std::min(a, b), .max = std::max(a, b)});
    } else {
      limits.cvs.push_back(CvLimits{.min = -c.vibration_limit_v, .max = c.vibration_limit_v});
    }
  }
  limits.soft_penalty = c.soft_penalty;
  limits.max_iterations = c.max_iterations;
  return limits;
}

}  // namespace

std::vector<SchemeController> scheme_controllers(SchemeKind kind) {
  const SchemeController motor_theta{{kTheta}, {kMotor}};
  const SchemeController motor_both{{kTheta, 1}, {kMotor}};
  const SchemeController pzt_vib{{1}, {kPzt}};
  switch (kind) {
    case SchemeKind::kNC:
      return {motor_theta};
    case SchemeKind::kMC:
      return {motor_both};
    case SchemeKind::kPC:
      return {motor_theta, pzt_vib};
    case SchemeKind::kMP:
      return {motor_both, pzt_vib};
    case SchemeKind::kMIMO:
      return {SchemeController{{kTheta, 1}, {kMotor, kPzt}}};
  }
  throw std::invalid_argument("scheme_controllers: unknown scheme kind " +
                              std::to_string(static_cast<int>(kind)));
}

std::vector<DmcModel> build_scheme_models(const ControllerParams& params,
                                          const PlantStepModels& models, double ts_s) {
  if (std::abs(models.ts_s - ts_s) > 1e-9 * ts_s) {
    throw std::invalid_argument("step models were taken at Ts = " + std::to_string(models.ts_s) +
                                " s but the loop runs at " + std::to_string(ts_s) + " s");
  }
  const int p_theta = params.prediction_horizon.theta;
  const int p_vib = params.prediction_horizon.vibration;
  const auto& pair = models.pair;
  // The same construction as make_scheme (MoveSuppression): lambda from each CV's own horizon.
  const double lambda_m =
      params.move_suppression.motor * sum_squares(pair[kTheta][kMotor], p_theta);
  const double lambda_p = params.move_suppression.pzt * sum_squares(pair[1][kPzt], p_vib);
  const double alpha_theta = pdt_alpha(ts_s, params.pdt.theta_tau_s);
  const double alpha_vib = pdt_alpha(ts_s, params.pdt.vibration_tau_s);

  std::vector<DmcModel> out;
  for (const SchemeController& c : scheme_controllers(params.scheme)) {
    std::vector<CvSpec> cvs;
    for (const int cv : c.cvs) {
      CvSpec s;
      for (const int mv : c.mvs) {
        s.models.push_back(pair[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)]);
      }
      s.prediction_horizon = cv == kTheta ? p_theta : p_vib;
      s.weight = cv == kTheta ? params.output_weight.theta : params.output_weight.vibration;
      s.pdt_alpha = cv == kTheta ? alpha_theta : alpha_vib;
      s.pdt_shape = params.pdt.shape;
      cvs.push_back(std::move(s));
    }
    std::vector<MvSpec> mvs;
    for (const int mv : c.mvs) {
      MvSpec s;
      s.move_horizon = mv == kMotor ? params.move_horizon.motor : params.move_horizon.pzt;
      s.lambda = mv == kMotor ? lambda_m : lambda_p;
      mvs.push_back(s);
    }
    out.emplace_back(std::move(cvs), std::move(mvs));
  }
  return out;
}

ControllerObserver make_controller_observer(const ControllerParams& params,
                                            const SchemeController& ctrl, const DmcModel& model,
                                            double ts_s, const ObserverSetup& setup) {
  ControllerObserver out;
  const bool drives_motor = std::find(ctrl.mvs.begin(), ctrl.mvs.end(), kMotor) != ctrl.mvs.end();
  if (params.correction != Correction::kObserver || !drives_motor) return out;
  // Only the integrating angle needs an offset-free correction (a constant v_m disturbance is a
  // ramp there, and nothing at steady state on the vibration CV). A vibration CV in the same
  // controller keeps the bias: what the other controller's v_p does to it is not in this
  // controller's models and would otherwise be explained as v_m disturbance.
  const auto theta_cv =
      static_cast<int>(std::find(ctrl.cvs.begin(), ctrl.cvs.end(), kTheta) - ctrl.cvs.begin());
  out.observed_cvs.assign(ctrl.cvs.size(), -1);
  out.observed_cvs[static_cast<std::size_t>(theta_cv)] = 0;
  ObserverParams op;
  op.disturbance_mv =
      static_cast<int>(std::find(ctrl.mvs.begin(), ctrl.mvs.end(), kMotor) - ctrl.mvs.begin());
  // Offset-free tracking is the point of choosing the observer: refuse rather than drop it.
  op.require_disturbance = true;
  op.disturbance_noise_v = params.observer.disturbance_noise_v;
  op.input_noise_v = params.observer.input_noise_v;
  op.sensor_noise_v = {params.observer.sensor_noise_v};
  op.adc_lsb_v = setup.adc_lsb_v;
  const std::vector<std::vector<StepModel>> theta_models{model.cv(theta_cv).models};
  const Realization r = setup.realizations != nullptr
                            ? setup.realizations->get(theta_models, ts_s, setup.realization)
                            : realize(theta_models, ts_s, setup.realization);
  out.observer =
      std::make_unique<DisturbanceObserver>(r, model.cv(theta_cv).prediction_horizon, op);
  return out;
}

std::unique_ptr<Scheme> make_scheme(const ControllerParams& params, const PlantStepModels& models,
                                    double ts_s, double theta_sp_v, const RigLimits& rig,
                                    const ObserverSetup& observer) {
  if (params.constraints.enabled &&
      (rig.theta_gain_v_per_rad == 0.0 || !std::isfinite(rig.theta_gain_v_per_rad))) {
    throw std::invalid_argument(
        "controller.constraints.enabled needs the potentiometer gain to express "
        "theta_min_deg / theta_max_deg in V_theta, got k_theta = " +
        std::to_string(rig.theta_gain_v_per_rad) + " V/rad");
  }
  std::vector<DmcModel> dms = build_scheme_models(params, models, ts_s);
  const std::vector<SchemeController> ctrls = scheme_controllers(params.scheme);
  std::vector<Loop> loops;
  for (std::size_t c = 0; c < ctrls.size(); ++c) {
    Loop l;
    l.model = std::make_unique<DmcModel>(std::move(dms[c]));
    l.cvs = ctrls[c].cvs;
    l.mvs = ctrls[c].mvs;
    ControllerObserver co = make_controller_observer(params, ctrls[c], *l.model, ts_s, observer);
    if (co.observer) {
      l.observer = std::move(co.observer);
      l.controller =
          std::make_unique<DmcController>(*l.model, *l.observer, std::move(co.observed_cvs));
    } else {
      const Correction corr =
          params.correction == Correction::kObserver ? Correction::kBias : params.correction;
      l.controller = std::make_unique<DmcController>(*l.model, corr);
    }
    l.y = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(l.cvs.size()));
    l.y_sp = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(l.cvs.size()));
    if (params.constraints.enabled) {
      l.constrained = std::make_unique<ConstrainedDmc>(
          *l.model, controller_limits(params.constraints, rig, l.cvs, l.mvs));
      l.controller->constrain(*l.constrained);
    }
    l.du = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(l.mvs.size()));
    l.u_prev = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(l.mvs.size()));
    loops.push_back(std::move(l));
  }
  return std::make_unique<ComposedScheme>(params.scheme, std::move(loops), theta_sp_v);
}

}  // namespace flexctl::mpc
