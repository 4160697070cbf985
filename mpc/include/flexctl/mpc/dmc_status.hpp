#pragma once

/// @file
/// The outcome of one DMC control step, shared by the controller, its constrained solve and the
/// schemes that compose controllers.

#include <cstdint>
#include <string_view>

namespace flexctl::mpc {

/// Outcome of one control step. Constrained and iteration-limit outcomes are normal operation.
/// The enumerators are ordered by severity: a scheme of several controllers reports the largest.
enum class DmcStatus : std::uint8_t {
  kUnconstrained,   ///< the unconstrained move satisfied every limit (or no limits are set)
  kConstrained,     ///< the constrained optimum was found by the active-set solve
  kIterationLimit,  ///< the QP gave no solution within its iteration cap; the documented
                    ///< fallback move was used (see ConstrainedDmc)
  kNonFiniteInput,  ///< a measurement was not finite; the moves are zero
};
inline constexpr int kDmcStatusCount = 4;

/// Name of a status as used in JSON and telemetry. @note Real-time safe.
[[nodiscard]] std::string_view to_string(DmcStatus s) noexcept;

}  // namespace flexctl::mpc
