#include <cerrno>
#include <cstddef>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>

#include "builder.hpp"
#include "errors.hpp"
#include "flexctl/config/config.hpp"
#include "origins.hpp"
#include "preset_lookup.hpp"
#include "validate.hpp"
#include "yaml_tree.hpp"

namespace flexctl::config {
namespace {

using detail::Layer;
using detail::Source;
using detail::YamlNode;

constexpr std::string_view kDefaultPreset = "lab-rig";
/// Names a configuration text given without a file name in messages.
constexpr std::string_view kUnnamedText = "config text";

/// Reads a whole configuration file: missing, not a regular file, unreadable or larger than
/// kMaxTextBytes is an error.
std::string read_config_file(const std::string& path) {
  if (path.empty()) throw ConfigError("config file name is empty");
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (ec || !std::filesystem::exists(status)) {
    throw ConfigError("cannot read config file " + path + ": " +
                      (ec ? ec.message() : std::string("no such file")));
  }
  if (std::filesystem::is_directory(status)) {
    throw ConfigError("config file " + path + " is a directory, not a YAML file");
  }
  if (!std::filesystem::is_regular_file(status)) {
    throw ConfigError("config file " + path + " is not a regular file");
  }
  const auto size = std::filesystem::file_size(path, ec);
  if (!ec && size > detail::kMaxTextBytes) {
    throw ConfigError("config file " + path + " is " + std::to_string(size) + " bytes; at most " +
                      std::to_string(detail::kMaxTextBytes) + " bytes are accepted");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    throw ConfigError("cannot open config file " + path + ": " + std::strerror(errno));
  }
  // Read one byte past the limit so a file that grew after the size check is still refused.
  std::string text(detail::kMaxTextBytes + 1, '\0');
  in.read(text.data(), static_cast<std::streamsize>(text.size()));
  if (in.bad()) {
    throw ConfigError("cannot read config file " + path + ": " + std::strerror(errno));
  }
  text.resize(static_cast<std::size_t>(in.gcount()));
  if (text.size() > detail::kMaxTextBytes) {
    throw ConfigError("config file " + path + " is larger than " +
                      std::to_string(detail::kMaxTextBytes) + " bytes");
  }
  return text;
}

/// The layers of `request` on top of each other; `file_text` is the configuration file's text
/// (named `request.config_file`), absent when there is no file.
Config load_layers(const LoadRequest& request, std::optional<std::string_view> file_text) {
  std::optional<YamlNode> file_root;
  const Source file_source{
      request.config_file.empty() ? std::string(kUnnamedText) : request.config_file, true};
  std::string file_preset;
  if (file_text) {
    file_root = detail::parse_document(*file_text, file_source);
    file_preset = detail::preset_named_in(*file_root, file_source);
  }
  std::string preset_name(kDefaultPreset);
  if (!request.preset.empty()) {
    if (detail::find_preset(request.preset) == nullptr) {
      throw ConfigError(detail::unknown_preset_message(request.preset) + " (--preset)");
    }
    preset_name = request.preset;
  } else if (!file_preset.empty()) {
    preset_name = file_preset;
  }
  const detail::BuiltinPreset* preset = detail::find_preset(preset_name);
  if (preset == nullptr) throw ConfigError(detail::unknown_preset_message(preset_name));

  detail::Builder builder;
  const Source preset_source{"built-in preset " + std::string(preset->file), true};
  const YamlNode preset_root = detail::parse_document(preset->text, preset_source);
  const std::string self = detail::preset_named_in(preset_root, preset_source);
  if (!self.empty() && self != preset->name) {
    throw ConfigError("built-in preset " + std::string(preset->file) + " names preset " + self +
                      " instead of itself");
  }
  builder.apply_document(preset_root, preset_source, Layer::kPreset);
  if (file_root) builder.apply_document(*file_root, file_source, Layer::kFile);
  for (const std::string& assignment : request.overrides) builder.apply_override(assignment);
  builder.config.preset = preset_name;

  detail::resolve_seconds(builder.config, builder.origins());
  detail::validate(builder.config, builder.origins());
  return builder.config;
}

}  // namespace

Config load(const LoadRequest& request) {
  if (request.config_file.empty()) return load_layers(request, std::nullopt);
  const std::string text = read_config_file(request.config_file);
  return load_layers(request, text);
}

Config load_text(const LoadRequest& request, std::string_view config_text) {
  return load_layers(request, config_text);
}

}  // namespace flexctl::config
