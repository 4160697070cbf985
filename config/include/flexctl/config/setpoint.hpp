#pragma once

/// @file
/// The rules a joint-angle setpoint must satisfy under a configuration, defined once: config
/// validation applies them to `motion.setpoint_deg`, the service to the setpoint of a run request.

#include "flexctl/config/config.hpp"

namespace flexctl::config {

/// The setpoint rules a setpoint breaks; both can be broken at once. Callers word their own
/// messages, and choose which broken rule to report first.
struct SetpointCheck {
  /// `!(|setpoint| < supervisor.theta_limit_deg)`: reaching the setpoint would trip the
  /// supervisor. A NaN setpoint breaks this rule.
  bool beyond_theta_limit = false;
  /// `controller.constraints.enabled` and the setpoint outside the closed interval
  /// `controller.constraints.theta_min_deg..theta_max_deg`.
  bool outside_constraints = false;

  /// True if no rule is broken.
  [[nodiscard]] bool ok() const noexcept { return !beyond_theta_limit && !outside_constraints; }
};

/// Checks `setpoint_deg` [deg] against the limits in `config`; `config.motion.setpoint_deg` is
/// not read, so a request can be checked before it is copied into a configuration.
/// @note Real-time safe: noexcept, allocation-free.
[[nodiscard]] SetpointCheck check_setpoint(const Config& config, double setpoint_deg) noexcept;

}  // namespace flexctl::config
