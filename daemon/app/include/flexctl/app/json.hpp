#pragma once

/// @file
/// A minimal streaming JSON writer for the command line's `--json` outputs (write-only; no JSON
/// library is needed to produce a few flat objects). Not real-time safe.

#include <string>
#include <string_view>
#include <vector>

namespace flexctl::app {

/// Builds one JSON document. Non-finite numbers are written as null (JSON has no NaN).
class JsonWriter {
 public:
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
  std::string out_;
  std::vector<bool> first_;  // one entry per open container: no element written yet
  bool after_key_ = false;
};

/// `s` with JSON string escapes applied (no surrounding quotes).
[[nodiscard]] std::string json_escape(std::string_view s);

}  // namespace flexctl::app
