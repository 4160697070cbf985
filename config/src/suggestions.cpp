#include "suggestions.hpp"

#include <algorithm>
#include <cstddef>
#include <vector>

#include "yaml_tree.hpp"

namespace flexctl::config::detail {

std::string unknown_key_message(const std::string& path) {
  const std::string shown_path = shorten(path);
  const std::size_t dot = path.rfind('.');
  const std::string parent = dot == std::string::npos ? "" : path.substr(0, dot);
  const std::string name = dot == std::string::npos ? path : path.substr(dot + 1);
  std::string suggestion;
  if (is_section(parent)) {
    const std::string best = closest(name, children_of(parent));
    if (!best.empty()) suggestion = join_path(parent, best);
  }
  std::vector<std::string> all;
  for (const ConfigField& f : config_fields()) {
    const std::string_view p = f.path;
    for (std::size_t d = p.find('.'); d != std::string_view::npos; d = p.find('.', d + 1)) {
      const std::string section(p.substr(0, d));
      if (std::find(all.begin(), all.end(), section) == all.end()) all.push_back(section);
    }
    all.emplace_back(p);
  }
  if (suggestion.empty()) {
    std::vector<std::string> same_name;
    for (const std::string& p : all) {
      const std::size_t d = p.rfind('.');
      if ((d == std::string::npos ? p : p.substr(d + 1)) == name) same_name.push_back(p);
    }
    if (same_name.size() == 1) suggestion = same_name.front();
  }
  if (suggestion.empty()) suggestion = closest(path, all);
  if (!suggestion.empty()) {
    return "unknown key " + shown_path + ", did you mean " + suggestion + "?";
  }
  std::string section = parent;
  while (!is_section(section)) {
    const std::size_t d = section.rfind('.');
    section = d == std::string::npos ? "" : section.substr(0, d);
  }
  return "unknown key " + shown_path + "; keys " +
         (section.empty() ? std::string("at the top level") : "under " + section) + ": " +
         list_of(children_of(section));
}

std::string unknown_site_key_message(const std::string& element, std::string_view name) {
  std::vector<std::string> names;
  for (const SiteField& s : site_fields()) names.emplace_back(s.path);
  const std::string best = closest(name, names);
  return "unknown key " + element + "." + shorten(name) +
         (best.empty() ? "; a site has " + site_key_list()
                       : ", did you mean " + element + "." + best + "?");
}

std::string choice_suggestion(std::string_view text, Choices choices) {
  const std::vector<std::string> names(choices.begin(), choices.end());
  const std::string best = closest(text, names);
  return best.empty() ? "" : "; did you mean " + best + "?";
}

}  // namespace flexctl::config::detail
