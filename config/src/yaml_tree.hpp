#pragma once

/// @file
/// Private: a hardened YAML front end. Text is screened (size, encoding, nesting depth) before
/// yaml-cpp sees it, parsed through yaml-cpp's event interface (no anchors, aliases or tags) and
/// returned as a small tree whose every node carries its 1-based line.

#include <cstddef>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace flexctl::config::detail {

/// Largest configuration text accepted [bytes]. A complete `to_yaml` dump is about 15 KiB.
inline constexpr std::size_t kMaxTextBytes = std::size_t{1} << 20;
/// Deepest nesting accepted. The configuration needs 5 levels; yaml-cpp recurses once per level.
inline constexpr int kMaxDepth = 64;

/// Names a text in messages: `rig.yaml` gives `rig.yaml:41`; a `--set` value has no lines.
struct Source {
  std::string name;
  bool has_lines = true;

  /// "name:line", or just the name for sources without lines.
  [[nodiscard]] std::string at(int line) const;
};

/// Text the YAML layer refuses. `what()` is the message followed by its location, as in
/// `duplicate key plant.modes (first at line 3) (rig.yaml:7)`; the config layer passes that text
/// on unchanged.
class YamlError : public std::runtime_error {
 public:
  YamlError(const std::string& message, const Source& source, int line);

  /// Name of the text: the file path, `built-in preset lab-rig.yaml` or `--set key=value`.
  [[nodiscard]] const std::string& source_name() const noexcept { return source_name_; }
  /// 1-based line of the error; 0 when the source has no lines (`--set`) or none applies.
  [[nodiscard]] int line() const noexcept { return line_; }

 private:
  std::string source_name_;
  int line_;
};

/// One YAML node. Maps keep their entries in order as alternating key, value in `items`.
struct YamlNode {
  enum class Kind { kNull, kScalar, kSequence, kMap };
  Kind kind = Kind::kNull;
  std::string text;   ///< scalar text (kScalar only)
  bool plain = true;  ///< scalar was written without quotes
  int line = 0;       ///< 1-based line of the node in its source
  std::vector<YamlNode> items;

  [[nodiscard]] std::size_t map_size() const noexcept { return items.size() / 2; }
  [[nodiscard]] const YamlNode& key(std::size_t i) const { return items[2 * i]; }
  [[nodiscard]] const YamlNode& value(std::size_t i) const { return items[2 * i + 1]; }
};

/// `s` cut to at most 60 characters (on a UTF-8 boundary, "..." appended), for messages that
/// quote user text back.
[[nodiscard]] std::string shorten(std::string_view s);

/// `s` as a YAML double-quoted scalar, with quotes, backslashes and control characters escaped
/// so that parse_yaml reads back exactly `s`.
[[nodiscard]] std::string quote(std::string_view s);

/// Human name of a node kind for messages ("a mapping", "a sequence", ...).
[[nodiscard]] std::string_view describe(YamlNode::Kind kind) noexcept;

/// The value as the user wrote it, for messages: a scalar shortened, with its quotes if it had
/// any; a container or an empty value described.
[[nodiscard]] std::string shown(const YamlNode& node);

/// Parses one YAML document; an empty document gives a kNull root.
/// @throws YamlError on text longer than `max_bytes`, binary or malformed text, nesting deeper
/// than kMaxDepth, anchors, aliases, tags, duplicate keys, non-scalar keys or more than one
/// document.
[[nodiscard]] YamlNode parse_yaml(std::string_view text, const Source& source,
                                  std::size_t max_bytes = kMaxTextBytes);

}  // namespace flexctl::config::detail
