#include "flexctl/app/json_reader.hpp"

#include <charconv>
#include <cmath>
#include <cstdint>

#include "flexctl/app/json.hpp"

namespace flexctl::app {

JsonValue JsonValue::boolean(bool b) {
  JsonValue v;
  v.type_ = Type::kBool;
  v.bool_ = b;
  return v;
}

JsonValue JsonValue::number(double x) {
  JsonValue v;
  v.type_ = Type::kNumber;
  v.number_ = x;
  return v;
}

JsonValue JsonValue::string(std::string s) {
  JsonValue v;
  v.type_ = Type::kString;
  v.string_ = std::move(s);
  return v;
}

JsonValue JsonValue::array(std::vector<JsonValue> items) {
  JsonValue v;
  v.type_ = Type::kArray;
  v.items_ = std::move(items);
  return v;
}

JsonValue JsonValue::object(std::vector<Member> members) {
  JsonValue v;
  v.type_ = Type::kObject;
  v.members_ = std::move(members);
  return v;
}

const JsonValue* JsonValue::find(std::string_view key) const noexcept {
  for (const Member& m : members_) {
    if (m.first == key) return &m.second;
  }
  return nullptr;
}

std::string_view to_string(JsonValue::Type t) noexcept {
  switch (t) {
    case JsonValue::Type::kNull:
      return "null";
    case JsonValue::Type::kBool:
      return "boolean";
    case JsonValue::Type::kNumber:
      return "number";
    case JsonValue::Type::kString:
      return "string";
    case JsonValue::Type::kArray:
      return "array";
    case JsonValue::Type::kObject:
      return "object";
  }
  return "unknown";
}

bool valid_utf8(std::string_view s) noexcept {
  std::size_t i = 0;
  while (i < s.size()) {
    const auto c = static_cast<unsigned char>(s[i]);
    std::size_t n = 0;
    std::uint32_t cp = 0;
    if (c < 0x80) {
      ++i;
      continue;
    }
    if ((c & 0xE0u) == 0xC0u) {
      n = 1;
      cp = c & 0x1Fu;
    } else if ((c & 0xF0u) == 0xE0u) {
      n = 2;
      cp = c & 0x0Fu;
    } else if ((c & 0xF8u) == 0xF0u) {
      n = 3;
      cp = c & 0x07u;
    } else {
      return false;
    }
    if (i + n >= s.size()) return false;  // truncated sequence
    for (std::size_t k = 1; k <= n; ++k) {
      const auto cc = static_cast<unsigned char>(s[i + k]);
      if ((cc & 0xC0u) != 0x80u) return false;
      cp = (cp << 6) | (cc & 0x3Fu);
    }
    constexpr std::uint32_t kMin[4] = {0, 0x80, 0x800, 0x10000};
    if (cp < kMin[n] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return false;
    i += n + 1;
  }
  return true;
}

namespace {

/// Recursive descent over the text; the first error stops it and is kept with its offset.
class Parser {
 public:
  Parser(std::string_view text, const JsonLimits& limits) : s_(text), limits_(limits) {}

  std::variant<JsonValue, std::string> run() {
    if (s_.size() > limits_.max_bytes) {
      return "JSON text of " + std::to_string(s_.size()) + " bytes is longer than " +
             std::to_string(limits_.max_bytes);
    }
    if (!valid_utf8(s_)) return std::string("JSON text is not valid UTF-8");
    JsonValue v = value(0);
    if (error_.empty()) {
      skip_ws();
      if (i_ != s_.size()) fail("unexpected text after the JSON value");
    }
    if (!error_.empty()) return error_ + " at byte " + std::to_string(error_at_);
    return v;
  }

 private:
  void fail(const std::string& what) {
    if (error_.empty()) {
      error_ = what;
      error_at_ = i_;
    }
  }
  void skip_ws() {
    while (i_ < s_.size() && (s_[i_] == ' ' || s_[i_] == '\t' || s_[i_] == '\n' || s_[i_] == '\r'))
      ++i_;
  }
  bool literal(std::string_view word) {
    if (s_.substr(i_, word.size()) != word) return false;
    i_ += word.size();
    return true;
  }
  bool count_item() {
    if (++items_ > limits_.max_items) {
      fail("more than " + std::to_string(limits_.max_items) + " items");
      return false;
    }
    return true;
  }

  JsonValue value(std::size_t depth) {
    skip_ws();
    if (i_ >= s_.size()) {
      fail("unexpected end of the JSON text");
      return {};
    }
    const char c = s_[i_];
    if (c == '{' || c == '[') {
      if (depth >= limits_.max_depth) {
        fail("nested deeper than " + std::to_string(limits_.max_depth));
        return {};
      }
      return c == '{' ? object(depth + 1) : array(depth + 1);
    }
    if (c == '"') return JsonValue::string(string());
    if (c == '-' || (c >= '0' && c <= '9')) return number();
    if (literal("true")) return JsonValue::boolean(true);
    if (literal("false")) return JsonValue::boolean(false);
    if (literal("null")) return {};
    fail("unexpected character");
    return {};
  }

  JsonValue object(std::size_t depth) {
    ++i_;  // '{'
    std::vector<JsonValue::Member> members;
    skip_ws();
    if (i_ < s_.size() && s_[i_] == '}') {
      ++i_;
      return JsonValue::object(std::move(members));
    }
    while (error_.empty()) {
      skip_ws();
      if (i_ >= s_.size() || s_[i_] != '"') {
        fail("expected a member name in quotes");
        break;
      }
      std::string key = string();
      for (const JsonValue::Member& m : members) {
        if (m.first == key) fail("duplicate member \"" + key.substr(0, 32) + "\"");
      }
      skip_ws();
      if (i_ >= s_.size() || s_[i_] != ':') {
        fail("expected ':' after a member name");
        break;
      }
      ++i_;
      if (!count_item()) break;
      JsonValue v = value(depth);
      members.emplace_back(std::move(key), std::move(v));
      skip_ws();
      if (i_ < s_.size() && s_[i_] == ',') {
        ++i_;
        continue;
      }
      if (i_ < s_.size() && s_[i_] == '}') {
        ++i_;
        break;
      }
      fail("expected ',' or '}' in an object");
    }
    return JsonValue::object(std::move(members));
  }

  JsonValue array(std::size_t depth) {
    ++i_;  // '['
    std::vector<JsonValue> items;
    skip_ws();
    if (i_ < s_.size() && s_[i_] == ']') {
      ++i_;
      return JsonValue::array(std::move(items));
    }
    while (error_.empty()) {
      if (!count_item()) break;
      items.push_back(value(depth));
      skip_ws();
      if (i_ < s_.size() && s_[i_] == ',') {
        ++i_;
        continue;
      }
      if (i_ < s_.size() && s_[i_] == ']') {
        ++i_;
        break;
      }
      fail("expected ',' or ']' in an array");
    }
    return JsonValue::array(std::move(items));
  }

  static int hex(char c) noexcept {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
  }

  /// Four hex digits after "\u"; -1 on a malformed escape.
  long hex4() {
    if (i_ + 4 > s_.size()) return -1;
    long v = 0;
    for (std::size_t k = 0; k < 4; ++k) {
      const int h = hex(s_[i_ + k]);
      if (h < 0) return -1;
      v = v * 16 + h;
    }
    i_ += 4;
    return v;
  }

  static void append_utf8(std::string& out, std::uint32_t cp) {
    if (cp < 0x80) {
      out += static_cast<char>(cp);
    } else if (cp < 0x800) {
      out += static_cast<char>(0xC0 | (cp >> 6));
      out += static_cast<char>(0x80 | (cp & 0x3F));
    } else if (cp < 0x10000) {
      out += static_cast<char>(0xE0 | (cp >> 12));
      out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
      out += static_cast<char>(0x80 | (cp & 0x3F));
    } else {
      out += static_cast<char>(0xF0 | (cp >> 18));
      out += static_cast<char>(0x80 | ((cp >> 12) & 0x3F));
      out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
      out += static_cast<char>(0x80 | (cp & 0x3F));
    }
  }

  std::string string() {
    ++i_;  // opening quote
    std::string out;
    while (error_.empty()) {
      if (i_ >= s_.size()) {
        fail("unterminated string");
        break;
      }
      const auto c = static_cast<unsigned char>(s_[i_]);
      if (c == '"') {
        ++i_;
        break;
      }
      if (c < 0x20) {
        fail("control character in a string");
        break;
      }
      if (c != '\\') {
        out += static_cast<char>(c);
        ++i_;
        continue;
      }
      ++i_;
      if (i_ >= s_.size()) {
        fail("unterminated escape");
        break;
      }
      const char e = s_[i_++];
      switch (e) {
        case '"':
        case '\\':
        case '/':
          out += e;
          break;
        case 'b':
          out += '\b';
          break;
        case 'f':
          out += '\f';
          break;
        case 'n':
          out += '\n';
          break;
        case 'r':
          out += '\r';
          break;
        case 't':
          out += '\t';
          break;
        case 'u': {
          long cp = hex4();
          if (cp < 0) {
            fail("malformed \\u escape");
            break;
          }
          if (cp >= 0xD800 && cp <= 0xDBFF) {  // a high surrogate needs its low half
            const long lo = literal("\\u") ? hex4() : -1;
            if (lo < 0xDC00 || lo > 0xDFFF) {
              fail("unpaired surrogate in a \\u escape");
              break;
            }
            cp = 0x10000 + ((cp - 0xD800) << 10) + (lo - 0xDC00);
          } else if (cp >= 0xDC00 && cp <= 0xDFFF) {
            fail("unpaired surrogate in a \\u escape");
            break;
          }
          append_utf8(out, static_cast<std::uint32_t>(cp));
          break;
        }
        default:
          fail("unknown escape");
      }
    }
    return out;
  }

  JsonValue number() {
    // The JSON grammar first (from_chars alone accepts "01", "1.", ".5" and "inf"), then the
    // conversion of exactly that text.
    const std::size_t start = i_;
    if (s_[i_] == '-') ++i_;
    const auto digits = [this] {
      const std::size_t from = i_;
      while (i_ < s_.size() && s_[i_] >= '0' && s_[i_] <= '9') ++i_;
      return i_ - from;
    };
    if (i_ < s_.size() && s_[i_] == '0') {
      ++i_;
    } else if (digits() == 0) {
      fail("malformed number");
      return {};
    }
    if (i_ < s_.size() && s_[i_] == '.') {
      ++i_;
      if (digits() == 0) {
        fail("malformed number");
        return {};
      }
    }
    if (i_ < s_.size() && (s_[i_] == 'e' || s_[i_] == 'E')) {
      ++i_;
      if (i_ < s_.size() && (s_[i_] == '+' || s_[i_] == '-')) ++i_;
      if (digits() == 0) {
        fail("malformed number");
        return {};
      }
    }
    double v = 0.0;
    const auto r = std::from_chars(s_.data() + start, s_.data() + i_, v);
    if (r.ec != std::errc() || r.ptr != s_.data() + i_ || !std::isfinite(v)) {
      i_ = start;
      fail("number out of range");
      return {};
    }
    return JsonValue::number(v);
  }

  std::string_view s_;
  const JsonLimits& limits_;
  std::size_t i_ = 0;
  std::size_t items_ = 0;
  std::string error_;
  std::size_t error_at_ = 0;
};

}  // namespace

void write_json_value(JsonWriter& w, const JsonValue& v) {
  switch (v.type()) {
    case JsonValue::Type::kNull:
      w.null();
      return;
    case JsonValue::Type::kBool:
      w.value(v.as_bool());
      return;
    case JsonValue::Type::kNumber:
      w.value(v.as_number());
      return;
    case JsonValue::Type::kString:
      w.value(std::string_view(v.as_string()));
      return;
    case JsonValue::Type::kArray:
      w.begin_array();
      for (const JsonValue& item : v.items()) write_json_value(w, item);
      w.end_array();
      return;
    case JsonValue::Type::kObject:
      w.begin_object();
      for (const JsonValue::Member& m : v.members()) {
        w.key(m.first);
        write_json_value(w, m.second);
      }
      w.end_object();
      return;
  }
}

std::variant<JsonValue, std::string> parse_json(std::string_view text, const JsonLimits& limits) {
  return Parser(text, limits).run();
}

}  // namespace flexctl::app
