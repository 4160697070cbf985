#pragma once

/// @file
/// Model files: identified step-response models as YAML, written by `flexctl identify` and read
/// by `run` and `simulate` with `--model`.
///
/// Layout (schema_version 2):
/// ```yaml
/// schema_version: 2
/// ts_s: 0.01
/// model_length: 3000
/// provenance: {rig_name: "lab-rig", plant.vibration_sensor: strain_gauge, ...}
/// metadata: {date, git_revision, samples, noise_v: {...}, fit_quality: {<pair>: ...},
///            suggested_horizon: {<pair>: ...}}
/// theta_motor: {integrating: true, slope: 0.000251, coefficients: [a_1, ..., a_Nm],
///               sigma: [s_1, ..., s_Nm]}
/// theta_pzt: ...
/// vibration_motor: ...
/// vibration_pzt: ...
/// checksum: "fnv1a64:0123456789abcdef"
/// end: true
/// ```
/// Pairs are (CV, MV): theta = V_theta, vibration = the vibration sensor signal; motor = v_m,
/// pzt = v_p; coefficients in CV volts per MV volt (actuator side), slope per sample; sigma the
/// standard deviation of each coefficient's estimation error (absent when unknown).
/// `provenance` holds the configuration keys the models depend on, with the values they had
/// when the models were identified (provenance_of): compare_provenance sets them beside a
/// configuration.
///
/// A file is used whole or not at all. Reading refuses, with the file and line: text that is
/// not a YAML mapping (same hardening as the configuration: encoding, nesting depth, anchors,
/// aliases, tags, duplicate keys), a file larger than its model_length can need, a missing or
/// other schema_version, unknown or missing keys, a provenance key that is not one or whose
/// value the configuration would refuse, a missing pair, a coefficient or sigma count other than
/// model_length, non-finite or non-numeric values, a negative sigma, a slope that is not
/// a_Nm - a_{Nm-1} (integrating) or 0, a file without the final `end: true` (truncated), and a
/// checksum mismatch (edited or corrupted numbers). The checksum is FNV-1a 64 over the IEEE-754
/// bits of schema_version, ts_s, model_length, the provenance text and every pair's flag, slope,
/// coefficients and sigma, in file order; it catches accidents, not tampering. Metadata is
/// informational and may be edited.

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "flexctl/config/config.hpp"
#include "flexctl/mpc/step_model.hpp"

namespace flexctl::config {

/// Schema version this build reads and writes. Version 1 files record no provenance and no
/// coefficient noise: they are refused, with the advice to identify again.
inline constexpr int kModelSchemaVersion = 2;

/// Most coefficients per pair a model file holds (100 s at Ts = 1 ms). The reader's size limit
/// scales with the model_length a file declares, up to this.
inline constexpr std::int64_t kMaxModelLength = 100000;

/// Key of pair [cv][mv] in a model file: theta_motor, theta_pzt, vibration_motor,
/// vibration_pzt.
[[nodiscard]] const char* model_pair_key(int cv, int mv) noexcept;

/// One configuration key a model depends on, and its value in the configuration's own text
/// form (`flexctl config show`): `plant.vibration_sensor` = `strain_gauge`.
struct ProvenanceEntry {
  std::string key;
  std::string value;
};

/// The provenance of models identified with `cfg`: the rig name, the vibration sensor and its
/// gain chain (only the configured sensor's keys), the potentiometer gain, the DAQ backend,
/// resolution, channels and ranges, the amplifier gains and limits, and the plan
/// (`identification.*`). @note Not real-time safe.
[[nodiscard]] std::vector<ProvenanceEntry> provenance_of(const Config& cfg);

/// What a differing provenance key means for the models.
enum class ProvenanceEffect : std::uint8_t {
  /// The models mean something else under the configuration: the vibration sensor or its gain
  /// chain, the potentiometer gain, an amplifier gain or a DAQ range differs.
  kMeaning,
  /// Recorded for the record: rig name, backend, resolution, channels, amplifier limits, plan.
  kInformational,
};

/// A provenance key whose recorded value differs from the configuration's.
struct ProvenanceMismatch {
  std::string key;
  std::string recorded;    ///< value when the models were identified
  std::string configured;  ///< value in the configuration
  ProvenanceEffect effect = ProvenanceEffect::kMeaning;
};

/// The keys recorded in `recorded` whose values differ from `cfg`'s, in recorded order. When the
/// vibration sensors differ only `plant.vibration_sensor` is listed (the gain chains are of
/// different sensors). @note Not real-time safe.
[[nodiscard]] std::vector<ProvenanceMismatch> compare_provenance(
    const std::vector<ProvenanceEntry>& recorded, const Config& cfg);

/// Where a model came from and how good it is.
struct ModelMetadata {
  /// What the models depend on (provenance_of the configuration of the test); covered by the
  /// checksum.
  std::vector<ProvenanceEntry> provenance;
  // Informational, not covered by the checksum:
  std::string date;                 ///< ISO 8601 UTC time of identification; empty: now, on write
  std::string git_revision;         ///< flexctl build that identified it
  std::int64_t samples = 0;         ///< test length [samples]
  std::array<double, 2> noise_v{};  ///< noise per CV (theta, vibration) [V]
  /// Normalised residual per pair [cv][mv] [-].
  std::array<std::array<double, 2>, 2> fit_quality{};
  /// Suggested prediction horizon per pair [cv][mv] [samples].
  std::array<std::array<int, 2>, 2> suggested_horizon{};
};

/// A model file's content. `models.identified` is true and `models.coefficient_sigma` holds the
/// file's sigma (empty where the file has none).
struct ModelFile {
  mpc::PlantStepModels models;
  ModelMetadata metadata;
  std::string path;  ///< file it was read from (for messages)
};

/// Refuses a model too long for a model file (more than kMaxModelLength coefficients per pair),
/// naming `what` (the setting it comes from): called before a test plays, so that it is not
/// found after minutes on the rig. @throws ConfigError.
void check_model_length(std::int64_t length, const std::string& what);

/// Writes `models` (all four pairs of one length 2 <= Nm <= kMaxModelLength, finite, ts_s > 0;
/// `coefficient_sigma` empty or Nm finite values >= 0 per pair) with `metadata` to `path`: to a
/// temporary file in the same directory, flushed to disk, then renamed over `path`, so a crash
/// leaves the old file or the new one, never half of one.
/// @throws ConfigError naming the path on invalid models, a provenance key that is not one, or
/// an I/O failure. @note Not real-time safe.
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
