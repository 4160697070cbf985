#include "flexctl/runtime/fault.hpp"

namespace flexctl::runtime {

std::string_view to_string(Fault f) noexcept {
  switch (f) {
    case Fault::kNone:
      return "none";
    case Fault::kSensorRail:
      return "sensor_rail";
    case Fault::kSensorStuck:
      return "sensor_stuck";
    case Fault::kNonFiniteInput:
      return "non_finite_input";
    case Fault::kAngleLimit:
      return "angle_limit";
    case Fault::kVibrationLimit:
      return "vibration_limit";
    case Fault::kDaqReadError:
      return "daq_read_error";
    case Fault::kDaqWriteError:
      return "daq_write_error";
    case Fault::kDaqTimeout:
      return "daq_timeout";
    case Fault::kOverrunBurst:
      return "overrun_burst";
    case Fault::kNonFiniteOutput:
      return "non_finite_output";
    case Fault::kQpIterationBurst:
      return "qp_iteration_burst";
    case Fault::kInternalError:
      return "internal_error";
    case Fault::kTravelLimit:
      return "travel_limit";
    case Fault::kTelemetryWrite:
      return "telemetry_write";
  }
  return "unknown";
}

std::string_view to_string(InputChannel c) noexcept {
  switch (c) {
    case InputChannel::kNone:
      return "-";
    case InputChannel::kTheta:
      return "theta";
    case InputChannel::kVibration:
      return "vibration";
  }
  return "unknown";
}

}  // namespace flexctl::runtime
