#pragma once

/// @file
/// A control scheme: one or two DMC controllers composed as in the paper's section 4, seen by
/// the loop as a two-input, two-output law in physical units.

#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "flexctl/mpc/dmc_model.hpp"
#include "flexctl/mpc/dmc_status.hpp"
#include "flexctl/mpc/observer.hpp"
#include "flexctl/mpc/params.hpp"
#include "flexctl/mpc/realization.hpp"
#include "flexctl/mpc/step_model.hpp"

namespace flexctl::mpc {

/// Parses a name of kSchemeNames. @throws std::invalid_argument otherwise.
[[nodiscard]] SchemeKind parse_scheme(std::string_view name);
/// "NC, MC, PC, MP or MIMO": the names of every scheme, for messages.
[[nodiscard]] std::string scheme_name_list();
/// The scheme's name in kSchemeNames. @note Real-time safe.
[[nodiscard]] std::string_view to_string(SchemeKind k) noexcept;
/// "bias", "slope", "observer" (the `controller.correction` values). @note Real-time safe.
[[nodiscard]] std::string_view to_string(Correction c) noexcept;

/// Measurements and moves of the two-by-two plant: index 0 = theta / v_m, 1 = vibration / v_p.
using Vec2 = std::array<double, 2>;

/// A control scheme. Lifecycle: build (allocates, throws) -> `reset(y)` on arming -> per sample
/// `update(y, u)` then `commit(u_applied)` with what the DAQ really applied.
class Scheme {
 public:
  virtual ~Scheme() = default;

  /// Bumpless arm: predicted profiles start at the measured outputs, past moves are zero, the
  /// held outputs are `u_held`. @note Real-time safe.
  virtual void reset(const Vec2& y, const Vec2& u_held) noexcept = 0;

  /// Computes the outputs u(t_k) from the measurement y(t_k) [V]; does not yet commit them to
  /// the predicted profile. @note Real-time safe: noexcept, allocation-free (tested).
  [[nodiscard]] virtual DmcStatus update(const Vec2& y, Vec2& u) noexcept = 0;

  /// Commits the outputs actually applied (after amplifier clamping) to the predicted profiles.
  /// @note Real-time safe.
  virtual void commit(const Vec2& u_applied) noexcept = 0;

  /// Changes the theta setpoint [V of V_theta]; the vibration setpoint stays 0.
  /// @note Real-time safe.
  virtual void set_setpoint(double theta_sp_v) noexcept = 0;

  [[nodiscard]] virtual SchemeKind kind() const noexcept = 0;

  /// Worst 2-norm condition number of the schemes' Hessians A^T Q A + R (setup diagnostics).
  [[nodiscard]] virtual double hessian_condition() const noexcept = 0;

  /// Most active-set iterations one of the scheme's controllers spent in the last `update`
  /// (each controller solves its own QPs; ConstrainedDmc::iterations counts both of its tiers,
  /// each capped at `controller.constraints.max_iterations`), 0 when no QP ran.
  /// @note Real-time safe.
  [[nodiscard]] virtual int last_qp_iterations() const noexcept { return 0; }
};

/// The plant CVs and MVs one controller of a scheme sees (index 0 = theta / v_m, 1 = vibration /
/// v_p), in the order `make_scheme` composes them.
struct SchemeController {
  std::vector<int> cvs;  ///< plant outputs, in the controller's CV order
  std::vector<int> mvs;  ///< plant inputs, in the controller's MV order
};

/// The controllers of a scheme (paper section 4): NC {theta <- v_m}; MC {theta, vib <- v_m};
/// PC {theta <- v_m} + {vib <- v_p}; MP {theta, vib <- v_m} + {vib <- v_p}; MIMO
/// {theta, vib <- v_m, v_p}.
[[nodiscard]] std::vector<SchemeController> scheme_controllers(SchemeKind kind);

/// The DmcModel of every controller of `params.scheme`, built as `make_scheme` builds them:
/// lambda_m = rho_m sum_{k<=P_theta} a_{theta,m,k}^2, lambda_p = rho_p sum_{k<=P_vib}
/// a_{vib,p,k}^2, alpha = exp(-Ts / tau), Q per CV. @throws std::invalid_argument as DmcModel
/// does, or when the models' Ts differs from ts_s.
[[nodiscard]] std::vector<DmcModel> build_scheme_models(const ControllerParams& params,
                                                        const PlantStepModels& models, double ts_s);

/// What the `observer` correction needs beyond the tuning: how to realise each motor-driving
/// controller's own step models, and the ADC. Exact models realise to 1e-8 of their peak;
/// identified ones need `realization.relative_threshold` above their noise floor (~1e-3).
struct ObserverSetup {
  RealizationOptions realization;
  double adc_lsb_v = kDefaultAdcLsbV;  ///< ADC step on the potentiometer input [V]
  /// Shares the realisations between schemes built in one setup pass (null: realise every
  /// time). Must outlive the `make_scheme` call only.
  RealizationCache* realizations = nullptr;
};

/// The correction of one controller under `Correction::kObserver`, as `make_scheme` builds it.
struct ControllerObserver {
  /// Null when the controller keeps the bias: it does not drive v_m, or the correction is not
  /// kObserver.
  std::unique_ptr<DisturbanceObserver> observer;
  /// Per CV of the controller: the observer output of that CV, or -1 for the bias
  /// (DmcController's observed_cvs). Empty when `observer` is null.
  std::vector<int> observed_cvs;
};

/// The observer of controller `ctrl` (model `model`, from build_scheme_models): when
/// params.correction is kObserver and the controller drives v_m, a DisturbanceObserver on its
/// V_theta CV with the input disturbance on v_m, realised from that CV's step models with
/// `setup.realization` (through `setup.realizations` when set); its other CVs keep the bias.
/// @throws std::invalid_argument as DisturbanceObserver does. Not real-time safe.
[[nodiscard]] ControllerObserver make_controller_observer(const ControllerParams& params,
                                                          const SchemeController& ctrl,
                                                          const DmcModel& model, double ts_s,
                                                          const ObserverSetup& setup);

/// What one actuator can reach, at the actuator [V]: its amplifier limit and the DAQ output
/// range times the amplifier gain. The hard amplitude limits of the constrained solve.
struct ActuatorRange {
  double min_v = -std::numeric_limits<double>::infinity();  ///< lowest output [V]
  double max_v = std::numeric_limits<double>::infinity();   ///< highest output [V]
};

/// What a scheme needs to know about the rig besides the step models, for the constraints.
struct RigLimits {
  std::array<ActuatorRange, 2> actuators{};  ///< index 0 = v_m, 1 = v_p
  /// k_theta [V / rad], to express controller.constraints.theta_{min,max}_deg in V_theta;
  /// 0 = unknown (refused when constraints are enabled).
  double theta_gain_v_per_rad = 0.0;
};

/// Builds a scheme from step-response models and tuning.
/// - With params.constraints.enabled every controller solves its own constrained problem
///   (ConstrainedDmc): amplitude limits from `rig`, rate and soft limits from
///   params.constraints on its own MVs and CVs; `update` returns the worst of its controllers'
///   statuses. `rig` is unused when constraints are off.
/// - With `Correction::kObserver`, every controller that drives v_m gets a disturbance observer
///   on its V_theta CV with the input disturbance on v_m; other CVs, and a controller of v_p
///   alone (PC, MP), keep the bias of Eqs. 30-31.
/// @throws std::invalid_argument naming the setting at fault. Not real-time safe.
[[nodiscard]] std::unique_ptr<Scheme> make_scheme(const ControllerParams& params,
                                                  const PlantStepModels& models, double ts_s,
                                                  double theta_sp_v, const RigLimits& rig = {},
                                                  const ObserverSetup& observer = {});

}  // namespace flexctl::mpc
