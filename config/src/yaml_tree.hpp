#pragma once

/// @file
/// Private: a hardened YAML front end. Text is screened (size, encoding, nesting depth) before
/// yaml-cpp sees it, parsed through yaml-cpp's event interface (no anchors, aliases or tags) and
/// returned as a small tree whose every node carries its 1-based line.

#include <cstddef>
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

/// Parses one YAML document; an empty document gives a kNull root.
/// @throws ConfigError on oversized, binary or malformed text, nesting deeper than kMaxDepth,
/// anchors, aliases, tags, duplicate keys, non-scalar keys or more than one document.
[[nodiscard]] YamlNode parse_yaml(std::string_view text, const Source& source);

/// Reads a whole configuration file. @throws ConfigError if it is missing, not a regular file,
/// unreadable or larger than kMaxTextBytes.
[[nodiscard]] std::string read_config_file(const std::string& path);

}  // namespace flexctl::config::detail
