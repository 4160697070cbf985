#pragma once

/// @file
/// A control scheme as the cycle's law.

#include <span>
#include <string_view>

#include "flexctl/mpc/scheme.hpp"
#include "flexctl/runtime/law.hpp"

namespace flexctl::runtime {

/// The law of a control scheme: forwards to mpc::Scheme and turns its DmcStatus into the cycle's
/// outcome (status = the DmcStatus, named as mpc::to_string names it; kIterationLimit is a solver
/// limit; kNonFiniteInput is Fault::kNonFiniteInput). The scheme must outlive it.
class SchemeLaw final : public CycleLaw {
 public:
  explicit SchemeLaw(mpc::Scheme& scheme) noexcept : scheme_(&scheme) {}

  /// @note Real-time safe.
  void reset(const mpc::Vec2& y, const mpc::Vec2& u_held) noexcept override;
  /// @note Real-time safe: the scheme's update (allocation-free, tested).
  [[nodiscard]] LawOutcome update(const mpc::Vec2& y, mpc::Vec2& u) noexcept override;
  /// @note Real-time safe.
  void commit(const mpc::Vec2& u_applied) noexcept override;
  /// "unconstrained", "constrained", "iteration_limit", "non_finite_input".
  /// @note Real-time safe.
  [[nodiscard]] std::span<const std::string_view> status_names() const noexcept override;
  /// The scheme's theta setpoint (its PDT leads there from the present measurement).
  /// @note Real-time safe.
  bool set_setpoint(double theta_sp_v) noexcept override {
    scheme_->set_setpoint(theta_sp_v);
    return true;
  }

  [[nodiscard]] mpc::Scheme& scheme() const noexcept { return *scheme_; }

 private:
  mpc::Scheme* scheme_;
};

}  // namespace flexctl::runtime
