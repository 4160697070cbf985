#pragma once

/// @file
/// Private: finding a built-in preset by name, and reading the `preset:` key that chooses the
/// base layer of a file.

#include <string>
#include <string_view>

#include "presets.hpp"
#include "yaml_tree.hpp"

namespace flexctl::config::detail {

/// The built-in preset called `name`, or nullptr.
[[nodiscard]] const BuiltinPreset* find_preset(std::string_view name);

/// "unknown preset X, did you mean Y? (built-in presets: ...)", without a location.
[[nodiscard]] std::string unknown_preset_message(std::string_view name);

/// The `preset:` of a parsed document, validated like any key; empty if it names none.
/// @throws ConfigError if the value is not a scalar or not a built-in preset's name.
[[nodiscard]] std::string preset_named_in(const YamlNode& root, const Source& source);

}  // namespace flexctl::config::detail
