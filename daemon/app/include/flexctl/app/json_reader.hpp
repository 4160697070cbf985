#pragma once

/// @file
/// A strict JSON reader (RFC 8259) for what comes in over the control socket: one value per
/// call, with bounded depth and size, so a hostile line costs at most a bounded amount of work
/// and memory. The writer for what goes out is json.hpp. Not real-time safe.

#include <cstddef>
#include <string>
#include <string_view>
#include <utility>
#include <variant>
#include <vector>

namespace flexctl::app {

/// One JSON value. Numbers are doubles (the protocol has no integers beyond 2^53).
class JsonValue {
 public:
  enum class Type { kNull, kBool, kNumber, kString, kArray, kObject };
  using Member = std::pair<std::string, JsonValue>;

  JsonValue() = default;
  static JsonValue boolean(bool b);
  static JsonValue number(double v);
  static JsonValue string(std::string s);
  static JsonValue array(std::vector<JsonValue> items);
  static JsonValue object(std::vector<Member> members);

  [[nodiscard]] Type type() const noexcept { return type_; }
  [[nodiscard]] bool is_null() const noexcept { return type_ == Type::kNull; }
  [[nodiscard]] bool is_bool() const noexcept { return type_ == Type::kBool; }
  [[nodiscard]] bool is_number() const noexcept { return type_ == Type::kNumber; }
  [[nodiscard]] bool is_string() const noexcept { return type_ == Type::kString; }
  [[nodiscard]] bool is_array() const noexcept { return type_ == Type::kArray; }
  [[nodiscard]] bool is_object() const noexcept { return type_ == Type::kObject; }

  /// The value of a bool, number or string; meaningless for another type.
  [[nodiscard]] bool as_bool() const noexcept { return bool_; }
  [[nodiscard]] double as_number() const noexcept { return number_; }
  [[nodiscard]] const std::string& as_string() const noexcept { return string_; }
  /// The items of an array, the members of an object, in document order (empty otherwise).
  [[nodiscard]] const std::vector<JsonValue>& items() const noexcept { return items_; }
  [[nodiscard]] const std::vector<Member>& members() const noexcept { return members_; }
  /// The member `key` of an object, or nullptr.
  [[nodiscard]] const JsonValue* find(std::string_view key) const noexcept;

 private:
  Type type_ = Type::kNull;
  bool bool_ = false;
  double number_ = 0.0;
  std::string string_;
  std::vector<JsonValue> items_;
  std::vector<Member> members_;
};

/// "null", "boolean", "number", "string", "array", "object".
[[nodiscard]] std::string_view to_string(JsonValue::Type t) noexcept;

/// Bounds on what one parse may take.
struct JsonLimits {
  std::size_t max_depth = 8;     ///< nested arrays and objects
  std::size_t max_items = 256;   ///< array items and object members, all levels together
  std::size_t max_bytes = 4096;  ///< the text
};

/// Parses exactly one JSON value (whitespace around it allowed). Strict: no comments, no
/// trailing commas, no duplicate member names, no non-finite numbers, strings of well-formed
/// UTF-8 without raw control characters (escapes, \uXXXX with surrogate pairs, are decoded).
/// Returns the value, or a message saying what is wrong at which byte offset.
[[nodiscard]] std::variant<JsonValue, std::string> parse_json(std::string_view text,
                                                              const JsonLimits& limits = {});

/// Writes `v` as a value of `w` (members in their order), so a value read from JsonWriter's text
/// is written back as the same text.
void write_json_value(class JsonWriter& w, const JsonValue& v);

/// Whether `s` is well-formed UTF-8 (no overlong forms, no surrogates, at most U+10FFFF).
[[nodiscard]] bool valid_utf8(std::string_view s) noexcept;

}  // namespace flexctl::app
