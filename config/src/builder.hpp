#pragma once

/// @file
/// Private: builds a Config from layers applied in order (struct defaults, a preset, a file,
/// `--set` overrides). Each key is parsed and range-checked as it is set, and where its value
/// came from is recorded for the cross-key rules.

#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "fields.hpp"
#include "flexctl/config/config.hpp"
#include "origins.hpp"
#include "yaml_tree.hpp"

namespace flexctl::config::detail {

/// Starts from the struct defaults; each apply_* call layers one source on top.
class Builder {
 public:
  Config config;  ///< the configuration so far

  /// Applies one parsed document (a preset or a file). The top-level `preset` key has already
  /// chosen the base layer, so it is skipped here. @throws ConfigError
  void apply_document(const YamlNode& root, const Source& source, Layer layer);

  /// Applies one `--set key.path=value`. @throws ConfigError
  void apply_override(std::string_view assignment);

  /// Where each value came from.
  [[nodiscard]] const Origins& origins() const noexcept { return origins_; }

 private:
  /// One source being applied.
  struct Context {
    const Source& source;
    Layer layer;
    std::vector<std::pair<std::string, int>> seen;  ///< paths this source set, with lines
  };

  /// One source may set a value once: a path may not repeat, nor overlap a list set as a whole.
  void claim(const std::string& path, int line, Context& ctx);
  /// `path` is one key of `alt`: refuses the other key in the same source, and lets the samples
  /// key replace a seconds value of an earlier layer.
  void claim_one_of(const SecondsAlternative& alt, const std::string& path, int line, Context& ctx);
  void record(const std::string& path, int line, const Context& ctx);
  /// `key_line` is the line of the key naming `path` (0 for --set).
  void apply(const std::string& path, int key_line, const YamlNode& node, Context& ctx);
  /// `plant.pzt.sites.<i>` or `plant.pzt.sites.<i>.<key>`: edits one existing element.
  void apply_element(const ConfigField& field, const SiteListRef<Config>& list,
                     const std::string& path, int key_line, const YamlNode& node, Context& ctx);
  void apply_site_key(hal::PztSite& site, const std::string& element, const YamlNode& key,
                      const YamlNode& value, Context& ctx);
  /// A whole list of sites: every element needs every key.
  void replace_sites(const ConfigField& field, const SiteListRef<Config>& list,
                     const std::string& path, const YamlNode& node, Context& ctx);

  Origins origins_;
};

}  // namespace flexctl::config::detail
