#pragma once

/// @file
/// One scheme run on a rig with its run directory: what `flexctl run` does locally and what the
/// service's run slot does for a `run` request, one definition for both. It builds the law and
/// the loop, writes the effective configuration and run.json before the first sample, counts
/// and measures the run from its records as they arrive (off the real-time thread), and at the
/// end writes metrics.json and the final run.json and returns the RunReport. Not real-time safe
/// (setup); the loop it starts is.

#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include "flexctl/app/metrics.hpp"
#include "flexctl/app/rig.hpp"
#include "flexctl/app/run_dir.hpp"
#include "flexctl/app/run_report.hpp"
#include "flexctl/config/config.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "flexctl/mpc/scheme.hpp"
#include "flexctl/mpc/step_model.hpp"
#include "flexctl/runtime/loop.hpp"
#include "flexctl/runtime/scheme_law.hpp"

namespace flexctl::app {

/// The step models a run's controllers use, and where they came from.
struct ModelChoice {
  mpc::PlantStepModels models;
  std::string path;      ///< the model file, empty for the exact models
  std::string checksum;  ///< its checksum, empty for the exact models
};

/// The models of `model_path` for `cfg` (step_models_for: checked whole), or the exact models
/// of `plant` when empty. @throws std::invalid_argument as step_models_for does.
[[nodiscard]] ModelChoice choose_models(const config::Config& cfg, const hal::BeamModel& plant,
                                        const std::string& model_path);

/// How a scheme run is run.
struct SchemeRunSpec {
  mpc::SchemeKind scheme = mpc::SchemeKind::kMP;
  double duration_s = 0.0;  ///< [s]; 0 = until stopped
  bool force = false;       ///< arm a tuning the analysis predicts unstable
  runtime::LoopMode mode = runtime::LoopMode::kRealTime;
  std::string command = "run";  ///< run.json's `command` ("run", "serve run")
  bool handle_signals = true;   ///< RunOptions::handle_signals
  bool lock_memory = true;
  bool hold_dma_latency = true;
};

/// A scheme run. Lifecycle: construct (checks the tuning, builds everything, writes the files
/// a run starts with; nothing has touched the DAQ yet) -> start() -> running() while the loop
/// runs (request_stop, request_setpoint from any thread) -> finish() (joins, writes the files a
/// run ends with) -> the report. The configuration, rig and run directory must outlive it.
class SchemeRun {
 public:
  /// `cfg` is the run's configuration (its motion.setpoint_deg is the starting setpoint).
  /// @throws std::invalid_argument on a refused tuning (unstable without `force`) or a bad
  /// setting, std::runtime_error when the run's files cannot be written.
  SchemeRun(const config::Config& cfg, const hal::BeamModel& plant, Rig& rig,
            const ModelChoice& models, std::filesystem::path dir, SchemeRunSpec spec);
  SchemeRun(const SchemeRun&) = delete;
  SchemeRun& operator=(const SchemeRun&) = delete;
  ~SchemeRun();

  /// Arms at the first sample and starts the loop (runtime::RtLoop::start, same exceptions).
  void start();
  [[nodiscard]] bool running() const noexcept { return loop_->running(); }
  void request_stop() noexcept { loop_->request_stop(); }
  /// The new setpoint [deg] at the next sample, kept for run.json. The caller checks it
  /// against the configuration's rules (config::check_setpoint).
  void request_setpoint(double theta_sp_deg);

  /// Joins the loop, writes metrics.json and the final run.json, and returns the report; the
  /// outputs are at 0 V. Idempotent. @note Not real-time safe.
  const RunReport& finish();

  [[nodiscard]] const runtime::RtLoop& loop() const noexcept { return *loop_; }
  [[nodiscard]] const runtime::SchemeLaw& law() const noexcept { return *law_; }
  [[nodiscard]] const std::filesystem::path& dir() const noexcept { return dir_; }
  [[nodiscard]] mpc::SchemeKind scheme() const noexcept { return spec_.scheme; }

 private:
  const config::Config& cfg_;
  Rig& rig_;
  std::filesystem::path dir_;
  SchemeRunSpec spec_;
  RunManifest manifest_;
  std::unique_ptr<mpc::Scheme> scheme_;
  std::unique_ptr<runtime::SchemeLaw> law_;
  std::optional<MetricsAccumulator> metrics_;
  LawStatusCounter counts_;
  std::unique_ptr<SinkPair> sinks_;
  std::unique_ptr<runtime::RtLoop> loop_;  // last: joined before what it points to goes
  std::optional<RunReport> report_;
};

}  // namespace flexctl::app
