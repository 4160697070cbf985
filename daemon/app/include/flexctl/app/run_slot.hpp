#pragma once

/// @file
/// The service's run slot: it owns at most one job on the rig at a time (a scheme run or an
/// identification), as an explicit state machine, and returns a summary of every job that ends.
/// Each job keeps its data in its own directory under the state directory's runs/; an
/// identification's model goes to models/. No sockets, no protocol: the service feeds the slot
/// requests and polls it; tests drive it directly. Not real-time code: every method runs on the
/// service thread, never on the loop thread.

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "flexctl/app/identify_job.hpp"
#include "flexctl/app/rig.hpp"
#include "flexctl/app/run_report.hpp"
#include "flexctl/app/scheme_run.hpp"
#include "flexctl/config/config.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "flexctl/mpc/scheme.hpp"
#include "flexctl/runtime/loop.hpp"

namespace flexctl::app {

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
  /// The controllers' models: empty for the exact models of the configured plant, `latest`
  /// for the newest model in the state directory's models/, a name in models/, or a path.
  std::string model;
  bool force = false;  ///< arm a tuning the analysis predicts unstable
};

/// The job the slot holds (valid while kRunning or kStopping), or held last.
struct JobInfo {
  std::uint64_t id = 0;  ///< 1, 2, ... in the order the slot started them
  JobKind kind = JobKind::kRun;
  mpc::SchemeKind scheme = mpc::SchemeKind::kMP;  ///< kRun
  double setpoint_deg = 0.0;                      ///< kRun: the setpoint now [deg]
  double duration_s = 0.0;           ///< kRun: 0 = until stopped; kIdentify: the plan's length [s]
  std::filesystem::path dir;         ///< the job's run directory
  std::filesystem::path model_path;  ///< kRun: the model used (empty: exact); kIdentify: its output
};

/// How a job ended.
struct JobSummary {
  JobInfo job;
  runtime::LoopExit exit = runtime::LoopExit::kNotRun;
  runtime::LoopStats stats;
  /// The fault and its numbers (and the exception's text after an internal error), or why
  /// the estimation wrote no model; empty when none.
  std::string fault;
  bool faulted = false;                    ///< the loop ended by a fault or an internal error
  bool outputs_zeroed = false;             ///< the DAQ took 0 V on every output after the job
  bool model_written = false;              ///< kIdentify: job.model_path holds the new model
  std::optional<RunReport> run;            ///< kRun: what `run` prints
  std::optional<IdentifyReport> identify;  ///< kIdentify: what `identify` prints
};

/// The name of a job in answers and logs: the scheme, or "identify".
[[nodiscard]] std::string job_name(const JobInfo& job);

/// How the slot runs its jobs.
struct SlotOptions {
  runtime::LoopMode mode = runtime::LoopMode::kRealTime;
  bool lock_memory = true;       ///< RunOptions::lock_memory of every job
  bool hold_dma_latency = true;  ///< RunOptions::hold_dma_latency of every job
  /// The state directory: jobs go to `runs/<UTC time>-<what>/`, models to `models/`.
  std::filesystem::path state_dir;
};

/// The outcome of a request: done (with a one-line description), or refused (why).
struct StartResult {
  bool started = false;
  std::string text;   ///< the description, or the reason of the refusal
  bool busy = false;  ///< refused because a job holds the slot
};

/// The slot. Lifecycle: built kIdle on a rig whose outputs are at 0 V; then any number of
/// jobs, one at a time: `start_run` / `start_identify`, `poll` until it returns the job's
/// summary (`request_stop` to end it early). The destructor stops a running job (0 V).
class RunSlot {
 public:
  /// The configuration, plant and rig must outlive the slot. Creates the state directory's
  /// runs/ and models/. @throws std::invalid_argument naming the directory when it cannot.
  RunSlot(const config::Config& cfg, const hal::BeamModel& plant, Rig& rig, SlotOptions options);
  ~RunSlot();
  RunSlot(const RunSlot&) = delete;
  RunSlot& operator=(const RunSlot&) = delete;

  /// Starts a scheme run. Refused (nothing touched the DAQ) while a job holds the slot, for a
  /// setpoint the configuration's rules refuse, a model that does not fit the rig, or a tuning
  /// the analysis predicts unstable unless forced; a setup error after the DAQ was touched
  /// leaves it at 0 V.
  [[nodiscard]] StartResult start_run(const RunRequest& request);
  /// Starts the identification plan; refused while a job holds the slot.
  [[nodiscard]] StartResult start_identify();

  /// Asks the job to end after its current sample (kRunning -> kStopping). False when no job
  /// runs. @note Real-time safe for the loop: one atomic store.
  bool request_stop() noexcept;

  /// A new setpoint [deg] for the running scheme from its next sample on, checked against the
  /// configuration's rules. Refused without a running scheme run.
  [[nodiscard]] StartResult set_setpoint(double theta_sp_deg);

  /// Reaps a job whose loop has ended (with `force`, stops it first and waits): its report,
  /// the estimation and model file of a complete identification, 0 V on the DAQ, and the
  /// retention of old runs. Returns the summary of the job it reaped, nullopt while the job
  /// runs or when there is none.
  std::optional<JobSummary> poll(bool force = false);

  [[nodiscard]] SlotState state() const noexcept;
  /// The running job (kRunning, kStopping), else nullopt.
  [[nodiscard]] const std::optional<JobInfo>& job() const noexcept { return job_; }
  /// The loop of the running job, else nullptr.
  [[nodiscard]] const runtime::RtLoop* loop() const noexcept;
  /// The running identification, else nullptr (its plan names the sample's segment).
  [[nodiscard]] const IdentificationRun* identification() const noexcept;
  /// The names of the running job's law statuses (LiveStatus::law_status indexes them).
  [[nodiscard]] std::span<const std::string_view> law_status_names() const noexcept;
  /// The summary of the last job that ended, if any.
  [[nodiscard]] const std::optional<JobSummary>& last() const noexcept { return last_; }
  /// The runs a previous service left unended (killed in mid-run), found and marked when this
  /// slot was made (mark_interrupted_runs).
  [[nodiscard]] const std::vector<std::filesystem::path>& interrupted() const noexcept {
    return interrupted_;
  }
  [[nodiscard]] const std::filesystem::path& runs_dir() const noexcept { return runs_dir_; }
  [[nodiscard]] const std::filesystem::path& models_dir() const noexcept { return models_dir_; }

  /// The model file a request's `model` names (see RunRequest::model); empty for the exact
  /// models. @throws std::invalid_argument when `latest` finds no model or a name is missing.
  [[nodiscard]] std::filesystem::path resolve_model(const std::string& model) const;

 private:
  [[nodiscard]] runtime::RtLoop* active() const noexcept;

  const config::Config& cfg_;
  const hal::BeamModel& plant_;
  Rig& rig_;
  SlotOptions options_;
  std::filesystem::path runs_dir_;
  std::filesystem::path models_dir_;
  std::vector<std::filesystem::path> interrupted_;
  std::uint64_t job_counter_ = 0;

  config::Config run_cfg_;  // the running scheme's configuration (its setpoint)
  std::unique_ptr<SchemeRun> run_;
  std::unique_ptr<IdentifyJob> ident_;  // the other kind of job (never both at once)
  std::optional<JobInfo> job_;
  bool stopping_ = false;
  std::optional<JobSummary> last_;
};

}  // namespace flexctl::app
