#pragma once

/// @file
/// Angle units, defined once for every module that speaks degrees: the configuration and the
/// outputs give angles in degrees, the plant and the controllers work in radians and in the
/// potentiometer's volts (V_theta = k_theta theta).

#include <numbers>

namespace flexctl::mpc {

inline constexpr double kRadToDeg = 180.0 / std::numbers::pi;  ///< [deg / rad]
inline constexpr double kDegToRad = std::numbers::pi / 180.0;  ///< [rad / deg]

/// The joint angle [deg] that a potentiometer voltage v_theta_v [V] measures, for a gain
/// k_theta_v_per_rad [V / rad] (> 0). @note Real-time safe.
[[nodiscard]] constexpr double theta_deg_of(double v_theta_v, double k_theta_v_per_rad) noexcept {
  return v_theta_v / k_theta_v_per_rad * kRadToDeg;
}

/// The potentiometer voltage [V] of a joint angle theta_deg [deg], for a gain
/// k_theta_v_per_rad [V / rad]. @note Real-time safe.
[[nodiscard]] constexpr double v_theta_of(double theta_deg, double k_theta_v_per_rad) noexcept {
  return k_theta_v_per_rad * theta_deg * std::numbers::pi / 180.0;
}

}  // namespace flexctl::mpc
