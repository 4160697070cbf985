#pragma once

/// @file
/// The DAQ hardware abstraction: one sample of inputs and outputs in physical units.
///
/// Lifecycle: construction opens and configures the backend (may throw std::runtime_error naming
/// the channel, range or file); `read()` / `write()` move one sample; `make_safe()` writes 0 V on
/// every output and is safe to call at any time, repeatedly, from any exit path. The public
/// methods are non-virtual and do the checks every backend needs (finite values, saturation,
/// clamping to amplifier limits); backends implement a few small hooks.

#include <cstdint>
#include <string_view>

#include "flexctl/hal/plant_params.hpp"

namespace flexctl::hal {

/// Outcome of one read or write. Saturation is an outcome, not an error: the supervisor decides.
enum class IoStatus : std::uint8_t {
  kOk,
  kSaturated,   ///< an input code sat at 0 or maxdata (or an output was clamped)
  kNonFinite,   ///< a converted input was NaN or infinite
  kReadError,   ///< the backend failed to read (value not updated)
  kWriteError,  ///< the backend failed to write (outputs state unknown: make safe)
  kTimeout,     ///< the backend did not answer within its budget
};

/// Human-readable name of an IoStatus. @note Real-time safe.
[[nodiscard]] std::string_view to_string(IoStatus s) noexcept;

/// Measured inputs of one sample, in sensor volts after DAQ conversion.
struct DaqInputs {
  double v_theta_v = 0.0;  ///< potentiometer signal V_theta [V]
  double v_vib_v = 0.0;    ///< vibration sensor signal (V_oc of the PVDF or strain bridge) [V]
  bool theta_saturated = false;   ///< the theta ADC code sat at a rail
  bool vib_saturated = false;     ///< the vibration ADC code sat at a rail
};

/// Commanded outputs of one sample, in actuator volts (after the amplifier).
struct DaqOutputs {
  double v_m_v = 0.0;  ///< motor voltage v_m [V]
  double v_p_v = 0.0;  ///< PZT voltage v_p [V]
};

/// Abstract DAQ with a non-virtual public face (ros2_control's trigger_read pattern).
class Daq {
 public:
  explicit Daq(const AmplifiersParams& amplifiers) : amplifiers_(amplifiers) {}
  virtual ~Daq() = default;
  Daq(const Daq&) = delete;
  Daq& operator=(const Daq&) = delete;

  /// Reads both inputs of one sample. Non-finite values are reported, never passed on silently.
  /// @note Real-time safe: noexcept, allocation-free.
  [[nodiscard]] IoStatus read(DaqInputs& in) noexcept;

  /// Writes both outputs, clamped to the amplifier limits. `applied` receives what the actuator
  /// actually gets (after clamping and, on backends that model it, DAC quantisation).
  /// A non-finite command writes 0 V and returns kWriteError.
  /// @note Real-time safe: noexcept, allocation-free.
  [[nodiscard]] IoStatus write(const DaqOutputs& cmd, DaqOutputs& applied) noexcept;

  /// Writes 0 V on every output; idempotent. Returns the status of the zeroing write.
  /// @note Real-time safe.
  IoStatus make_safe() noexcept;

  /// Amplifier gains and limits this DAQ applies.
  [[nodiscard]] const AmplifiersParams& amplifiers() const noexcept { return amplifiers_; }

 protected:
  /// Backend hook: read both inputs in sensor volts. @note Must be real-time safe.
  virtual IoStatus do_read(DaqInputs& in) noexcept = 0;
  /// Backend hook: write DAQ-side volts (actuator volts / amplifier gain); `applied_daq_v`
  /// receives the DAQ-side volts really produced. @note Must be real-time safe.
  virtual IoStatus do_write(double motor_daq_v, double pzt_daq_v, double& motor_applied_daq_v,
                            double& pzt_applied_daq_v) noexcept = 0;

 private:
  AmplifiersParams amplifiers_;
};

}  // namespace flexctl::hal
