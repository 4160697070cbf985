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

#include "flexctl/app/metrics.hpp"
#include "flexctl/config/config.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "flexctl/hal/daq.hpp"
#include "flexctl/mpc/scheme.hpp"
#include "flexctl/runtime/cycle.hpp"

namespace flexctl::app {

/// A finished simulated run.
struct SimulationResult {
  mpc::SchemeKind scheme = mpc::SchemeKind::kMP;
  RunMetrics metrics;
  std::array<std::uint64_t, mpc::kDmcStatusCount> dmc_status_counts{};  ///< by DmcStatus
  int max_qp_iterations = 0;  ///< largest runtime::CycleRecord::qp_iterations of the run
  TruthTrace trace;           ///< plant truth on the sub-step grid (Recording::trace)
  std::vector<runtime::CycleRecord> samples;  ///< one per controller sample (Recording::samples)
  bool faulted = false;                 ///< the supervisor latched a fault; outputs were zeroed
  std::string fault;                    ///< what and when, if faulted
  std::uint64_t telemetry_dropped = 0;  ///< 0 by construction (the ring holds the whole run)
};

/// Progress callback: simulated time done and total [s].
using ProgressFn = std::function<void(double done_s, double total_s)>;

/// What a simulated run keeps besides its metrics and counts. Each costs memory that the run
/// faults in, which dominates the run time of a 20 s run on a paravirtualised guest: the trace is
/// five doubles per sub-step (800 kB for 20 s at 1 ms), the samples one runtime::CycleRecord per
/// sample.
struct Recording {
  bool samples = true;  ///< SimulationResult::samples
  bool trace = true;    ///< SimulationResult::trace (the metrics do not need it)
};

/// Runs `kind` for duration_s on the simulated rig of `cfg` with the given step models, through
/// the loop's own runtime::ControlCycle (supervisor included) in stepped time. With a non-empty
/// `telemetry_csv` the run's telemetry goes there in the loop's CSV format. Runs of several
/// schemes on the same models can share `realizations` (see build_scheme). The metrics are
/// computed while the run is stepped (MetricsAccumulator) and equal compute_metrics of the
/// trace bit for bit, whether `keep` asks for the trace or not.
/// @throws std::invalid_argument on a bad setup, std::runtime_error if the CSV cannot be written.
[[nodiscard]] SimulationResult simulate(const config::Config& cfg, const hal::BeamModel& plant,
                                        const mpc::PlantStepModels& models, mpc::SchemeKind kind,
                                        double duration_s, const ProgressFn& progress = {},
                                        const std::string& telemetry_csv = {},
                                        mpc::RealizationCache* realizations = nullptr,
                                        Recording keep = {});

/// Writes the sub-step truth trace (t_s, theta_deg, tip_mm, v_m_v, v_p_v) for the figures.
void write_trace_csv(const std::string& path, const SimulationResult& result);

}  // namespace flexctl::app
