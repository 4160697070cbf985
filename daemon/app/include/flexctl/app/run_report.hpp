#pragma once

/// @file
/// What a finished scheme run reports, one form for every way a run is made: `flexctl run`
/// locally, the service's job, and `flexctl run --socket`, which prints the service's report
/// exactly as the local command prints its own. The JSON form is also the run directory's
/// metrics.json. Not real-time safe.

#include <array>
#include <cstdint>
#include <optional>
#include <string>

#include "flexctl/app/json.hpp"
#include "flexctl/app/json_reader.hpp"
#include "flexctl/app/metrics.hpp"
#include "flexctl/mpc/dmc_status.hpp"
#include "flexctl/runtime/loop.hpp"
#include "flexctl/runtime/record_sink.hpp"

namespace flexctl::app {

/// Counts what the law did over a run, from its records: the simulate --json fields
/// `qp_status_counts` and `qp_max_iterations`. A RecordSink downstream of the telemetry writer.
class LawStatusCounter final : public runtime::RecordSink {
 public:
  /// @note Not real-time safe (meant for the telemetry writer's thread), but allocation-free.
  void push(const runtime::CycleRecord& rec) noexcept override;
  [[nodiscard]] const std::array<std::uint64_t, mpc::kDmcStatusCount>& counts() const noexcept {
    return counts_;
  }
  [[nodiscard]] int max_iterations() const noexcept { return max_iterations_; }

 private:
  std::array<std::uint64_t, mpc::kDmcStatusCount> counts_{};
  int max_iterations_ = 0;
};

/// A RecordSink that hands every record to two others, in order.
class SinkPair final : public runtime::RecordSink {
 public:
  SinkPair(runtime::RecordSink& first, runtime::RecordSink* second) noexcept
      : first_(&first), second_(second) {}
  void push(const runtime::CycleRecord& rec) noexcept override {
    first_->push(rec);
    if (second_ != nullptr) second_->push(rec);
  }

 private:
  runtime::RecordSink* first_;
  runtime::RecordSink* second_;
};

/// A finished scheme run.
struct RunReport {
  std::string scheme;   ///< "MP", ...
  std::string backend;  ///< "sim", "comedi"
  /// Table 4 metrics, from the truth of the simulated rig; empty on hardware.
  std::optional<RunMetrics> metrics;
  std::array<std::uint64_t, mpc::kDmcStatusCount> dmc_status_counts{};
  int max_qp_iterations = 0;
  runtime::LoopStats loop;     ///< of the run's loop (the `loop` object)
  std::string exit;            ///< to_string(runtime::LoopExit)
  int exit_code = 0;           ///< the process exit code of the run (0, 3 or 1)
  std::string fault;           ///< the fault and its numbers; empty when none
  bool outputs_zeroed = true;  ///< 0 V confirmed on every output after the run
  std::string run_dir;         ///< the run's directory
  std::string telemetry;       ///< its telemetry CSV
  std::string model;           ///< the model file the controllers used, or "exact"
};

/// The `run --json` object: `{"runs":[{scheme, backend, metrics..., qp_status_counts,
/// qp_max_iterations, faulted}], "loop":{...}, "exit", "fault", "outputs_zeroed", "run_dir",
/// "telemetry", "model"}`.
[[nodiscard]] std::string run_report_json(const RunReport& r);

/// The run directory's metrics.json: the simulate --json object of the run,
/// `{"runs":[{scheme, metrics..., qp_status_counts, qp_max_iterations, faulted}]}`.
[[nodiscard]] std::string run_metrics_json(const RunReport& r);

/// A report back from its JSON (what `run --socket` gets from the service).
/// @throws std::runtime_error naming the member that is missing or of the wrong type.
[[nodiscard]] RunReport run_report_from_json(const JsonValue& v);

/// The lines `flexctl run` prints for people.
[[nodiscard]] std::string format_run_report(const RunReport& r);

}  // namespace flexctl::app
