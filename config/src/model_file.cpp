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
#include <string_view>
#include <utility>

#include "errors.hpp"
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

// ---- number text ------------------------------------------------------------------------------

/// Shortest text that reads back to exactly `v` (finite).
std::string format_real(double v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

// ---- checksum -----------------------------------------------------------------------------------

class Fnv1a64 {
 public:
  void bytes(const void* data, std::size_t n) noexcept {
    const auto* p = static_cast<const unsigned char*>(data);
    for (std::size_t i = 0; i < n; ++i) {
      h_ ^= p[i];
      h_ *= 1099511628211ull;
    }
  }
  /// Little-endian, so the value does not depend on the host's byte order.
  void u64(std::uint64_t v) noexcept {
    unsigned char b[8];
    for (int i = 0; i < 8; ++i) b[i] = static_cast<unsigned char>(v >> (8 * i));
    bytes(b, 8);
  }
  void real(double v) noexcept {
    std::uint64_t bits = 0;
    std::memcpy(&bits, &v, sizeof bits);
    u64(bits);
  }
  [[nodiscard]] std::uint64_t value() const noexcept { return h_; }

 private:
  std::uint64_t h_ = 14695981039346656037ull;
};

struct PairValues {
  bool integrating = false;
  double slope = 0.0;
  const Eigen::VectorXd* coefficients = nullptr;
};

std::string checksum_text(std::int64_t schema, double ts_s, std::int64_t length,
                          const std::array<std::array<PairValues, 2>, 2>& pairs) {
  Fnv1a64 h;
  h.bytes("flexctl-model", 13);
  h.u64(static_cast<std::uint64_t>(schema));
  h.real(ts_s);
  h.u64(static_cast<std::uint64_t>(length));
  for (int cv = 0; cv < 2; ++cv) {
    for (int mv = 0; mv < 2; ++mv) {
      const PairValues& p = pairs[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)];
      h.u64(p.integrating ? 1u : 0u);
      h.real(p.slope);
      const Eigen::VectorXd& a = *p.coefficients;
      h.u64(static_cast<std::uint64_t>(a.size()));
      for (Eigen::Index k = 0; k < a.size(); ++k) h.real(a(k));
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
  // One byte past the limit, so a file that is too large is refused without reading it all.
  std::string text(detail::kMaxTextBytes + 1, '\0');
  in.read(text.data(), static_cast<std::streamsize>(text.size()));
  if (in.bad()) throw ConfigError("cannot read model file " + path + ": " + std::strerror(errno));
  text.resize(static_cast<std::size_t>(in.gcount()));
  if (text.size() > detail::kMaxTextBytes) {
    throw ConfigError("model file " + path + " is larger than " +
                      std::to_string(detail::kMaxTextBytes) +
                      " bytes; a flexctl model file is at most that long");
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
  rd.only(m,
          {"rig_name", "date", "git_revision", "backend", "samples", "plan", "noise_v",
           "fit_quality", "suggested_horizon"},
          "metadata");
  md.rig_name = rd.text(rd.require(m, "rig_name", "metadata"), "metadata.rig_name");
  md.date = rd.text(rd.require(m, "date", "metadata"), "metadata.date");
  md.git_revision = rd.text(rd.require(m, "git_revision", "metadata"), "metadata.git_revision");
  md.backend = rd.text(rd.require(m, "backend", "metadata"), "metadata.backend");
  md.samples = rd.integer(rd.require(m, "samples", "metadata"), "metadata.samples");

  const YamlNode& plan = rd.require(m, "plan", "metadata");
  rd.expect_map(plan, "metadata.plan");
  rd.only(plan,
          {"motor_amplitude_v", "pzt_amplitude_v", "motor_pulse_s", "hold_s", "rest_s", "repeats",
           "travel_limit_deg", "prbs"},
          "metadata.plan");
  const auto preal = [&](const char* key) {
    return rd.real(rd.require(plan, key, "metadata.plan"), std::string("metadata.plan.") + key);
  };
  md.plan.motor_amplitude_v = preal("motor_amplitude_v");
  md.plan.pzt_amplitude_v = preal("pzt_amplitude_v");
  md.plan.motor_pulse_s = preal("motor_pulse_s");
  md.plan.hold_s = preal("hold_s");
  md.plan.rest_s = preal("rest_s");
  md.plan.travel_limit_deg = preal("travel_limit_deg");
  const std::int64_t repeats =
      rd.integer(rd.require(plan, "repeats", "metadata.plan"), "metadata.plan.repeats");
  if (repeats < 0 || repeats > std::numeric_limits<int>::max()) {
    rd.fail(plan.line, "metadata.plan.repeats (" + std::to_string(repeats) + ") is out of range");
  }
  md.plan.repeats = static_cast<int>(repeats);
  md.plan.prbs = rd.boolean(rd.require(plan, "prbs", "metadata.plan"), "metadata.plan.prbs");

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

}  // namespace

const char* model_pair_key(int cv, int mv) noexcept {
  if (cv < 0 || cv > 1 || mv < 0 || mv > 1) return "";
  return kPairKeys[cv][mv];
}

std::string format_model_file(const mpc::PlantStepModels& models, const ModelMetadata& metadata,
                              const std::string& path) {
  if (!std::isfinite(models.ts_s) || models.ts_s <= 0.0) {
    write_error(path, "ts_s (" + format_real(models.ts_s) + " s) must be a finite number > 0");
  }
  const Eigen::Index length = models.pair[0][0].length();
  std::array<std::array<PairValues, 2>, 2> pairs{};
  for (int cv = 0; cv < 2; ++cv) {
    for (int mv = 0; mv < 2; ++mv) {
      const mpc::StepModel& m =
          models.pair[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)];
      if (m.length() < 2 || m.length() != length) {
        write_error(path, std::string(kPairKeys[cv][mv]) + " has " + std::to_string(m.length()) +
                              " coefficients; every pair needs the same number, at least 2 (" +
                              kPairKeys[0][0] + " has " + std::to_string(length) + ")");
      }
      if (!m.coefficients().allFinite()) {
        write_error(path, std::string(kPairKeys[cv][mv]) + " has non-finite coefficients");
      }
      pairs[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)] =
          PairValues{m.integrating(), m.slope(), &m.coefficients()};
    }
  }
  const auto finite_meta = [&](double v, const char* key) {
    if (!std::isfinite(v)) write_error(path, std::string("metadata.") + key + " is not finite");
    return format_real(v);
  };

  std::string t;
  t.reserve(static_cast<std::size_t>(length) * 4 * 26 + 4096);
  t += "# flexctl step-response model, written by flexctl identify.\n";
  t += "# Pairs are (CV, MV): coefficients a_1..a_Nm of the CV's response to a unit step of the\n";
  t += "# MV [CV V per MV V at the actuator], slope a_Nm - a_{Nm-1} per sample (integrating).\n";
  t += "# The checksum covers schema_version, ts_s, model_length and every pair: a file whose\n";
  t += "# numbers were edited is refused. Metadata is informational.\n";
  t += "schema_version: " + std::to_string(kModelSchemaVersion) + "\n";
  t += "ts_s: " + format_real(models.ts_s) + "\n";
  t += "model_length: " + std::to_string(length) + "\n";
  t += "metadata:\n";
  t += "  rig_name: " + detail::quote(metadata.rig_name) + "\n";
  t += "  date: " + detail::quote(metadata.date.empty() ? utc_now() : metadata.date) + "\n";
  t += "  git_revision: " + detail::quote(metadata.git_revision) + "\n";
  t += "  backend: " + detail::quote(metadata.backend) + "\n";
  t += "  samples: " + std::to_string(metadata.samples) + "\n";
  const IdentificationParams& p = metadata.plan;
  t += "  plan:\n";
  t +=
      "    motor_amplitude_v: " + finite_meta(p.motor_amplitude_v, "plan.motor_amplitude_v") + "\n";
  t += "    pzt_amplitude_v: " + finite_meta(p.pzt_amplitude_v, "plan.pzt_amplitude_v") + "\n";
  t += "    motor_pulse_s: " + finite_meta(p.motor_pulse_s, "plan.motor_pulse_s") + "\n";
  t += "    hold_s: " + finite_meta(p.hold_s, "plan.hold_s") + "\n";
  t += "    rest_s: " + finite_meta(p.rest_s, "plan.rest_s") + "\n";
  t += "    repeats: " + std::to_string(p.repeats) + "\n";
  t += "    travel_limit_deg: " + finite_meta(p.travel_limit_deg, "plan.travel_limit_deg") + "\n";
  t += std::string("    prbs: ") + (p.prbs ? "true" : "false") + "\n";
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
  for (int cv = 0; cv < 2; ++cv) {
    for (int mv = 0; mv < 2; ++mv) {
      const PairValues& pv = pairs[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)];
      t += std::string(kPairKeys[cv][mv]) + ":\n";
      t += std::string("  integrating: ") + (pv.integrating ? "true" : "false") + "\n";
      t += "  slope: " + format_real(pv.slope) + "\n";
      t += "  coefficients: [";
      const Eigen::VectorXd& a = *pv.coefficients;
      for (Eigen::Index k = 0; k < a.size(); ++k) {
        if (k % kNumbersPerLine == 0) t += "\n    ";
        t += format_real(a(k));
        if (k + 1 < a.size()) t += ", ";
      }
      t += "]\n";
    }
  }
  t += "checksum: " +
       detail::quote(checksum_text(kModelSchemaVersion, models.ts_s,
                                   static_cast<std::int64_t>(length), pairs)) +
       "\n";
  t += "end: true\n";
  if (t.size() > detail::kMaxTextBytes) {
    write_error(path, "the model (" + std::to_string(length) + " coefficients per pair) takes " +
                          std::to_string(t.size()) + " bytes; model files are read up to " +
                          std::to_string(detail::kMaxTextBytes) +
                          " bytes: use a shorter controller.model_length_s");
  }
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
  const YamlNode root = detail::parse_document(text, source);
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
  if (version != kModelSchemaVersion) {
    rd.fail(schema.line, "schema_version " + std::to_string(version) +
                             " is not supported; this "
                             "flexctl reads schema_version " +
                             std::to_string(kModelSchemaVersion));
  }
  rd.only(root,
          {"schema_version", "ts_s", "model_length", "metadata", kPairKeys[0][0], kPairKeys[0][1],
           kPairKeys[1][0], kPairKeys[1][1], "checksum", "end"},
          "");

  ModelFile out;
  out.path = path;
  const YamlNode& ts_node = rd.require(root, "ts_s", "");
  const double ts = rd.real(ts_node, "ts_s");
  if (!(ts > 0.0)) rd.fail(ts_node.line, "ts_s (" + ts_node.text + ") must be > 0");
  const YamlNode& length_node = rd.require(root, "model_length", "");
  const std::int64_t length = rd.integer(length_node, "model_length");
  if (length < 2 || length > static_cast<std::int64_t>(detail::kMaxTextBytes)) {
    rd.fail(length_node.line, "model_length (" + length_node.text + ") must be in 2.." +
                                  std::to_string(detail::kMaxTextBytes) + " coefficients");
  }
  read_metadata(rd, rd.require(root, "metadata", ""), out.metadata);

  std::array<std::array<Eigen::VectorXd, 2>, 2> coefficients;
  std::array<std::array<PairValues, 2>, 2> pairs{};
  for (int cv = 0; cv < 2; ++cv) {
    for (int mv = 0; mv < 2; ++mv) {
      const std::string key = kPairKeys[cv][mv];
      const YamlNode& pn = rd.require(root, key, "");
      rd.expect_map(pn, key);
      rd.only(pn, {"integrating", "slope", "coefficients"}, key);
      PairValues& pv = pairs[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)];
      pv.integrating = rd.boolean(rd.require(pn, "integrating", key), key + ".integrating");
      const YamlNode& slope_node = rd.require(pn, "slope", key);
      pv.slope = rd.real(slope_node, key + ".slope");
      const YamlNode& cn = rd.require(pn, "coefficients", key);
      if (cn.kind != YamlNode::Kind::kSequence) {
        rd.fail(cn.line, key + ".coefficients must be a sequence of numbers, not " +
                             std::string(detail::describe(cn.kind)));
      }
      if (static_cast<std::int64_t>(cn.items.size()) != length) {
        rd.fail(cn.line, key + ".coefficients has " + std::to_string(cn.items.size()) +
                             " values; model_length is " + std::to_string(length));
      }
      Eigen::VectorXd& a = coefficients[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)];
      a.resize(length);
      for (Eigen::Index k = 0; k < length; ++k) {
        a(k) = rd.real(cn.items[static_cast<std::size_t>(k)],
                       key + ".coefficients[" + std::to_string(k + 1) + "]");
      }
      pv.coefficients = &a;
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
  const std::string computed = checksum_text(version, ts, length, pairs);
  if (stored.rfind(kChecksumPrefix, 0) != 0) {
    rd.fail(sum_node.line, "checksum (" + stored + ") must start with " + kChecksumPrefix);
  }
  if (stored != computed) {
    rd.fail(sum_node.line, "checksum mismatch (stored " + stored + ", computed " + computed +
                               "): the coefficients or settings were edited or corrupted; "
                               "identify the model again");
  }

  out.models.ts_s = ts;
  for (int cv = 0; cv < 2; ++cv) {
    for (int mv = 0; mv < 2; ++mv) {
      const auto ucv = static_cast<std::size_t>(cv);
      const auto umv = static_cast<std::size_t>(mv);
      out.models.pair[ucv][umv] =
          mpc::StepModel(std::move(coefficients[ucv][umv]), pairs[ucv][umv].integrating);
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
