#pragma once

/// @file
/// Private: the built-in presets. The definitions are generated at build time from
/// `config/presets/*.yaml` (one raw string per file), so the shipped files and the text compiled
/// into the binary are the same bytes.

#include <span>
#include <string_view>

namespace flexctl::config::detail {

struct BuiltinPreset {
  std::string_view name;  ///< preset name: the file name without `.yaml`
  std::string_view file;  ///< file name under config/presets/, for messages
  std::string_view text;  ///< the file's bytes
};

/// All built-in presets, sorted by name.
[[nodiscard]] std::span<const BuiltinPreset> builtin_presets() noexcept;
/// Their names, in the same order.
[[nodiscard]] std::span<const std::string_view> builtin_preset_names() noexcept;

}  // namespace flexctl::config::detail
