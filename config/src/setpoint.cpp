#include "flexctl/config/setpoint.hpp"

#include <cmath>

namespace flexctl::config {

SetpointCheck check_setpoint(const Config& config, double setpoint_deg) noexcept {
  const auto& k = config.controller.constraints;
  SetpointCheck check;
  // Written as !(a < b) so that NaN breaks the rule instead of passing it.
  check.beyond_theta_limit = !(std::abs(setpoint_deg) < config.supervisor.theta_limit_deg);
  check.outside_constraints =
      k.enabled && (setpoint_deg < k.theta_min_deg || setpoint_deg > k.theta_max_deg);
  return check;
}

}  // namespace flexctl::config
