#pragma once

/// @file
/// What drives the outputs of an ARMED sample of the ControlCycle: a control scheme (SchemeLaw:
/// run, simulate, serve) or a step-test plan (identify). Both go through the same cycle,
/// supervisor, DAQ and loop; only the law that turns the measurement into the outputs differs.
/// The cycle knows a law only through this interface and the neutral LawOutcome.

#include <cstdint>
#include <span>
#include <string_view>

#include "flexctl/mpc/scheme.hpp"
#include "flexctl/runtime/fault.hpp"

namespace flexctl::runtime {

/// What a law's update did in one sample, in the terms the cycle and the supervisor act on.
struct LawOutcome {
  /// The law's own status of the sample, an index into its `status_names()` (recorded and
  /// counted, never interpreted by the cycle).
  std::uint8_t status = 0;
  /// Solver iterations the update spent (0 without a solver).
  int iterations = 0;
  /// The law's solver stopped at its iteration cap and the law applied its documented fallback;
  /// `supervisor.qp_iteration_limit_burst` of these in a row trip Fault::kQpIterationBurst.
  bool solver_limit = false;
  /// A fault the update found (Fault::kNone: none). The cycle latches it and writes 0 V in that
  /// same sample, before anything the update computed reaches an amplifier.
  FaultInfo fault;
};

/// The cycle's output law. Lifecycle: `reset(y, u_held)` on arming, then per ARMED sample
/// `update(y, u)`, and `commit(u_applied)` with what the DAQ really applied (not called in a
/// sample that faulted). Every method runs on the loop thread. The caller owns the law; it must
/// outlive the cycle or loop it is given to.
class CycleLaw {
 public:
  virtual ~CycleLaw() = default;

  /// Bumpless arm from the measurement y [V] with the outputs held so far [V].
  /// @note Real-time safe.
  virtual void reset(const mpc::Vec2& y, const mpc::Vec2& u_held) noexcept = 0;

  /// Outputs u [v_m, v_p] at the actuators [V] of this sample from its measurement y [V].
  /// @note Real-time safe: noexcept, allocation-free.
  [[nodiscard]] virtual LawOutcome update(const mpc::Vec2& y, mpc::Vec2& u) noexcept = 0;

  /// The outputs actually applied this sample [V]. @note Real-time safe.
  virtual void commit(const mpc::Vec2& u_applied) noexcept = 0;

  /// The names of LawOutcome::status, indexed by it, as telemetry and JSON print them. The
  /// storage is static: the span stays valid after the law is gone. @note Real-time safe.
  [[nodiscard]] virtual std::span<const std::string_view> status_names() const noexcept = 0;

  /// A new joint-angle setpoint V_theta,sp [V], from the next update on. Returns false for a
  /// law that follows no setpoint (the identification plan), which then ignores it.
  /// @note Real-time safe.
  virtual bool set_setpoint(double theta_sp_v) noexcept {
    (void)theta_sp_v;
    return false;
  }
};

}  // namespace flexctl::runtime
