#pragma once

/// @file
/// Private: how the config layer reports an error at a place in a text. Every such message ends
/// in its location, `... (rig.yaml:41)`, and the YAML layer's own errors arrive in that shape.

#include <string>
#include <string_view>

#include "yaml_tree.hpp"

namespace flexctl::config::detail {

/// @throws ConfigError `message (source:line)`, or `message (source)` for a source without lines.
[[noreturn]] void fail_at(const Source& source, int line, const std::string& message);

/// parse_yaml, for the config layer. @throws ConfigError with the text of the YamlError.
[[nodiscard]] YamlNode parse_document(std::string_view text, const Source& source,
                                      std::size_t max_bytes = kMaxTextBytes);

}  // namespace flexctl::config::detail
