#pragma once

/// @file
/// The service's run slot: it owns at most one job on the rig at a time (a scheme run or an
/// identification), as an explicit state machine, and returns a summary of every job that ends.
/// No sockets, no protocol: the service feeds it requests and polls it; tests drive it directly.
/// Not real-time code: every method runs on the service thread, never on the loop thread.

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>

#include "flexctl/app/rig.hpp"
#include "flexctl/config/config.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "flexctl/mpc/scheme.hpp"
#include "flexctl/mpc/step_model.hpp"
#include "flexctl/runtime/loop.hpp"
#include "flexctl/runtime/scheme_law.hpp"

namespace flexctl::app {

class IdentificationRun;

/// What a job does on the rig.
enum class JobKind : std::uint8_t {
  kRun,       ///< a control scheme
  kIdentify,  ///< the step-test plan of `identification.*`, then estimation and a model file
};

/// States of the slot.
///
///     kIdle / kFault --start--> kRunning --stop--> kStopping
///          ^                       |                   |
///          +------ poll: reaped ---+-------------------+   (kFault when the job faulted)
///
/// kIdle: no job; the outputs are at 0 V. kRunning: a job's loop drives the rig. kStopping: a
/// stop was asked and the loop is finishing its last (0 V) sample. kFault: no job, and the last
/// one ended by a fault (outputs zeroed); a new job may start, with a new supervisor.
enum class SlotState : std::uint8_t { kIdle, kRunning, kStopping, kFault };

/// "idle", "running", "stopping", "fault".
[[nodiscard]] std::string_view to_string(SlotState s) noexcept;

/// A scheme run to start.
struct RunRequest {
  mpc::SchemeKind scheme = mpc::SchemeKind::kMP;
  std::optional<double> setpoint_deg;  ///< joint-angle setpoint [deg]; empty = motion.setpoint_deg
  double duration_s = 0.0;             ///< run length [s]; 0 = until stopped
};

/// The job the slot holds (valid while kRunning or kStopping), or held last.
struct JobInfo {
  JobKind kind = JobKind::kRun;
  mpc::SchemeKind scheme = mpc::SchemeKind::kMP;  ///< kRun
  double setpoint_deg = 0.0;                      ///< kRun: the run's setpoint [deg]
  double duration_s = 0.0;           ///< kRun: 0 = until stopped; kIdentify: the plan's length [s]
  std::filesystem::path dir;         ///< the job's directory; empty without an output directory
  std::filesystem::path model_path;  ///< kIdentify: where the model file goes
};

/// How a job ended.
struct JobSummary {
  JobInfo job;
  runtime::LoopExit exit = runtime::LoopExit::kNotRun;
  runtime::LoopStats stats;
  std::filesystem::path telemetry;  ///< its CSV; empty without an output directory
  /// The fault and its numbers (and the exception's text after an internal error), or why
  /// the estimation wrote no model; empty when none.
  std::string fault;
  bool faulted = false;         ///< the loop ended by a fault or an internal error
  bool outputs_zeroed = false;  ///< the DAQ took 0 V on every output after the job
  bool model_written = false;   ///< kIdentify: job.model_path holds the new model
};

/// The name of a job in answers and logs: the scheme, or "identify".
[[nodiscard]] std::string job_name(const JobInfo& job);

/// How the slot runs its jobs.
struct SlotOptions {
  runtime::LoopMode mode = runtime::LoopMode::kRealTime;
  bool lock_memory = true;       ///< RunOptions::lock_memory of every job
  bool hold_dma_latency = true;  ///< RunOptions::hold_dma_latency of every job
  /// Each job writes `<out_dir>/<UTC time>-<n>-<what>/`; empty = no telemetry (and no
  /// identification, whose model file needs a directory).
  std::filesystem::path out_dir;
};

/// The outcome of a start request: started (with a one-line description), or refused (why).
struct StartResult {
  bool started = false;
  std::string text;  ///< the description, or the reason of the refusal
};

/// The slot. Lifecycle: built kIdle on a rig whose outputs are at 0 V; then any number of
/// jobs, one at a time: `start_run` / `start_identify`, `poll` until it returns the job's
/// summary (`request_stop` to end it early). The destructor stops a running job (0 V).
class RunSlot {
 public:
  /// The configuration, plant, models and rig must outlive the slot.
  RunSlot(const config::Config& cfg, const hal::BeamModel& plant,
          const mpc::PlantStepModels& models, Rig& rig, SlotOptions options);
  ~RunSlot();
  RunSlot(const RunSlot&) = delete;
  RunSlot& operator=(const RunSlot&) = delete;

  /// Starts a scheme run. Refused (nothing touched the DAQ) while a job holds the slot, for a
  /// setpoint the configuration's rules refuse, or a tuning the analysis predicts unstable (the
  /// service has no --force); a setup error after the DAQ was touched leaves it at 0 V.
  [[nodiscard]] StartResult start_run(const RunRequest& request);
  /// Starts the identification plan; refused while a job holds the slot or without an output
  /// directory.
  [[nodiscard]] StartResult start_identify();

  /// Asks the job to end after its current sample (kRunning -> kStopping). False when no job
  /// runs.
  bool request_stop() noexcept;

  /// Reaps a job whose loop has ended (with `force`, stops it first and waits): its statistics,
  /// the estimation and model file of a complete identification, 0 V on the DAQ. Returns the
  /// summary of the job it reaped, nullopt while the job runs or when there is none.
  std::optional<JobSummary> poll(bool force = false);

  [[nodiscard]] SlotState state() const noexcept;
  /// The running job (kRunning, kStopping), else nullopt.
  [[nodiscard]] const std::optional<JobInfo>& job() const noexcept { return job_; }
  /// The loop of the running job, else nullptr.
  [[nodiscard]] const runtime::RtLoop* loop() const noexcept;
  /// The names of the running job's law statuses (LiveStatus::law_status indexes them).
  [[nodiscard]] std::span<const std::string_view> law_status_names() const noexcept;
  /// The summary of the last job that ended, if any.
  [[nodiscard]] const std::optional<JobSummary>& last() const noexcept { return last_; }

 private:
  [[nodiscard]] runtime::RtLoop* active() const noexcept;
  [[nodiscard]] std::filesystem::path new_job_dir(const std::string& what);
  [[nodiscard]] runtime::RunOptions job_options(const config::Config& cfg, std::string title,
                                                bool with_setpoint) const;
  std::string estimate_and_write();

  const config::Config& cfg_;
  const hal::BeamModel& plant_;
  const mpc::PlantStepModels& models_;
  Rig& rig_;
  SlotOptions options_;
  unsigned job_counter_ = 0;

  // A scheme run: the scheme and its law outlive the loop that references them (members are
  // destroyed in reverse order).
  std::unique_ptr<mpc::Scheme> scheme_;
  std::unique_ptr<runtime::SchemeLaw> law_;
  std::unique_ptr<runtime::RtLoop> loop_;
  std::unique_ptr<IdentificationRun> ident_;  // the other kind of job (never both at once)
  std::optional<JobInfo> job_;
  bool stopping_ = false;
  std::optional<JobSummary> last_;
};

}  // namespace flexctl::app
