#pragma once

/// @file
/// What drives the outputs of an ARMED sample of the ControlCycle: a control scheme (run,
/// simulate, serve) or a step-test plan (identify). Both go through the same cycle, supervisor,
/// DAQ and loop; only the law that turns the measurement into the outputs differs.

#include "flexctl/mpc/scheme.hpp"
#include "flexctl/runtime/supervisor.hpp"

namespace flexctl::runtime {

/// The cycle's output law. Lifecycle as mpc::Scheme: `reset(y, u_held)` on arming, then per
/// ARMED sample `update(y, u)`, and `commit(u_applied)` with what the DAQ really applied (not
/// called in a sample that faulted). Every method runs on the loop thread.
class CycleLaw {
 public:
  virtual ~CycleLaw() = default;

  /// Bumpless arm from the measurement y [V] with the outputs held so far [V].
  /// @note Real-time safe.
  virtual void reset(const mpc::Vec2& y, const mpc::Vec2& u_held) noexcept = 0;

  /// Outputs u [v_m, v_p] at the actuators [V] of this sample from its measurement y [V].
  /// @note Real-time safe: noexcept, allocation-free.
  [[nodiscard]] virtual mpc::DmcStatus update(const mpc::Vec2& y, mpc::Vec2& u) noexcept = 0;

  /// The outputs actually applied this sample [V]. @note Real-time safe.
  virtual void commit(const mpc::Vec2& u_applied) noexcept = 0;

  /// A fault the last update() found (kNone if none): the cycle latches it and writes 0 V in
  /// that same sample, before anything the update computed reaches an amplifier.
  /// @note Real-time safe.
  [[nodiscard]] virtual FaultInfo fault() const noexcept { return {}; }

  /// Active-set iterations the last update() spent (0 without a QP). @note Real-time safe.
  [[nodiscard]] virtual int last_qp_iterations() const noexcept { return 0; }
};

/// The law of a control scheme: forwards to mpc::Scheme. The scheme must outlive it.
class SchemeLaw final : public CycleLaw {
 public:
  explicit SchemeLaw(mpc::Scheme& scheme) noexcept : scheme_(&scheme) {}

  /// @note Real-time safe.
  void reset(const mpc::Vec2& y, const mpc::Vec2& u_held) noexcept override {
    scheme_->reset(y, u_held);
  }
  /// @note Real-time safe: the scheme's update (allocation-free, tested).
  [[nodiscard]] mpc::DmcStatus update(const mpc::Vec2& y, mpc::Vec2& u) noexcept override {
    return scheme_->update(y, u);
  }
  /// @note Real-time safe.
  void commit(const mpc::Vec2& u_applied) noexcept override { scheme_->commit(u_applied); }

  /// @note Real-time safe.
  [[nodiscard]] int last_qp_iterations() const noexcept override {
    return scheme_->last_qp_iterations();
  }

 private:
  mpc::Scheme* scheme_;
};

}  // namespace flexctl::runtime
