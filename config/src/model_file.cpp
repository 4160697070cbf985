#include "flexctl/config/model_file.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <limits>
#include <span>
#include <string_view>
#include <utility>

#include "assign.hpp"
#include "errors.hpp"
#include "fields.hpp"
#include "fnv1a64.hpp"
#include "yaml_tree.hpp"

namespace flexctl::config {
namespace {

using detail::Source;
using detail::YamlNode;

constexpr const char* kPairKeys[2][2] = {{"theta_motor", "theta_pzt"},
                                         {"vibration_motor", "vibration_pzt"}};
constexpr const char* kChecksumPrefix = "fnv1a64:";
/// Coefficients per line in the written file (about 150 columns).
constexpr int kNumbersPerLine = 6;
/// An integrating pair's slope must equal a_Nm - a_{Nm-1} to this fraction of the coefficients'
/// scale: the writer stores both exactly, so only an edit (caught by the checksum as well) or a
/// foreign writer can break it.
constexpr double kSlopeTolerance = 1e-12;
/// Significant digits of a written sigma: it is an estimate from a few dozen noise draws, so
/// more digits would only make the file longer.
constexpr int kSigmaDigits = 3;
/// Room for everything but the numbers (comments, keys, provenance, metadata) [bytes].
constexpr std::size_t kFixedPartBytes = 64 * 1024;
/// Longest number the writer emits, with its separator: "-1.2345678901234567e-300, " [bytes].
constexpr std::size_t kNumberBytes = 26;
/// Numbers the file holds per coefficient of one pair: four pairs, coefficient and sigma, plus
/// the line breaks every kNumbersPerLine numbers.
constexpr std::size_t kNumbersPerCoefficient = 8;

/// Keys whose difference changes what the models mean, for any vibration sensor.
constexpr std::string_view kMeaningKeys[] = {
    "plant.vibration_sensor",
    "plant.potentiometer.gain_v_per_rad",
    "amplifiers.motor.gain_v_per_v",
    "amplifiers.pzt.gain_v_per_v",
    "daq.theta_in.min_v",
    "daq.theta_in.max_v",
    "daq.strain_in.min_v",
    "daq.strain_in.max_v",
    "daq.motor_out.min_v",
    "daq.motor_out.max_v",
    "daq.pzt_out.min_v",
    "daq.pzt_out.max_v",
};
/// The gain chain of each vibration sensor (hal::VibrationSensor order): what turns the beam's
/// strain into the vibration CV's volts.
constexpr std::string_view kPvdfChain[] = {
    "plant.pvdf.d31_m_per_v", "plant.pvdf.youngs_modulus_pa", "plant.pvdf.width_m",
    "plant.pvdf.thickness_m", "plant.pvdf.capacitance_f",     "plant.pvdf.start_m",
    "plant.pvdf.end_m",       "plant.pvdf.polarity",
};
constexpr std::string_view kStrainGaugeChain[] = {
    "plant.strain_gauge.station_m",           "plant.strain_gauge.gauge_factor",
    "plant.strain_gauge.bridge_excitation_v", "plant.strain_gauge.bridge_factor",
    "plant.strain_gauge.amplifier_gain",
};
/// Recorded, compared, and only warned about.
constexpr std::string_view kInformationalKeys[] = {
    "rig_name",
    "daq.backend",
    "daq.resolution_bits",
    "daq.ideal",
    "daq.theta_in.channel",
    "daq.strain_in.channel",
    "daq.motor_out.channel",
    "daq.pzt_out.channel",
    "amplifiers.motor.limit_v",
    "amplifiers.pzt.limit_v",
    "identification.motor_amplitude_v",
    "identification.pzt_amplitude_v",
    "identification.motor_pulse_s",
    "identification.hold_s",
    "identification.rest_s",
    "identification.repeats",
    "identification.travel_limit_deg",
    "identification.prbs",
};

template <std::size_t N>
bool among(std::string_view key, const std::string_view (&keys)[N]) {
  for (const std::string_view k : keys) {
    if (k == key) return true;
  }
  return false;
}

/// True for a key provenance_of can record (of either sensor).
bool is_provenance_key(std::string_view key) {
  return among(key, kMeaningKeys) || among(key, kPvdfChain) || among(key, kStrainGaugeChain) ||
         among(key, kInformationalKeys);
}

ProvenanceEffect effect_of(std::string_view key) {
  return among(key, kInformationalKeys) ? ProvenanceEffect::kInformational
                                        : ProvenanceEffect::kMeaning;
}

/// Largest file a model of `length` coefficients per pair can take [bytes].
std::size_t max_file_bytes(std::int64_t length) {
  return kFixedPartBytes +
         static_cast<std::size_t>(length) * kNumbersPerCoefficient * (kNumberBytes + 1);
}

// ---- number text ------------------------------------------------------------------------------

/// Shortest text that reads back to exactly `v` (finite).
std::string format_real(double v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

/// `v` rounded to kSigmaDigits significant digits, in shortest form.
std::string format_sigma(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.*e", kSigmaDigits - 1, v);
  return format_real(std::strtod(buf, nullptr));
}

// ---- checksum -----------------------------------------------------------------------------------

struct PairValues {
  bool integrating = false;
  double slope = 0.0;
  const Eigen::VectorXd* coefficients = nullptr;
  const Eigen::VectorXd* sigma = nullptr;  ///< empty: unknown
};

std::string checksum_text(std::int64_t schema, double ts_s, std::int64_t length,
                          const std::vector<ProvenanceEntry>& provenance,
                          const std::array<std::array<PairValues, 2>, 2>& pairs) {
  detail::Fnv1a64 h;
  h.bytes("flexctl-model", 13);
  h.u64(static_cast<std::uint64_t>(schema));
  h.real(ts_s);
  h.u64(static_cast<std::uint64_t>(length));
  h.u64(provenance.size());
  for (const ProvenanceEntry& e : provenance) {
    h.u64(e.key.size());
    h.bytes(e.key.data(), e.key.size());
    h.u64(e.value.size());
    h.bytes(e.value.data(), e.value.size());
  }
  for (int cv = 0; cv < 2; ++cv) {
    for (int mv = 0; mv < 2; ++mv) {
      const PairValues& p = pairs[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)];
      h.u64(p.integrating ? 1u : 0u);
      h.real(p.slope);
      for (const Eigen::VectorXd* v : {p.coefficients, p.sigma}) {
        h.u64(static_cast<std::uint64_t>(v->size()));
        for (Eigen::Index k = 0; k < v->size(); ++k) h.real((*v)(k));
      }
    }
  }
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(h.value()));
  return std::string(kChecksumPrefix) + hex;
}

double final_slope(const Eigen::VectorXd& a) { return a(a.size() - 1) - a(a.size() - 2); }

// ---- writing ------------------------------------------------------------------------------------

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

[[noreturn]] void write_error(const std::string& path, const std::string& what) {
  throw ConfigError("cannot write model file " + path + ": " + what);
}

/// Writes `text` to `path` through a temporary file in the same directory and a rename.
void write_atomically(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) write_error(path, tmp + ": " + std::strerror(errno));
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      ::close(fd);
      ::unlink(tmp.c_str());
      write_error(path, std::strerror(err));
    }
    done += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) {
    const int err = errno;
    ::close(fd);
    ::unlink(tmp.c_str());
    write_error(path, std::string("fsync: ") + std::strerror(err));
  }
  if (::close(fd) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    write_error(path, std::string("close: ") + std::strerror(err));
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    write_error(path, std::string("rename: ") + std::strerror(err));
  }
  // Make the rename itself durable; failing here leaves a complete file either way.
  const std::filesystem::path dir = std::filesystem::path(path).parent_path();
  const int dfd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    (void)::fsync(dfd);
    ::close(dfd);
  }
}

// ---- reading ------------------------------------------------------------------------------------

/// The model_length a model file declares near its top, or 0 if it is not found there: how
/// large the file may be is known before it is parsed.
std::int64_t declared_length(std::string_view text) {
  // The writer puts it on the 8th line; a hand-edited header may be a little longer.
  constexpr std::size_t kHeaderBytes = 4096;
  const std::string_view head = text.substr(0, kHeaderBytes);
  constexpr std::string_view kKey = "\nmodel_length:";
  const std::size_t at = head.find(kKey);
  if (at == std::string_view::npos) return 0;
  std::size_t p = at + kKey.size();
  while (p < head.size() && head[p] == ' ') ++p;
  std::int64_t n = 0;
  const auto r = std::from_chars(head.data() + p, head.data() + head.size(), n);
  return r.ec == std::errc() && n > 0 ? std::min(n, kMaxModelLength) : 0;
}

std::string read_text(const std::string& path) {
  if (path.empty()) throw ConfigError("model file name is empty");
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (ec || !std::filesystem::exists(status)) {
    throw ConfigError("cannot read model file " + path + ": " +
                      (ec ? ec.message() : std::string("no such file")));
  }
  if (!std::filesystem::is_regular_file(status)) {
    throw ConfigError("model file " + path + " is not a regular file");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ConfigError("cannot open model file " + path + ": " + std::strerror(errno));
  // At most one byte past the largest file of the longest model, so a file that is too large
  // (or grows while it is read) is refused without reading it all.
  const std::size_t cap = max_file_bytes(kMaxModelLength);
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  std::string text(ec ? cap + 1 : static_cast<std::size_t>(std::min<std::uintmax_t>(size, cap)) + 1,
                   '\0');
  in.read(text.data(), static_cast<std::streamsize>(text.size()));
  if (in.bad()) throw ConfigError("cannot read model file " + path + ": " + std::strerror(errno));
  text.resize(static_cast<std::size_t>(in.gcount()));
  const std::int64_t length = declared_length(text);
  const std::size_t limit = std::max(detail::kMaxTextBytes, max_file_bytes(length));
  if (text.size() > limit) {
    throw ConfigError(
        "model file " + path + " is " +
        (text.size() > cap ? "more than " + std::to_string(cap) : std::to_string(text.size())) +
        " bytes; a flexctl model file of model_length " + std::to_string(length) + " is at most " +
        std::to_string(limit) + " bytes");
  }
  return text;
}

class Reader {
 public:
  explicit Reader(const Source& source) : source_(source) {}

  [[noreturn]] void fail(int line, const std::string& what) const {
    throw ConfigError(what + " (" + source_.at(line) + ")");
  }

  /// The value of `key` in mapping `map`, or nullptr.
  [[nodiscard]] const YamlNode* find(const YamlNode& map, std::string_view key) const {
    for (std::size_t i = 0; i < map.map_size(); ++i) {
      if (map.key(i).text == key) return &map.value(i);
    }
    return nullptr;
  }

  [[nodiscard]] const YamlNode& require(const YamlNode& map, std::string_view key,
                                        const std::string& where) const {
    const YamlNode* v = find(map, key);
    if (v == nullptr) {
      fail(map.line, "missing key " + join(where, key) +
                         " (every model file written by "
                         "flexctl has it)");
    }
    return *v;
  }

  /// Refuses keys of `map` not in `allowed`.
  void only(const YamlNode& map, std::initializer_list<std::string_view> allowed,
            const std::string& where) const {
    for (std::size_t i = 0; i < map.map_size(); ++i) {
      bool ok = false;
      for (const std::string_view a : allowed) ok = ok || map.key(i).text == a;
      if (!ok) fail(map.key(i).line, "unknown key " + join(where, map.key(i).text));
    }
  }

  void expect_map(const YamlNode& n, const std::string& what) const {
    if (n.kind != YamlNode::Kind::kMap) {
      fail(n.line, what + " must be a mapping, not " + std::string(detail::describe(n.kind)));
    }
  }

  [[nodiscard]] const std::string& scalar(const YamlNode& n, const std::string& what) const {
    if (n.kind != YamlNode::Kind::kScalar) {
      fail(n.line, what + " must be a value, not " + std::string(detail::describe(n.kind)));
    }
    return n.text;
  }

  [[nodiscard]] double real(const YamlNode& n, const std::string& what) const {
    const std::string& s = scalar(n, what);
    if (!n.plain) fail(n.line, what + " must be a plain number, not a quoted string");
    std::string_view t = s;
    if (!t.empty() && (t[0] == '+' || t[0] == '-')) t.remove_prefix(1);
    std::string lower(t);
    for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    if (lower == "inf" || lower == "infinity" || lower == "nan" || lower == ".inf" ||
        lower == ".nan") {
      fail(n.line, what + " (" + s + ") is not finite");
    }
    // from_chars takes no '+' and would read "inf"; both are handled above.
    t = s;
    if (!t.empty() && t[0] == '+') t.remove_prefix(1);
    double v = 0.0;
    const auto r = std::from_chars(t.data(), t.data() + t.size(), v);
    if (r.ec == std::errc::result_out_of_range) {
      fail(n.line, what + " (" + s + ") is out of the range of a double");
    }
    if (r.ec != std::errc() || r.ptr != t.data() + t.size()) {
      fail(n.line, what + " (" + s + ") is not a number");
    }
    if (!std::isfinite(v)) fail(n.line, what + " (" + s + ") is not finite");
    return v;
  }

  [[nodiscard]] std::int64_t integer(const YamlNode& n, const std::string& what) const {
    const std::string& s = scalar(n, what);
    if (!n.plain) fail(n.line, what + " must be a plain integer, not a quoted string");
    std::int64_t v = 0;
    const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
    if (r.ec != std::errc() || r.ptr != s.data() + s.size() || s.empty()) {
      fail(n.line, what + " (" + s + ") is not an integer");
    }
    return v;
  }

  [[nodiscard]] bool boolean(const YamlNode& n, const std::string& what) const {
    const std::string& s = scalar(n, what);
    if (n.plain && s == "true") return true;
    if (n.plain && s == "false") return false;
    fail(n.line, what + " (" + s + ") must be true or false");
  }

  [[nodiscard]] std::string text(const YamlNode& n, const std::string& what) const {
    if (n.kind == YamlNode::Kind::kNull) return {};
    return scalar(n, what);
  }

  static std::string join(const std::string& where, std::string_view key) {
    return where.empty() ? std::string(key) : where + "." + std::string(key);
  }

 private:
  const Source& source_;
};

void read_metadata(const Reader& rd, const YamlNode& m, ModelMetadata& md) {
  rd.expect_map(m, "metadata");
  rd.only(m, {"date", "git_revision", "samples", "noise_v", "fit_quality", "suggested_horizon"},
          "metadata");
  md.date = rd.text(rd.require(m, "date", "metadata"), "metadata.date");
  md.git_revision = rd.text(rd.require(m, "git_revision", "metadata"), "metadata.git_revision");
  md.samples = rd.integer(rd.require(m, "samples", "metadata"), "metadata.samples");

  const YamlNode& noise = rd.require(m, "noise_v", "metadata");
  rd.expect_map(noise, "metadata.noise_v");
  rd.only(noise, {"theta", "vibration"}, "metadata.noise_v");
  md.noise_v[0] = rd.real(rd.require(noise, "theta", "metadata.noise_v"), "metadata.noise_v.theta");
  md.noise_v[1] =
      rd.real(rd.require(noise, "vibration", "metadata.noise_v"), "metadata.noise_v.vibration");

  const YamlNode& fit = rd.require(m, "fit_quality", "metadata");
  const YamlNode& horizon = rd.require(m, "suggested_horizon", "metadata");
  rd.expect_map(fit, "metadata.fit_quality");
  rd.expect_map(horizon, "metadata.suggested_horizon");
  rd.only(fit, {kPairKeys[0][0], kPairKeys[0][1], kPairKeys[1][0], kPairKeys[1][1]},
          "metadata.fit_quality");
  rd.only(horizon, {kPairKeys[0][0], kPairKeys[0][1], kPairKeys[1][0], kPairKeys[1][1]},
          "metadata.suggested_horizon");
  for (int cv = 0; cv < 2; ++cv) {
    for (int mv = 0; mv < 2; ++mv) {
      const char* key = kPairKeys[cv][mv];
      const auto ucv = static_cast<std::size_t>(cv);
      const auto umv = static_cast<std::size_t>(mv);
      md.fit_quality[ucv][umv] = rd.real(rd.require(fit, key, "metadata.fit_quality"),
                                         std::string("metadata.fit_quality.") + key);
      const std::int64_t h = rd.integer(rd.require(horizon, key, "metadata.suggested_horizon"),
                                        std::string("metadata.suggested_horizon.") + key);
      if (h < 0 || h > std::numeric_limits<int>::max()) {
        rd.fail(horizon.line, std::string("metadata.suggested_horizon.") + key + " (" +
                                  std::to_string(h) + ") is out of range");
      }
      md.suggested_horizon[ucv][umv] = static_cast<int>(h);
    }
  }
}

/// The first key a provenance that says what the models mean must have but `p` lacks: every
/// kMeaningKeys and the gain chain of the sensor it names; empty if none is missing.
std::string missing_meaning_key(const std::vector<ProvenanceEntry>& p) {
  const auto has = [&](std::string_view key) -> const ProvenanceEntry* {
    for (const ProvenanceEntry& e : p) {
      if (e.key == key) return &e;
    }
    return nullptr;
  };
  for (const std::string_view k : kMeaningKeys) {
    if (has(k) == nullptr) return std::string(k);
  }
  const bool pvdf = has("plant.vibration_sensor")->value == "pvdf";
  for (const std::string_view k :
       pvdf ? std::span<const std::string_view>(kPvdfChain) : kStrainGaugeChain) {
    if (has(k) == nullptr) return std::string(k);
  }
  return {};
}

/// `provenance`: each value read as the configuration reads that key (type, range, choices) and
/// kept in the configuration's text form, so that compare_provenance compares like with like.
void read_provenance(const Reader& rd, const Source& source, const YamlNode& p,
                     std::vector<ProvenanceEntry>& out) {
  rd.expect_map(p, "provenance");
  Config scratch;
  for (std::size_t i = 0; i < p.map_size(); ++i) {
    const std::string& key = p.key(i).text;
    const detail::ConfigField* field = detail::find_field(key);
    if (field == nullptr || !is_provenance_key(key)) {
      rd.fail(p.key(i).line, "unknown key provenance." + key);
    }
    for (const ProvenanceEntry& e : out) {
      if (e.key == key) rd.fail(p.key(i).line, "provenance." + key + " is given twice");
    }
    detail::assign(scratch, *field, "provenance." + key, p.value(i), source);
    out.push_back({key, detail::format_value(scratch, *field)});
  }
  if (const std::string missing = missing_meaning_key(out); !missing.empty()) {
    rd.fail(p.line, "missing key provenance." + missing +
                        " (what the models mean depends on it; every model file written by "
                        "flexctl has it)");
  }
}

}  // namespace

const char* model_pair_key(int cv, int mv) noexcept {
  if (cv < 0 || cv > 1 || mv < 0 || mv > 1) return "";
  return kPairKeys[cv][mv];
}

std::vector<ProvenanceEntry> provenance_of(const Config& cfg) {
  Config c = cfg;
  std::vector<ProvenanceEntry> out;
  const auto add = [&](std::string_view key) {
    const detail::ConfigField* f = detail::find_field(key);
    out.push_back({std::string(key), detail::format_value(c, *f)});
  };
  add("rig_name");
  for (const std::string_view k : kMeaningKeys) add(k);
  if (cfg.plant.vibration_sensor == hal::VibrationSensor::kPvdf) {
    for (const std::string_view k : kPvdfChain) add(k);
  } else {
    for (const std::string_view k : kStrainGaugeChain) add(k);
  }
  for (const std::string_view k : kInformationalKeys) {
    if (k != "rig_name") add(k);
  }
  return out;
}

std::vector<ProvenanceMismatch> compare_provenance(const std::vector<ProvenanceEntry>& recorded,
                                                   const Config& cfg) {
  const std::vector<ProvenanceEntry> now = provenance_of(cfg);
  const auto value_in = [](const std::vector<ProvenanceEntry>& v,
                           std::string_view key) -> const std::string* {
    for (const ProvenanceEntry& e : v) {
      if (e.key == key) return &e.value;
    }
    return nullptr;
  };
  const std::string* sensor_then = value_in(recorded, "plant.vibration_sensor");
  const std::string* sensor_now = value_in(now, "plant.vibration_sensor");
  const bool other_sensor = sensor_then != nullptr && *sensor_then != *sensor_now;
  std::vector<ProvenanceMismatch> out;
  for (const ProvenanceEntry& e : recorded) {
    if (other_sensor && (among(e.key, kPvdfChain) || among(e.key, kStrainGaugeChain))) continue;
    const std::string* v = value_in(now, e.key);
    // A chain key of the sensor not configured: only listed when the sensor itself is the same.
    if (v == nullptr || *v == e.value) continue;
    out.push_back({e.key, e.value, *v, effect_of(e.key)});
  }
  return out;
}

void check_model_length(std::int64_t length, const std::string& what) {
  if (length > kMaxModelLength) {
    throw ConfigError(what + " gives " + std::to_string(length) +
                      " coefficients per pair; a model file holds at most " +
                      std::to_string(kMaxModelLength) + ": shorten it");
  }
}

std::string format_model_file(const mpc::PlantStepModels& models, const ModelMetadata& metadata,
                              const std::string& path) {
  if (!std::isfinite(models.ts_s) || models.ts_s <= 0.0) {
    write_error(path, "ts_s (" + format_real(models.ts_s) + " s) must be a finite number > 0");
  }
  const Eigen::Index length = models.pair[0][0].length();
  if (length > kMaxModelLength) {
    write_error(path, "the model has " + std::to_string(length) +
                          " coefficients per pair; a model file holds at most " +
                          std::to_string(kMaxModelLength));
  }
  // Each value as the reader will see it again (the configuration's text form), so that the
  // checksum covers what a reader computes it over.
  std::vector<ProvenanceEntry> provenance;
  {
    Config scratch;
    for (const ProvenanceEntry& e : metadata.provenance) {
      const detail::ConfigField* field = detail::find_field(e.key);
      if (field == nullptr || !is_provenance_key(e.key)) {
        write_error(path, "provenance key " + e.key + " is not one");
      }
      const detail::Source source{"provenance." + e.key, false};
      detail::assign(scratch, *field, e.key, detail::parse_document(e.value, source), source);
      provenance.push_back({e.key, detail::format_value(scratch, *field)});
    }
    if (const std::string missing = missing_meaning_key(provenance); !missing.empty()) {
      write_error(path, "the provenance lacks " + missing + " (see provenance_of)");
    }
  }
  std::array<std::array<PairValues, 2>, 2> pairs{};
  std::array<std::array<Eigen::VectorXd, 2>, 2> sigmas;
  for (int cv = 0; cv < 2; ++cv) {
    for (int mv = 0; mv < 2; ++mv) {
      const auto ucv = static_cast<std::size_t>(cv);
      const auto umv = static_cast<std::size_t>(mv);
      const mpc::StepModel& m = models.pair[ucv][umv];
      if (m.length() < 2 || m.length() != length) {
        write_error(path, std::string(kPairKeys[cv][mv]) + " has " + std::to_string(m.length()) +
                              " coefficients; every pair needs the same number, at least 2 (" +
                              kPairKeys[0][0] + " has " + std::to_string(length) + ")");
      }
      if (!m.coefficients().allFinite()) {
        write_error(path, std::string(kPairKeys[cv][mv]) + " has non-finite coefficients");
      }
      const Eigen::VectorXd& sigma = models.coefficient_sigma[ucv][umv];
      if (sigma.size() != 0 && sigma.size() != length) {
        write_error(path, std::string(kPairKeys[cv][mv]) + " has " + std::to_string(sigma.size()) +
                              " sigma values for " + std::to_string(length) + " coefficients");
      }
      if (!sigma.allFinite() || (sigma.size() > 0 && sigma.minCoeff() < 0.0)) {
        write_error(path,
                    std::string(kPairKeys[cv][mv]) + " has a sigma that is not finite and >= 0");
      }
      // Stored as written, so that the checksum covers what a reader gets back.
      Eigen::VectorXd& rounded = sigmas[ucv][umv];
      rounded.resize(sigma.size());
      for (Eigen::Index k = 0; k < sigma.size(); ++k) {
        rounded(k) = std::strtod(format_sigma(sigma(k)).c_str(), nullptr);
      }
      pairs[ucv][umv] = PairValues{m.integrating(), m.slope(), &m.coefficients(), &rounded};
    }
  }
  const auto finite_meta = [&](double v, const char* key) {
    if (!std::isfinite(v)) write_error(path, std::string("metadata.") + key + " is not finite");
    return format_real(v);
  };

  std::string t;
  t.reserve(static_cast<std::size_t>(length) * 8 * kNumberBytes + 8192);
  t += "# flexctl step-response model, written by flexctl identify.\n";
  t += "# Pairs are (CV, MV): coefficients a_1..a_Nm of the CV's response to a unit step of the\n";
  t += "# MV [CV V per MV V at the actuator], slope a_Nm - a_{Nm-1} per sample (integrating),\n";
  t += "# sigma the standard deviation of each coefficient's estimation error.\n";
  t += "# provenance: the configuration the models were identified with, which flexctl\n";
  t += "# compares with the configuration they are used with.\n";
  t += "# The checksum covers all but the metadata: a file whose numbers were edited is refused.\n";
  t += "schema_version: " + std::to_string(kModelSchemaVersion) + "\n";
  t += "ts_s: " + format_real(models.ts_s) + "\n";
  t += "model_length: " + std::to_string(length) + "\n";
  t += "provenance:\n";
  for (const ProvenanceEntry& e : provenance) t += "  " + e.key + ": " + e.value + "\n";
  t += "metadata:\n";
  t += "  date: " + detail::quote(metadata.date.empty() ? utc_now() : metadata.date) + "\n";
  t += "  git_revision: " + detail::quote(metadata.git_revision) + "\n";
  t += "  samples: " + std::to_string(metadata.samples) + "\n";
  t += "  noise_v: {theta: " + finite_meta(metadata.noise_v[0], "noise_v.theta") +
       ", vibration: " + finite_meta(metadata.noise_v[1], "noise_v.vibration") + "}\n";
  for (const char* section : {"fit_quality", "suggested_horizon"}) {
    t += std::string("  ") + section + ": {";
    for (int cv = 0; cv < 2; ++cv) {
      for (int mv = 0; mv < 2; ++mv) {
        const auto ucv = static_cast<std::size_t>(cv);
        const auto umv = static_cast<std::size_t>(mv);
        t += (cv + mv == 0 ? "" : ", ");
        t += kPairKeys[cv][mv];
        t += ": ";
        t += std::string_view(section) == "fit_quality"
                 ? finite_meta(metadata.fit_quality[ucv][umv], "fit_quality")
                 : std::to_string(metadata.suggested_horizon[ucv][umv]);
      }
    }
    t += "}\n";
  }
  const auto numbers = [&](const char* key, const Eigen::VectorXd& v) {
    t += std::string("  ") + key + ": [";
    for (Eigen::Index k = 0; k < v.size(); ++k) {
      if (k % kNumbersPerLine == 0) t += "\n    ";
      t += format_real(v(k));
      if (k + 1 < v.size()) t += ", ";
    }
    t += "]\n";
  };
  for (int cv = 0; cv < 2; ++cv) {
    for (int mv = 0; mv < 2; ++mv) {
      const PairValues& pv = pairs[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)];
      t += std::string(kPairKeys[cv][mv]) + ":\n";
      t += std::string("  integrating: ") + (pv.integrating ? "true" : "false") + "\n";
      t += "  slope: " + format_real(pv.slope) + "\n";
      numbers("coefficients", *pv.coefficients);
      if (pv.sigma->size() > 0) numbers("sigma", *pv.sigma);
    }
  }
  t += "checksum: " +
       detail::quote(checksum_text(kModelSchemaVersion, models.ts_s,
                                   static_cast<std::int64_t>(length), provenance, pairs)) +
       "\n";
  t += "end: true\n";
  return t;
}

void write_model_file(const std::string& path, const mpc::PlantStepModels& models,
                      const ModelMetadata& metadata) {
  if (path.empty()) throw ConfigError("model file name is empty");
  write_atomically(path, format_model_file(models, metadata, path));
}

ModelFile read_model_file(const std::string& path) {
  return parse_model_file(read_text(path), path);
}

ModelFile parse_model_file(std::string_view text, const std::string& path) {
  const Source source{path, true};
  // read_text has bounded the size by the declared model length.
  const YamlNode root = detail::parse_document(text, source, text.size());
  const Reader rd(source);
  if (root.kind == YamlNode::Kind::kNull) {
    rd.fail(root.line, "the file is empty: truncated or not written by flexctl identify");
  }
  if (root.kind != YamlNode::Kind::kMap) {
    rd.fail(root.line, "a model file is a YAML mapping (schema_version, ts_s, ...), not " +
                           std::string(detail::describe(root.kind)));
  }
  // Truncation first: a file cut short is the likeliest damage, and the message should say so
  // rather than name whichever key happened to go missing.
  const std::size_t n_keys = root.map_size();
  if (n_keys == 0 || root.key(n_keys - 1).text != "end") {
    rd.fail(n_keys == 0 ? root.line : root.key(n_keys - 1).line,
            "the file does not end with 'end: true': it was truncated or not written by flexctl "
            "identify");
  }
  if (!rd.boolean(root.value(n_keys - 1), "end")) {
    rd.fail(root.value(n_keys - 1).line, "end must be true");
  }

  const YamlNode& schema = rd.require(root, "schema_version", "");
  const std::int64_t version = rd.integer(schema, "schema_version");
  if (version == 1) {
    rd.fail(schema.line,
            "schema_version 1 records neither the configuration the models were identified with "
            "nor their noise, which this flexctl checks before it uses them: identify the model "
            "again");
  }
  if (version != kModelSchemaVersion) {
    rd.fail(schema.line, "schema_version " + std::to_string(version) +
                             " is not supported; this "
                             "flexctl reads schema_version " +
                             std::to_string(kModelSchemaVersion));
  }
  rd.only(root,
          {"schema_version", "ts_s", "model_length", "provenance", "metadata", kPairKeys[0][0],
           kPairKeys[0][1], kPairKeys[1][0], kPairKeys[1][1], "checksum", "end"},
          "");

  ModelFile out;
  out.path = path;
  const YamlNode& ts_node = rd.require(root, "ts_s", "");
  const double ts = rd.real(ts_node, "ts_s");
  if (!(ts > 0.0)) rd.fail(ts_node.line, "ts_s (" + ts_node.text + ") must be > 0");
  const YamlNode& length_node = rd.require(root, "model_length", "");
  const std::int64_t length = rd.integer(length_node, "model_length");
  if (length < 2 || length > kMaxModelLength) {
    rd.fail(length_node.line, "model_length (" + length_node.text + ") must be in 2.." +
                                  std::to_string(kMaxModelLength) + " coefficients");
  }
  read_provenance(rd, source, rd.require(root, "provenance", ""), out.metadata.provenance);
  read_metadata(rd, rd.require(root, "metadata", ""), out.metadata);

  std::array<std::array<Eigen::VectorXd, 2>, 2> coefficients;
  std::array<std::array<Eigen::VectorXd, 2>, 2> sigmas;
  std::array<std::array<PairValues, 2>, 2> pairs{};
  const auto numbers = [&](const YamlNode& n, const std::string& what, Eigen::VectorXd& v) {
    if (n.kind != YamlNode::Kind::kSequence) {
      rd.fail(n.line, what + " must be a sequence of numbers, not " +
                          std::string(detail::describe(n.kind)));
    }
    if (static_cast<std::int64_t>(n.items.size()) != length) {
      rd.fail(n.line, what + " has " + std::to_string(n.items.size()) +
                          " values; model_length is " + std::to_string(length));
    }
    v.resize(length);
    for (Eigen::Index k = 0; k < length; ++k) {
      v(k) =
          rd.real(n.items[static_cast<std::size_t>(k)], what + "[" + std::to_string(k + 1) + "]");
    }
  };
  for (int cv = 0; cv < 2; ++cv) {
    for (int mv = 0; mv < 2; ++mv) {
      const auto ucv = static_cast<std::size_t>(cv);
      const auto umv = static_cast<std::size_t>(mv);
      const std::string key = kPairKeys[cv][mv];
      const YamlNode& pn = rd.require(root, key, "");
      rd.expect_map(pn, key);
      rd.only(pn, {"integrating", "slope", "coefficients", "sigma"}, key);
      PairValues& pv = pairs[ucv][umv];
      pv.integrating = rd.boolean(rd.require(pn, "integrating", key), key + ".integrating");
      const YamlNode& slope_node = rd.require(pn, "slope", key);
      pv.slope = rd.real(slope_node, key + ".slope");
      Eigen::VectorXd& a = coefficients[ucv][umv];
      numbers(rd.require(pn, "coefficients", key), key + ".coefficients", a);
      pv.coefficients = &a;
      if (const YamlNode* sn = rd.find(pn, "sigma")) {
        numbers(*sn, key + ".sigma", sigmas[ucv][umv]);
        if (sigmas[ucv][umv].minCoeff() < 0.0) rd.fail(sn->line, key + ".sigma must be >= 0");
      }
      pv.sigma = &sigmas[ucv][umv];
      const double expected = pv.integrating ? final_slope(a) : 0.0;
      const double scale = a.cwiseAbs().maxCoeff();
      if (std::abs(pv.slope - expected) > kSlopeTolerance * scale) {
        rd.fail(slope_node.line,
                key + ".slope (" + slope_node.text + ") must be " +
                    (pv.integrating ? "a_Nm - a_{Nm-1} = " + format_real(expected)
                                    : std::string("0 for a pair that is not integrating")));
      }
    }
  }

  const YamlNode& sum_node = rd.require(root, "checksum", "");
  const std::string& stored = rd.scalar(sum_node, "checksum");
  const std::string computed = checksum_text(version, ts, length, out.metadata.provenance, pairs);
  if (stored.rfind(kChecksumPrefix, 0) != 0) {
    rd.fail(sum_node.line, "checksum (" + stored + ") must start with " + kChecksumPrefix);
  }
  if (stored != computed) {
    rd.fail(sum_node.line, "checksum mismatch (stored " + stored + ", computed " + computed +
                               "): the coefficients or settings were edited or corrupted; "
                               "identify the model again");
  }

  out.models.ts_s = ts;
  out.models.identified = true;
  for (int cv = 0; cv < 2; ++cv) {
    for (int mv = 0; mv < 2; ++mv) {
      const auto ucv = static_cast<std::size_t>(cv);
      const auto umv = static_cast<std::size_t>(mv);
      out.models.pair[ucv][umv] =
          mpc::StepModel(std::move(coefficients[ucv][umv]), pairs[ucv][umv].integrating);
      out.models.coefficient_sigma[ucv][umv] = std::move(sigmas[ucv][umv]);
    }
  }
  return out;
}

void check_compatible(const ModelFile& model, double period_s) {
  if (!std::isfinite(period_s) || period_s <= 0.0) {
    throw ConfigError("check_compatible: loop period " + format_real(period_s) +
                      " s must be a finite number > 0");
  }
  const double ts = model.models.ts_s;
  // Both come from decimal text (ms in the config, s in the file): allow rounding, not a
  // different period.
  if (std::abs(ts - period_s) > 1e-9 * period_s) {
    throw ConfigError("model file " + model.path + " was identified at ts_s = " + format_real(ts) +
                      " s, but loop.period_ms is " + format_real(period_s * 1e3) +
                      " ms: step coefficients are per sample, so identify the model again at "
                      "this period");
  }
}

}  // namespace flexctl::config
