#pragma once

/// @file
/// The Comedi backend of the Daq: a 16-bit (or any) Comedi board through libcomedi, software
/// timed, one instruction list per phase of a sample.

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "flexctl/hal/daq.hpp"
#include "flexctl/hal/plant_params.hpp"

namespace flexctl::hal {

/// Where the conversion polynomials of one channel come from.
enum class CalibrationSource : std::uint8_t {
  kSoftcal,  ///< polynomial of a comedi_soft_calibrate file (boards with SDF_SOFT_CALIBRATED)
  kHardcal,  ///< the nominal line of the range and maxdata (boards calibrated in hardware)
};

/// "softcal" or "hardcal". @note Real-time safe.
[[nodiscard]] std::string_view to_string(CalibrationSource s) noexcept;

/// The four channels the rig uses, in the order of the `daq.*` keys.
enum class DaqChannel : std::uint8_t { kThetaIn, kStrainIn, kMotorOut, kPztOut };

/// Raw codes of the last sample (for telemetry and diagnostics).
struct ComediCodes {
  std::uint32_t theta_in = 0;   ///< last code read on daq.theta_in
  std::uint32_t strain_in = 0;  ///< last code read on daq.strain_in
  std::uint32_t motor_out = 0;  ///< last code written on daq.motor_out
  std::uint32_t pzt_out = 0;    ///< last code written on daq.pzt_out
};

/// Daq on a Comedi device.
///
/// Construction (may throw std::runtime_error naming the device, key, channel or file):
/// - `comedi_open(daq.device)`, then an exclusive `flock` on the device file and `comedi_lock`
///   on the analog input and output subdevices: a second process (or a second ComediDaq) is
///   refused with the reason, never allowed to share the card;
/// - the AI and AO subdevices are found by type; every `daq.*.channel` must exist and each
///   `[min_v, max_v]` must be one of the channel's ranges exactly (`comedi_find_range`, then the
///   limits compared): a wider range would silently move the saturation rails;
/// - calibration, once: per channel the softcal polynomial when the subdevice is
///   SDF_SOFT_CALIBRATED and the calibration file (`daq.calibration_file`, else libcomedi's
///   default path) parses, names this driver and board, and has a polynomial for the channel
///   and range; otherwise the hardcal (nominal) line. A configured file that is missing, does not
///   parse or names another board is an error; the default path may be absent, but a file there
///   that does not parse or names another board is an error too;
/// - both outputs are written to 0 V, so the amplifiers start from a known state.
///
/// Per sample (allocation-free, no exceptions): one prebuilt `comedi_insn[4]` in the order
/// READ theta, READ strain, WRITE motor, WRITE pzt, run as two `comedi_do_insnlist` calls:
/// `read()` runs the two reads, `write()` the two writes. They stay two calls because the loop
/// computes the outputs from the inputs of the same sample; one combined list would hold every
/// output back by a full period (a delay the sim backend and the DMC models do not have).
/// Error rule: the kernel fails the whole list at the first failing instruction, after the
/// earlier ones ran; a read list that fails is kReadError and leaves the inputs untouched, a
/// write list that fails is kWriteError with the applied outputs unknown (NaN) because the
/// first write may have reached the DAC. `last_errno()` keeps the errno.
/// Codes 0 and >= maxdata set the saturation flag of the input. Output volts are clamped to the
/// channel's range, converted with the FROM polynomial, rounded and clamped to [0, maxdata]
/// (`comedi_from_physical` would wrap a negative value to a huge unsigned code); any clamp
/// makes the write kSaturated.
///
/// Destruction writes 0 V on both outputs, unlocks and closes.
class ComediDaq final : public Daq {
 public:
  /// Opens and configures `daq.device` with the channels, ranges and calibration file of `daq`.
  /// @throws std::runtime_error with the device path, config key and numbers. Not real-time safe.
  ComediDaq(const DaqParams& daq, const AmplifiersParams& amplifiers);
  ~ComediDaq() override;

  /// Multi-line report for `flexctl daq-info`: device, driver, board, every subdevice (index,
  /// type, channels, maxdata, ranges), the channels in use with their range and calibration
  /// source, and the calibration file. Not real-time safe.
  [[nodiscard]] std::string describe() const;

  /// Calibration source of one channel. @note Real-time safe.
  [[nodiscard]] CalibrationSource calibration_source(DaqChannel channel) const noexcept;
  /// The calibration file the softcal polynomials came from; empty when none was used.
  [[nodiscard]] const std::string& calibration_file() const noexcept;
  /// Index of the analog input subdevice. @note Real-time safe.
  [[nodiscard]] unsigned ai_subdevice() const noexcept;
  /// Index of the analog output subdevice. @note Real-time safe.
  [[nodiscard]] unsigned ao_subdevice() const noexcept;
  /// Codes of the last successful read and of the last write attempt. @note Real-time safe.
  [[nodiscard]] ComediCodes last_codes() const noexcept;
  /// errno of the last failed read or write (0 if none failed yet). @note Real-time safe.
  [[nodiscard]] int last_errno() const noexcept;

 protected:
  IoStatus do_read(DaqInputs& in) noexcept override;
  IoStatus do_write(double motor_daq_v, double pzt_daq_v, double& motor_applied_daq_v,
                    double& pzt_applied_daq_v) noexcept override;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace flexctl::hal
