#pragma once

/// @file
/// The stepped runner behind `flexctl simulate`: the control scheme on the simulated rig in
/// stepped time, faster than real time. y is measured at t_k, u(t_k) is applied with no delay
/// and held for Ts while the plant is sub-stepped. Not real-time safe as a whole (it records
/// the run), but the per-sample path it drives is the same as the loop's.

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "flexctl/config/config.hpp"
#include "flexctl/daemon/metrics.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "flexctl/hal/daq.hpp"
#include "flexctl/mpc/scheme.hpp"

namespace flexctl::daemon {

/// One controller sample of a simulated run (a telemetry row).
struct SampleRecord {
  std::uint64_t sample = 0;
  double t_s = 0.0;        ///< [s]
  double theta_deg = 0.0;  ///< true joint angle [deg]
  double tip_mm = 0.0;     ///< true elastic tip deflection [mm]
  hal::DaqInputs y;        ///< measured V_theta, V_vib [V]
  hal::DaqOutputs u_cmd;   ///< commanded actuator voltages [V]
  hal::DaqOutputs u;       ///< applied actuator voltages [V]
  hal::IoStatus read_status = hal::IoStatus::kOk;
  hal::IoStatus write_status = hal::IoStatus::kOk;
  mpc::DmcStatus dmc_status = mpc::DmcStatus::kUnconstrained;
};

/// A finished simulated run.
struct SimulationResult {
  mpc::SchemeKind scheme = mpc::SchemeKind::kMP;
  RunMetrics metrics;
  std::array<std::uint64_t, mpc::kDmcStatusCount> dmc_status_counts{};  ///< by DmcStatus
  TruthTrace trace;                   ///< plant truth on the sub-step grid
  std::vector<SampleRecord> samples;  ///< one per controller sample
  bool faulted = false;               ///< the DAQ reported an error; outputs were zeroed
  std::string fault;                  ///< what and when, if faulted
};

/// Progress callback: simulated time done and total [s].
using ProgressFn = std::function<void(double done_s, double total_s)>;

/// Runs `kind` for duration_s on the simulated rig of `cfg` with the given step models.
/// @throws std::invalid_argument on a bad setup.
[[nodiscard]] SimulationResult simulate(const config::Config& cfg, const hal::BeamModel& plant,
                                        const mpc::PlantStepModels& models, mpc::SchemeKind kind,
                                        double duration_s, const ProgressFn& progress = {});

/// Writes the telemetry CSV of DESIGN.md section 7 for a simulated run: `#` comment lines (units,
/// configuration, git revision, start time), a header row, one row per sample.
/// @throws std::runtime_error naming the file if it cannot be written completely.
void write_telemetry_csv(const std::string& path, const SimulationResult& result,
                         const config::Config& cfg);

/// Writes the sub-step truth trace (t_s, theta_deg, tip_mm, v_m_v, v_p_v) for the figures.
void write_trace_csv(const std::string& path, const SimulationResult& result);

}  // namespace flexctl::daemon
