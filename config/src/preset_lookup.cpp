#include "preset_lookup.hpp"

#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

#include "errors.hpp"
#include "fields.hpp"
#include "flexctl/config/config.hpp"

namespace flexctl::config {

std::vector<std::string> preset_names() {
  std::vector<std::string> names;
  for (const detail::BuiltinPreset& p : detail::builtin_presets()) names.emplace_back(p.name);
  return names;
}

namespace detail {

const BuiltinPreset* find_preset(std::string_view name) {
  for (const BuiltinPreset& p : builtin_presets()) {
    if (p.name == name) return &p;
  }
  return nullptr;
}

std::string unknown_preset_message(std::string_view name) {
  const std::vector<std::string> names = preset_names();
  const std::string best = closest(name, names);
  return "unknown preset " + shorten(name) + (best.empty() ? "" : ", did you mean " + best + "?") +
         " (built-in presets: " + list_of(names) + ")";
}

std::string preset_named_in(const YamlNode& root, const Source& source) {
  if (root.kind != YamlNode::Kind::kMap) return "";
  for (std::size_t i = 0; i < root.map_size(); ++i) {
    if (root.key(i).text != "preset") continue;
    const YamlNode& v = root.value(i);
    if (v.kind != YamlNode::Kind::kScalar) {
      fail_at(source, v.line,
              "preset (" + shown(v) + ") must be one of " + list_of(preset_names()));
    }
    if (find_preset(v.text) == nullptr) {
      fail_at(source, v.line, "preset: " + unknown_preset_message(v.text));
    }
    return v.text;
  }
  return "";
}

}  // namespace detail
}  // namespace flexctl::config
