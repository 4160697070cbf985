#pragma once

/// @file
/// A sweep's results as files: the JSON of `flexctl sweep --json` (which `sweep merge` reads
/// back), the CSV of `--csv`, and the merge of shards. Not real-time safe.
///
/// The JSON holds one object:
///   "sweep":  the SweepHeader (flexctl, preset, config_file, set, config_fingerprint,
///             duration_s, seeds, schemes, vary [{key, values}]), the grid's "points" and "runs"
///             counts, and "metrics" {name: unit};
///   "shard":  {index, count}, in one shard's results only;
///   "points": [{point, values {key: value}, scheme, runs [{seed_index, seed, status, fault,
///             metrics}], mean, std, n}] for each point with runs in it, in grid order, where a
///             run's metrics are null unless its status is "ok", and mean / std / n give for
///             each metric the MetricSummary over the point's runs here.
/// Numbers are written to read back exactly (JsonNumbers::kRoundTrip), so a merge computes the
/// same sums from the same values and writes the bytes of the whole run.

#include <ostream>
#include <string>
#include <string_view>
#include <vector>

#include "flexctl/app/sweep.hpp"

namespace flexctl::app {

/// The JSON document of `result` (no trailing newline).
[[nodiscard]] std::string sweep_json(const SweepResult& result);

/// Reads sweep_json's document back. The file must hold exactly the runs of its shard (all runs
/// without a shard), each once, with the points and values its header's grid gives.
/// @throws std::invalid_argument whose message starts with `source` and says what is wrong.
[[nodiscard]] SweepResult parse_sweep_json(std::string_view text, const std::string& source);

/// One result from the shards of one sweep: every part must have an equal header and the same
/// shard count, and each shard index must come exactly once. A single unsharded result is
/// returned as it is. The merge of all shards equals the unsharded run's result, so sweep_json
/// of it gives the same bytes. @throws std::invalid_argument naming the file (`sources`, one per
/// part) and the mismatch or the missing shards.
[[nodiscard]] SweepResult merge_sweep_results(std::vector<SweepResult> parts,
                                              const std::vector<std::string>& sources);

/// One row per run: point, scheme, one column per varied key, seed_index, seed, status, every
/// metric of kMetricFields (empty where null) and the fault, in run order; comments first.
void write_sweep_csv(std::ostream& out, const SweepResult& result);

}  // namespace flexctl::app
