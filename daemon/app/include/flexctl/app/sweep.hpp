#pragma once

/// @file
/// `flexctl sweep`: a grid of simulated runs (app::simulate) in one process on several threads,
/// cut into shards for a cluster's job array, with results that the shards merge back from.
///
/// Lifecycle: a SweepSpec (what the user asked) becomes a SweepPlan, which loads and checks the
/// configuration of every grid point and builds every point's scheme once before anything runs,
/// so a bad value is refused before the first run. SweepPlan::run then runs the runs of one shard
/// and returns a SweepResult; sweep_json.hpp writes and reads it, and merges shards.
///
/// Determinism: run r is point r / seeds with seed index r % seeds, and its noise seed is the
/// point's `sim.seed` plus its seed index. Nothing else of a run depends on which thread, which
/// shard or in which order it ran, so `--jobs` and `--shard` change no result. Not real-time
/// safe as a whole; each run drives the loop's own per-sample path.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "flexctl/app/metrics.hpp"
#include "flexctl/config/config.hpp"
#include "flexctl/mpc/scheme.hpp"

namespace flexctl::app {

/// One varied configuration key and its values.
struct SweepAxis {
  std::string key;                  ///< configuration key path, e.g. "loop.period_ms"
  std::vector<std::string> values;  ///< each value as `--set key=value` text, in order

  bool operator==(const SweepAxis&) const = default;
};

/// Most values of one axis, and most runs of a sweep: far more than a study needs, few enough
/// that a mistyped count (`0:1:1e6`) is refused instead of filling the memory.
inline constexpr std::size_t kMaxAxisValues = 10'000;
inline constexpr std::size_t kMaxSweepRuns = 1'000'000;

/// Parses `--vary` text: `key=a:b:n` gives n >= 2 values evenly from a to b, each written with 12
/// significant digits so that round-off does not show (0.1:0.3:3 gives 0.1, 0.2, 0.3);
/// `key=v1,v2,...` gives a list, where commas inside [], {} or quotes belong to a value (a YAML
/// flow list is one value). @throws std::invalid_argument naming the argument and what is wrong.
[[nodiscard]] SweepAxis parse_axis(std::string_view arg);

/// One of `count` disjoint slices of a sweep's runs: the runs whose index modulo count is
/// `index`, so that every slice holds some of every part of the grid.
struct Shard {
  int index = 0;  ///< 0 .. count - 1
  int count = 1;  ///< >= 1

  bool operator==(const Shard&) const = default;
};

/// Parses `--shard i/n` (0 <= i < n). @throws std::invalid_argument naming the text.
[[nodiscard]] Shard parse_shard(std::string_view text);

/// Looks up an environment variable: the value, or null when unset (std::getenv).
using EnvLookup = std::function<const char*(const char*)>;

/// The shard of a Slurm job-array task: SLURM_ARRAY_TASK_ID of SLURM_ARRAY_TASK_COUNT; empty when
/// neither is set. The task id is a shard index only in a dense array from 0, so when set,
/// SLURM_ARRAY_TASK_MIN must be 0, SLURM_ARRAY_TASK_STEP 1 and SLURM_ARRAY_TASK_MAX COUNT - 1
/// (`sbatch --array=0-(n-1)`; `--array=1-8` or `0-15:2` are refused).
/// @throws std::invalid_argument naming the variable and its value.
[[nodiscard]] std::optional<Shard> shard_from_slurm(const EnvLookup& env);

/// What to sweep.
struct SweepSpec {
  config::LoadRequest base;              ///< --preset, --config and --set of every point
  std::vector<SweepAxis> axes;           ///< the grid is their product, the first axis slowest
  std::vector<mpc::SchemeKind> schemes;  ///< each point of the grid runs each scheme
  int seeds = 1;                         ///< runs per point (seed indices 0 .. seeds - 1)
  double duration_s = 20.0;              ///< simulated time per run [s]
};

/// What identifies a sweep's results: shards merge only with shards of an equal header.
struct SweepHeader {
  std::string flexctl;                   ///< "version (git revision)" of the binary that ran it
  std::string preset;                    ///< the preset the base configuration starts from
  std::string config_file;               ///< --config; empty for none
  std::vector<std::string> set;          ///< --set, in order
  std::string fingerprint;               ///< config::fingerprint of the base configuration
  std::vector<SweepAxis> axes;           ///< SweepSpec::axes
  std::vector<mpc::SchemeKind> schemes;  ///< SweepSpec::schemes
  int seeds = 1;                         ///< SweepSpec::seeds
  double duration_s = 20.0;              ///< SweepSpec::duration_s [s]

  bool operator==(const SweepHeader&) const = default;
};

/// A point of the grid: one value of every axis and one scheme.
struct SweepPoint {
  std::size_t index = 0;            ///< position in the grid's order
  std::size_t setting = 0;          ///< index of its combination of axis values
  std::vector<std::string> values;  ///< one per axis, SweepAxis::values text
  mpc::SchemeKind scheme = mpc::SchemeKind::kMP;
};

/// The grid of `axes` x `schemes`: combinations of axis values with the first axis slowest, and
/// within each combination the schemes in the order given. No axes give one combination.
[[nodiscard]] std::vector<SweepPoint> expand_grid(const std::vector<SweepAxis>& axes,
                                                  const std::vector<mpc::SchemeKind>& schemes);

/// The `key=value` overrides of a point, in axis order.
[[nodiscard]] std::vector<std::string> point_overrides(const std::vector<SweepAxis>& axes,
                                                       const SweepPoint& point);

/// How a run ended. A fault or a refused setup is a result of the sweep, not an error of it.
enum class RunStatus : std::uint8_t {
  kOk,     ///< ran its duration; metrics set
  kFault,  ///< the supervisor latched a fault (e.g. an unstable loop past a limit); outputs 0 V
  kSetupError,  ///< app::simulate refused the run's setup (std::invalid_argument)
};
[[nodiscard]] std::string_view to_string(RunStatus s) noexcept;
/// The status named `name` (to_string), or empty.
[[nodiscard]] std::optional<RunStatus> parse_run_status(std::string_view name) noexcept;

/// One run of a point.
struct SweepRun {
  std::size_t point = 0;              ///< SweepPoint::index
  int seed_index = 0;                 ///< 0 .. seeds - 1
  std::uint64_t seed = 0;             ///< its `sim.seed`: the point's plus seed_index (mod 2^64)
  RunStatus status = RunStatus::kOk;  ///< how it ended
  std::string fault;                  ///< what ended it (kFault, kSetupError); empty for kOk
  std::optional<RunMetrics> metrics;  ///< kOk only: a fault's partial run has none

  /// The run's position in the whole sweep: point * seeds + seed_index.
  [[nodiscard]] std::size_t index(int seeds) const noexcept {
    return point * static_cast<std::size_t>(seeds) + static_cast<std::size_t>(seed_index);
  }
};

/// The results of a sweep, or of one shard of it.
struct SweepResult {
  SweepHeader header;
  std::optional<Shard> shard;  ///< set for one shard's results
  std::vector<SweepRun> runs;  ///< the runs held, by SweepRun::index
};

/// Mean and spread of one metric over a point's runs.
struct MetricSummary {
  std::size_t n = 0;           ///< runs that ended kOk and define the metric
  std::optional<double> mean;  ///< their mean; empty for n = 0
  /// Their sample standard deviation (n - 1 in the denominator); empty for n < 2.
  std::optional<double> std;
};

/// The summary of every metric of kMetricFields over `runs` (in the order given, which sets the
/// order of the sums), each over the runs that ended kOk and define it.
[[nodiscard]] std::vector<MetricSummary> summarize(std::span<const SweepRun* const> runs);

/// Progress of SweepPlan::run: runs finished, of total, and how many of them ended in a fault or
/// a refused setup. Called from the worker threads, one call at a time.
using SweepProgressFn =
    std::function<void(std::size_t done, std::size_t total, std::size_t not_ok)>;

/// Every point's configuration, checked, and the setup its runs share (the plant model and the
/// step models of points that differ only in what neither reads).
class SweepPlan {
 public:
  /// Loads every combination of axis values (the base request, then the point's overrides, as
  /// `--set` would) and builds every point's scheme once, so that no run starts before every
  /// point is known to be good.
  /// @throws config::ConfigError or std::invalid_argument whose message names the point (its
  /// number and values, and the scheme if the scheme was refused) and then the key and value,
  /// as the configuration's own message does; std::invalid_argument for an empty scheme list,
  /// seeds outside [1, 10000], a duration outside (0, 3600] s, more than kMaxSweepRuns runs, or
  /// an axis that names a key twice.
  explicit SweepPlan(SweepSpec spec);
  ~SweepPlan();
  SweepPlan(const SweepPlan&) = delete;
  SweepPlan& operator=(const SweepPlan&) = delete;

  [[nodiscard]] const SweepHeader& header() const noexcept { return header_; }
  [[nodiscard]] const std::vector<SweepPoint>& points() const noexcept { return points_; }
  /// Runs of the whole sweep: points x seeds.
  [[nodiscard]] std::size_t run_count() const noexcept;
  /// Runs of `shard`.
  [[nodiscard]] std::size_t run_count(Shard shard) const noexcept;

  /// Runs the runs of `shard` on `jobs` threads (at most one per run). A run that faults or
  /// whose setup is refused is recorded as such; any other exception stops the sweep and is
  /// rethrown once the threads are joined. @throws std::invalid_argument for jobs < 1 or a shard
  /// out of range.
  [[nodiscard]] SweepResult run(Shard shard, int jobs, const SweepProgressFn& progress = {}) const;

 private:
  struct Setting;
  [[nodiscard]] SweepRun run_one(std::size_t run_index) const;

  SweepHeader header_;
  std::vector<SweepPoint> points_;
  std::vector<std::unique_ptr<Setting>> settings_;  // one per combination of axis values
};

/// The runs of `result` grouped by point: for each point that has runs in it, its index and its
/// runs by seed index.
struct PointRuns {
  std::size_t point = 0;
  std::vector<const SweepRun*> runs;
};
[[nodiscard]] std::vector<PointRuns> runs_by_point(const SweepResult& result);

}  // namespace flexctl::app
