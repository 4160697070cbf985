#pragma once

/// @file
/// The JSON form of run results, one definition each, shared by every command and the service
/// that prints them (`run --json`, `simulate --json`, `status`). Not real-time safe.

#include <array>
#include <cstdint>

#include "flexctl/app/json.hpp"
#include "flexctl/app/metrics.hpp"
#include "flexctl/mpc/dmc_status.hpp"
#include "flexctl/runtime/loop.hpp"

namespace flexctl::app {

/// Writes `"loop": {period_us, cycles, overruns, wake_latency_us{p50,p99,max},
/// compute_us{p50,p99,max}, telemetry_dropped, exit, fault, sched_fifo, memory_locked}` into
/// the open object of `w`.
void write_loop_json(JsonWriter& w, const runtime::LoopStats& stats);

/// Writes the metrics of kMetricFields under their names, in that order (`tip_max_14_15_mm,
/// tip_max_after_rotation_mm, damping_ratio_pct, theta_final_deg, rotation_time_s, motor_v_peak,
/// pzt_v_peak, mean_angular_velocity_deg_s`), into the open object of `w` (a metric the run does
/// not define is null).
void write_metrics_json(JsonWriter& w, const RunMetrics& m);

/// Writes `"qp_status_counts": {<DmcStatus name>: samples, ...}, "qp_max_iterations": n` into the
/// open object of `w`: how often each law outcome occurred and the largest QP iteration count.
void write_qp_json(JsonWriter& w, const std::array<std::uint64_t, mpc::kDmcStatusCount>& counts,
                   int max_iterations);

}  // namespace flexctl::app
