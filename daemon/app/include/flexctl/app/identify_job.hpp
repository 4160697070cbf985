#pragma once

/// @file
/// One identification with its run directory: what `flexctl identify` does locally and what
/// the service's run slot does for an `identify` request. It plays the plan through the loop
/// (IdentificationRun), and at the end estimates the models off the real-time thread, writes
/// the model file (atomically) into the run directory and to the caller's path, and returns
/// the report `identify` prints. Not real-time safe (setup and estimation).

#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include "flexctl/app/identify.hpp"
#include "flexctl/app/rig.hpp"
#include "flexctl/app/run_dir.hpp"
#include "flexctl/config/config.hpp"

namespace flexctl::app {

/// What a finished identification reports.
struct IdentifyReport {
  int exit_code = 0;  ///< 0 model written, 3 ended by a fault, 2 nothing estimable, 1 bug
  bool model_written = false;
  std::string model_path;  ///< where the model went (the caller's path, else the run dir's)
  std::string run_dir;
  std::string json;   ///< the `identify --json` object
  std::string text;   ///< what `identify` prints for people (the table, or why none)
  std::string error;  ///< the fault or the estimation's reason, for logs; empty on success
  std::optional<identification::Identification> id;  ///< the estimate, when there is one
};

/// How an identification is run.
struct IdentifySpec {
  runtime::LoopMode mode = runtime::LoopMode::kRealTime;
  std::string command = "identify";  ///< run.json's `command`
  /// Also write the model here (the local --out, the service's models/ file); empty: only the
  /// run directory's model.yaml.
  std::filesystem::path model_out;
  bool handle_signals = true;
  bool lock_memory = true;
  bool hold_dma_latency = true;
};

/// An identification. Lifecycle as SchemeRun: construct (plan checked, files started, nothing
/// driven yet) -> start() -> running() -> finish() -> the report.
class IdentifyJob {
 public:
  /// @throws std::invalid_argument naming the `identification.*` / `controller.*` key on a bad
  /// plan or a model the file could not hold, std::runtime_error when files cannot be written.
  IdentifyJob(const config::Config& cfg, Rig& rig, std::filesystem::path dir, IdentifySpec spec);
  IdentifyJob(const IdentifyJob&) = delete;
  IdentifyJob& operator=(const IdentifyJob&) = delete;
  ~IdentifyJob();

  void start();
  [[nodiscard]] bool running() const noexcept { return run_->running(); }
  void request_stop() noexcept { run_->request_stop(); }
  /// Joins the plan's loop; on a complete plan estimates and writes the model. Idempotent.
  const IdentifyReport& finish();

  [[nodiscard]] const IdentificationRun& run() const noexcept { return *run_; }
  [[nodiscard]] const std::filesystem::path& dir() const noexcept { return dir_; }
  /// Where the model will go.
  [[nodiscard]] std::filesystem::path model_path() const;

 private:
  const config::Config& cfg_;
  std::filesystem::path dir_;
  IdentifySpec spec_;
  RunManifest manifest_;
  std::unique_ptr<IdentificationRun> run_;
  std::chrono::steady_clock::time_point wall0_;
  std::optional<IdentifyReport> report_;
};

}  // namespace flexctl::app
