#pragma once

/// @file
/// Model files: identified step-response models as YAML, written by `flexctl identify` and read
/// by `run` and `simulate` with `--model`.
///
/// Layout (schema_version 1):
/// ```yaml
/// schema_version: 1
/// ts_s: 0.01
/// model_length: 3000
/// metadata: {rig_name, date, git_revision, backend, samples, plan: {...}, noise_v: {...},
///            fit_quality: {<pair>: ...}, suggested_horizon: {<pair>: ...}}
/// theta_motor: {integrating: true, slope: 0.000251, coefficients: [a_1, ..., a_Nm]}
/// theta_pzt: ...
/// vibration_motor: ...
/// vibration_pzt: ...
/// checksum: "fnv1a64:0123456789abcdef"
/// end: true
/// ```
/// Pairs are (CV, MV): theta = V_theta, vibration = the vibration sensor signal; motor = v_m,
/// pzt = v_p; coefficients in CV volts per MV volt (actuator side), slope per sample.
///
/// A file is used whole or not at all. Reading refuses, with the file and line: text that is
/// not a YAML mapping (same hardening as the configuration: size, encoding, nesting depth,
/// anchors, aliases, tags, duplicate keys), a missing or other schema_version, unknown or
/// missing keys, a missing pair, a coefficient count other than model_length, non-finite or
/// non-numeric values, a slope that is not a_Nm - a_{Nm-1} (integrating) or 0, a file without
/// the final `end: true` (truncated), and a checksum mismatch (edited or corrupted numbers).
/// The checksum is FNV-1a 64 over the IEEE-754 bits of schema_version, ts_s, model_length and
/// every pair's flag, slope and coefficients, in file order; it catches accidents, not
/// tampering. Metadata is informational and may be edited.

#include <array>
#include <cstdint>
#include <string>
#include <string_view>

#include "flexctl/config/config.hpp"
#include "flexctl/mpc/step_model.hpp"

namespace flexctl::config {

/// Schema version this build reads and writes.
inline constexpr int kModelSchemaVersion = 1;

/// Key of pair [cv][mv] in a model file: theta_motor, theta_pzt, vibration_motor,
/// vibration_pzt.
[[nodiscard]] const char* model_pair_key(int cv, int mv) noexcept;

/// Where a model came from and how good it is. Informational: not covered by the checksum.
struct ModelMetadata {
  std::string rig_name;             ///< `rig_name` of the configuration
  std::string date;                 ///< ISO 8601 UTC time of identification; empty: now, on write
  std::string git_revision;         ///< flexctl build that identified it
  std::string backend;              ///< DAQ backend of the test ("sim", "comedi")
  std::int64_t samples = 0;         ///< test length [samples]
  IdentificationParams plan;        ///< plan settings: amplitudes, pulse, hold, rest, repeats, ...
  std::array<double, 2> noise_v{};  ///< noise per CV (theta, vibration) [V]
  /// Normalised residual per pair [cv][mv] [-].
  std::array<std::array<double, 2>, 2> fit_quality{};
  /// Suggested prediction horizon per pair [cv][mv] [samples].
  std::array<std::array<int, 2>, 2> suggested_horizon{};
};

/// A model file's content.
struct ModelFile {
  mpc::PlantStepModels models;
  ModelMetadata metadata;
  std::string path;  ///< file it was read from (for messages)
};

/// Writes `models` (all four pairs of one length Nm >= 2, finite, ts_s > 0) with `metadata` to
/// `path`: to a temporary file in the same directory, flushed to disk, then renamed over `path`,
/// so a crash leaves the old file or the new one, never half of one.
/// @throws ConfigError naming the path on invalid models, a model too large for the reader
/// (about 10 000 coefficients per pair) or an I/O failure. @note Not real-time safe.
void write_model_file(const std::string& path, const mpc::PlantStepModels& models,
                      const ModelMetadata& metadata);

/// The text write_model_file writes, with the same checks; `path` names the file in messages.
/// @throws ConfigError as write_model_file, before any I/O. @note Not real-time safe.
[[nodiscard]] std::string format_model_file(const mpc::PlantStepModels& models,
                                            const ModelMetadata& metadata, const std::string& path);

/// Reads and validates a model file (see the file comment for what is refused).
/// @throws ConfigError whose message names the file and the key or line. @note Not real-time
/// safe.
[[nodiscard]] ModelFile read_model_file(const std::string& path);

/// read_model_file on a file's text: `text` is validated as the file `path` would be, and `path`
/// only names it in messages and in ModelFile::path.
/// @throws ConfigError as read_model_file. @note Not real-time safe.
[[nodiscard]] ModelFile parse_model_file(std::string_view text, const std::string& path);

/// Refuses a model identified at another sample time than the loop's `period_s` [s] (step
/// coefficients are per sample: at another Ts they describe another plant).
/// @throws ConfigError naming the file and both periods.
void check_compatible(const ModelFile& model, double period_s);

}  // namespace flexctl::config
