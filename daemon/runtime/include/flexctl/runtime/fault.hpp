#pragma once

/// @file
/// Faults: why the outputs were zeroed, and the numbers behind it. Latched by the supervisor,
/// reported by a law, carried by every cycle record and the fault report.

#include <cstdint>
#include <limits>
#include <string_view>

#include "flexctl/hal/daq.hpp"

namespace flexctl::runtime {

/// Why the supervisor zeroed the outputs. The first fault latches; later ones are not recorded.
enum class Fault : std::uint8_t {
  kNone,
  kSensorRail,        ///< an input ADC code sat at a rail (read returned IoStatus::kSaturated)
  kSensorStuck,       ///< an input read the same value `stuck_samples` times in a row (see rule)
  kNonFiniteInput,    ///< an input was NaN or infinite
  kAngleLimit,        ///< |theta| > supervisor.theta_limit_deg
  kVibrationLimit,    ///< |vibration signal| > supervisor.vibration_limit_v
  kDaqReadError,      ///< the DAQ read failed
  kDaqWriteError,     ///< the DAQ write failed (output state unknown)
  kDaqTimeout,        ///< the DAQ did not answer within its budget
  kOverrunBurst,      ///< `loop.overrun_burst` overruns in a row
  kNonFiniteOutput,   ///< the controller produced a NaN or infinite move
  kQpIterationBurst,  ///< `supervisor.qp_iteration_limit_burst` QP iteration limits in a row
  kInternalError,     ///< an exception reached the loop wrapper
  kTravelLimit,       ///< identification: |theta| > identification.travel_limit_deg
  kTelemetryWrite,    ///< the telemetry CSV could not be written (disk full...): no record
};

/// The last Fault, for code that goes over all of them.
inline constexpr Fault kLastFault = Fault::kTelemetryWrite;

/// Name of a fault as used in telemetry, fault reports and JSON. @note Real-time safe.
[[nodiscard]] std::string_view to_string(Fault f) noexcept;

/// Input channels as the supervisor numbers them (the order of `mpc::Vec2` y).
enum class InputChannel : std::int8_t { kNone = -1, kTheta = 0, kVibration = 1 };

/// "theta", "vibration", "-". @note Real-time safe.
[[nodiscard]] std::string_view to_string(InputChannel c) noexcept;

/// Numbers behind a latched fault, for the fault report (sample and time are the cycle's).
struct FaultInfo {
  Fault fault = Fault::kNone;
  InputChannel channel = InputChannel::kNone;               ///< input concerned, if any
  double value = std::numeric_limits<double>::quiet_NaN();  ///< offending value [unit of limit]
  double limit = std::numeric_limits<double>::quiet_NaN();  ///< limit it crossed
  hal::IoStatus io = hal::IoStatus::kOk;                    ///< DAQ status, for DAQ faults
  std::uint64_t count = 0;  ///< run length, for burst faults; errno, for kTelemetryWrite
};

}  // namespace flexctl::runtime
