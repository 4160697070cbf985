#pragma once

/// @file
/// Run directories: every run and identification, local or served, keeps its data in one
/// directory of its own (docs/outputs.md, "Run directories"): the telemetry CSV, metrics.json,
/// the effective configuration, run.json (what ran, with which model and build, how it ended)
/// and the fault report if there was a fault. Nothing in them is deleted silently. Not
/// real-time safe.

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "flexctl/config/config.hpp"

namespace flexctl::app {

/// The files a run directory holds (those flexctl writes).
inline constexpr const char* kTelemetryFile = "telemetry.csv";
inline constexpr const char* kMetricsFile = "metrics.json";
inline constexpr const char* kConfigFile = "config.yaml";
inline constexpr const char* kManifestFile = "run.json";
inline constexpr const char* kFaultReportFile = "fault_report.txt";
inline constexpr const char* kModelFile = "model.yaml";
inline constexpr const char* kRunFiles[] = {kTelemetryFile, kMetricsFile,     kConfigFile,
                                            kManifestFile,  kFaultReportFile, kModelFile};

/// The local commands' default base: runs go to `./flexctl-runs/<UTC time>-<what>/`.
inline constexpr const char* kDefaultRunsDir = "flexctl-runs";

/// A new directory `<base>/<UTC time>-<what>` (e.g. `20261221T153000.123Z-MP`), with `-2`, `-3`...
/// appended when that name is taken; creates `base` as needed.
/// @throws std::invalid_argument naming the path when it cannot be created (exit 2: the user
/// gave a base that is a file, or unwritable).
[[nodiscard]] std::filesystem::path new_run_dir(const std::filesystem::path& base,
                                                std::string_view what);

/// Makes `dir` ready to be a run directory chosen with --out: creates it (its parent must
/// exist); an existing, non-empty directory is refused unless `overwrite`, in which case the
/// files of kRunFiles it holds are removed first (each one logged), so a new run never leaves
/// an old fault report beside its own data. Other files are left alone.
/// @throws std::invalid_argument naming the path and the problem (a file, no parent, not
/// writable, not empty without --overwrite).
void prepare_out_dir(const std::filesystem::path& dir, bool overwrite);

/// Checks, before any work, that `file` can be written: not a directory, its parent exists and
/// is a writable directory. `what` names the option in the message (e.g. "--out").
/// @throws std::invalid_argument naming the option, the path and the problem.
void check_writable_file(const std::filesystem::path& file, std::string_view what);

/// Checks, before any work, that `dir` is (or can be created as) a writable directory:
/// not a file, its parent exists. @throws std::invalid_argument as check_writable_file.
void check_writable_dir(const std::filesystem::path& dir, std::string_view what);

/// Creates `dir` and any missing parents: an output directory that is not a run directory
/// (simulate --out, identify --plot, model --out), whose files are replaced.
/// @throws std::invalid_argument naming the option and the path when it is a file, cannot be
/// created (the system's error) or is not writable.
void make_output_dir(const std::filesystem::path& dir, std::string_view what);

/// Writes `text` to `dir/name` atomically (a temporary file, flushed, renamed over it), so a
/// crash leaves the old file or the new one. @throws std::runtime_error naming the file.
void write_run_file(const std::filesystem::path& dir, std::string_view name, std::string_view text);

/// What ran and how it ended: the run directory's run.json.
struct RunManifest {
  std::string command;         ///< "run", "identify", "serve run", "serve identify"
  std::string job;             ///< the scheme, or "identify"
  std::string backend;         ///< "sim", "comedi"
  std::string rig_name;        ///< `rig_name` of the configuration
  std::string model;           ///< the model file the controllers used, or "exact"
  std::string model_checksum;  ///< the model file's checksum line, empty for "exact"
  double setpoint_deg = 0.0;   ///< the setpoint the run started with [deg]
  std::string start_time;      ///< ISO 8601 UTC
  std::string end_time;        ///< empty while running
  std::string exit;            ///< to_string(runtime::LoopExit); empty while running
  std::string fault;           ///< the fault and its numbers; empty when none
  /// Setpoint changes during the run, each `t_s: deg` as the telemetry's setpoint_deg shows.
  std::vector<std::pair<double, double>> setpoint_changes;
};

/// The `exit` a run.json gets when its run never ended: the process was killed (SIGKILL, a
/// watchdog, a power cut) in mid-run. Its telemetry CSV is valid up to a recent sample.
inline constexpr const char* kInterruptedExit = "interrupted";

/// The run directories under `runs_dir` whose run.json says the run never ended (`exit` null),
/// sorted by name (the start time). Each is marked as it is found: its run.json gets `exit`
/// kInterruptedExit (written atomically), so a run is reported as interrupted once, by the
/// service that started after it. Never throws: a run.json that cannot be read or marked is
/// logged and skipped.
[[nodiscard]] std::vector<std::filesystem::path> mark_interrupted_runs(
    const std::filesystem::path& runs_dir);

/// run.json of a manifest, with the build's version and git revision.
[[nodiscard]] std::string manifest_json(const RunManifest& m);

/// Deletes the oldest run directories under `runs_dir` (by name: they start with their UTC
/// start time) until at most `keep_runs` remain and they take at most `keep_bytes` (0: no
/// limit), never `keep` (the running job's); logs every deletion. Returns what it deleted.
std::vector<std::filesystem::path> prune_runs(const std::filesystem::path& runs_dir,
                                              std::uint64_t keep_runs, std::uint64_t keep_bytes,
                                              const std::filesystem::path& keep = {});

}  // namespace flexctl::app
