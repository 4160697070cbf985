#pragma once

/// @file
/// A minimal streaming JSON writer for the command line's `--json` outputs (write-only; no JSON
/// library is needed to produce a few flat objects). Not real-time safe.

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace flexctl::app {

/// How a JsonWriter writes doubles.
enum class JsonNumbers : std::uint8_t {
  kTenDigits,  ///< %.10g: short, for people and scripts (simulate, run, status, analyze)
  kRoundTrip,  ///< the shortest text that reads back to the same double (a sweep's shards merge
               ///< to the bytes of the whole run)
};

/// Builds one JSON document. Non-finite numbers are written as null (JSON has no NaN).
class JsonWriter {
 public:
  explicit JsonWriter(JsonNumbers numbers = JsonNumbers::kTenDigits) : numbers_(numbers) {}

  JsonWriter& begin_object();
  JsonWriter& end_object();
  JsonWriter& begin_array();
  JsonWriter& end_array();
  /// Key of the next value inside an object.
  JsonWriter& key(std::string_view k);
  JsonWriter& value(double v);
  JsonWriter& value(long long v);
  JsonWriter& value(int v) { return value(static_cast<long long>(v)); }
  JsonWriter& value(unsigned long long v);
  JsonWriter& value(bool v);
  JsonWriter& value(std::string_view v);
  JsonWriter& value(const char* v) { return value(std::string_view(v)); }
  JsonWriter& null();
  /// A value that is already JSON text (another writer's str()), written as it is.
  JsonWriter& raw(std::string_view json);
  /// An array of numbers.
  JsonWriter& value(const std::vector<double>& v);

  [[nodiscard]] const std::string& str() const noexcept { return out_; }

 private:
  void separate();
  JsonNumbers numbers_;
  std::string out_;
  std::vector<bool> first_;  // one entry per open container: no element written yet
  bool after_key_ = false;
};

/// The shortest text that reads back (strtod) to exactly `v`, e.g. "0.1", "45", "-2.5e-300";
/// finite v only.
[[nodiscard]] std::string round_trip_text(double v);

/// `s` with JSON string escapes applied (no surrounding quotes).
[[nodiscard]] std::string json_escape(std::string_view s);

}  // namespace flexctl::app
