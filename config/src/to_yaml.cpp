#include <cstdio>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "fields.hpp"
#include "flexctl/config/config.hpp"
#include "fnv1a64.hpp"

namespace flexctl::config {

std::string to_yaml(const Config& config) {
  Config c = config;
  std::string out =
      "# flexctl configuration: every key with its effective value (`flexctl config show`).\n"
      "# Values start from the built-in preset named below; a rig file needs only the keys it\n"
      "# changes. Comments give the meaning, the unit in brackets and the accepted values.\n";
  const auto comment = [](const auto& field) {
    std::string text(field.doc);
    if (!field.unit.empty()) text += " [" + std::string(field.unit) + "]";
    const std::string range = detail::range_text(field);
    if (!range.empty()) text += "; " + range;
    return "  # " + text + "\n";
  };
  std::vector<std::string_view> open;  // sections currently open, outermost first
  for (const detail::ConfigField& field : detail::config_fields()) {
    // One key of a samples / seconds pair: the one in use, so the output loads back.
    if (const detail::SecondsAlternative* alt = detail::seconds_alternative_of(field.path)) {
      const auto& seconds =
          std::get<detail::RealRef<Config>>(detail::find_field(alt->seconds)->ref);
      if ((seconds.ref(c) > 0.0) != (field.path == alt->seconds)) continue;
    }
    std::vector<std::string_view> parts;
    std::string_view p = field.path;
    for (std::size_t dot = p.find('.'); dot != std::string_view::npos; dot = p.find('.')) {
      parts.push_back(p.substr(0, dot));
      p.remove_prefix(dot + 1);
    }
    std::size_t common = 0;
    while (common < open.size() && common < parts.size() && open[common] == parts[common]) {
      ++common;
    }
    open.resize(common);
    for (std::size_t k = common; k < parts.size(); ++k) {
      out += std::string(2 * k, ' ') + std::string(parts[k]) + ":\n";
      open.push_back(parts[k]);
    }
    const std::string indent(2 * parts.size(), ' ');
    if (const auto* list = std::get_if<detail::SiteListRef<Config>>(&field.ref)) {
      std::vector<hal::PztSite>& sites = list->ref(c);
      out += indent + std::string(p) + ":" + (sites.empty() ? " []" : "") + comment(field);
      for (hal::PztSite& site : sites) {
        bool first = true;
        for (const detail::SiteField& sub : detail::site_fields()) {
          out += indent + (first ? "  - " : "    ") + std::string(sub.path) + ": " +
                 detail::format_value(site, sub) + comment(sub);
          first = false;
        }
      }
      continue;
    }
    out += indent + std::string(p) + ": " + detail::format_value(c, field) + comment(field);
  }
  return out;
}

std::string fingerprint(const Config& config) {
  detail::Fnv1a64 h;
  h.text(to_yaml(config));
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(h.value()));
  return "fnv1a64:" + std::string(hex);
}

}  // namespace flexctl::config
