#pragma once

/// @file
/// The effective configuration of flexctl: plain structs aggregated from the modules' own
/// parameter structs, loaded from YAML (a preset, an optional partial file, `--set` overrides).
/// This module is the only user of yaml-cpp.

#include <cstdint>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "flexctl/hal/plant_params.hpp"
#include "flexctl/mpc/params.hpp"

namespace flexctl::config {

/// What the loop does when SCHED_FIFO, mlockall or the latency request cannot be had.
enum class RealtimePolicy : std::uint8_t {
  kEnforce,     ///< refuse to start and name the missing capability or limit
  kBestEffort,  ///< warn and run at normal priority
};

/// Real-time loop settings (`loop.*`).
struct LoopParams {
  double period_ms = 10.0;  ///< Ts [ms]
  RealtimePolicy realtime = RealtimePolicy::kBestEffort;
  int priority = 80;      ///< SCHED_FIFO priority (1..99)
  int cpu = -1;           ///< CPU to pin the RT thread to; -1 = no affinity
  int overrun_burst = 5;  ///< consecutive overruns that trip a fault
};

/// Motion task (`motion.*`).
struct MotionParams {
  double setpoint_deg = 45.0;  ///< joint angle setpoint theta_sp [deg]
};

/// Safety supervisor limits (`supervisor.*`).
struct SupervisorParams {
  double theta_limit_deg = 120.0;     ///< |theta| beyond this trips a fault [deg]
  double vibration_limit_v = 9.5;     ///< |vibration signal| beyond this trips a fault [V]
  int stuck_samples = 200;            ///< identical raw readings in a row that count as stuck
  int qp_iteration_limit_burst = 10;  ///< QP iteration-limit samples in a row that trip a fault
  int history_cycles = 200;           ///< cycles kept for the fault report
};

/// Telemetry (`telemetry.*`).
struct TelemetryParams {
  int ring_capacity = 65536;  ///< records the SPSC ring holds before it drops (and counts)
  /// The service keeps at most this many run directories under its state directory's runs/,
  /// deleting the oldest (logged); 0 = no limit.
  int keep_runs = 200;
  /// ... and at most this many bytes of them [bytes]; 0 = no limit.
  std::uint64_t keep_bytes = 20'000'000'000ULL;
};

/// Open-loop identification plan (`identification.*`).
struct IdentificationParams {
  double motor_amplitude_v = 2.0;  ///< v_m pulse amplitude at the actuator [V]
  double pzt_amplitude_v = 100.0;  ///< v_p step amplitude at the actuator [V]
  double motor_pulse_s = 0.5;      ///< v_m pulse width [s]
  double hold_s = 30.0;            ///< hold after each step [s]
  double rest_s = 5.0;             ///< rest before each step [s]
  int repeats = 3;                 ///< repeats per MV
  double travel_limit_deg = 60.0;  ///< |theta| beyond this aborts the plan [deg]
  bool prbs = false;               ///< PRBS excitation instead of pulses
};

/// The effective configuration.
struct Config {
  std::string preset = "lab-rig";  ///< preset this configuration starts from
  std::string rig_name = "flexctl-rig";
  hal::PlantParams plant;
  hal::AmplifiersParams amplifiers;
  hal::DaqParams daq;
  hal::SimParams sim;
  LoopParams loop;
  MotionParams motion;
  mpc::ControllerParams controller;
  SupervisorParams supervisor;
  TelemetryParams telemetry;
  IdentificationParams identification;
};

/// A configuration that is malformed, has unknown keys, wrong types or values out of range.
/// The message names the key path, the value, what was expected and the file:line.
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Where the effective configuration comes from, in order of precedence (last wins).
struct LoadRequest {
  std::string preset;                  ///< `--preset`; empty = the file's `preset:` or lab-rig
  std::string config_file;             ///< `--config`; empty = none
  std::vector<std::string> overrides;  ///< `--set key.path=value`, applied in order
};

/// Names of the built-in presets.
[[nodiscard]] std::vector<std::string> preset_names();

/// Loads, merges and validates. @throws ConfigError. @note Not real-time safe.
[[nodiscard]] Config load(const LoadRequest& request);

/// `load` with the configuration file's text given instead of read: `config_text` takes the
/// place of the file, with the same checks and messages, and `request.config_file` only names it
/// in them (empty: "config text"). @throws ConfigError. @note Not real-time safe.
[[nodiscard]] Config load_text(const LoadRequest& request, std::string_view config_text);

/// The configuration as YAML that `load` reads back to an equal Config. @note Not real-time safe.
[[nodiscard]] std::string to_yaml(const Config& config);

/// "fnv1a64:<16 hex digits>" of to_yaml(config): equal for equal configurations, so results
/// computed from two configurations can be told apart without carrying either. Not
/// cryptographic. @note Not real-time safe.
[[nodiscard]] std::string fingerprint(const Config& config);

}  // namespace flexctl::config
