#include "builder.hpp"

#include <charconv>
#include <cstddef>
#include <string>
#include <string_view>
#include <utility>
#include <variant>
#include <vector>

#include "assign.hpp"
#include "errors.hpp"
#include "scalars.hpp"
#include "suggestions.hpp"

namespace flexctl::config::detail {
namespace {

std::string trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return std::string(s);
}

}  // namespace

void Builder::apply_document(const YamlNode& root, const Source& source, Layer layer) {
  if (root.kind == YamlNode::Kind::kNull) return;
  if (root.kind != YamlNode::Kind::kMap) {
    fail_at(source, root.line,
            "the top level must be a mapping of keys (" + list_of(children_of("")) + "), not " +
                std::string(describe(root.kind)));
  }
  Context ctx{source, layer, {}};
  for (std::size_t i = 0; i < root.map_size(); ++i) {
    if (root.key(i).text == "preset") continue;
    apply(root.key(i).text, root.key(i).line, root.value(i), ctx);
  }
}

void Builder::apply_override(std::string_view assignment) {
  const Source source{"--set " + shorten(assignment), false};
  const std::size_t eq = assignment.find('=');
  if (eq == std::string_view::npos) {
    fail_at(source, 0, "expected key.path=value, e.g. loop.period_ms=10");
  }
  const std::string key = trim(assignment.substr(0, eq));
  if (key.empty()) {
    fail_at(source, 0, "the key before '=' is empty");
  }
  if (key == "preset") {
    fail_at(source, 0,
            "preset selects the base layer and cannot be changed by --set; use --preset");
  }
  const YamlNode value = parse_document(assignment.substr(eq + 1), source);
  Context ctx{source, Layer::kOverride, {}};
  apply(key, 0, value, ctx);
}

void Builder::claim(const std::string& path, int line, Context& ctx) {
  for (const auto& [other, other_line] : ctx.seen) {
    const bool overlap =
        other == path ||
        (other.size() < path.size() && path.starts_with(other) && path[other.size()] == '.') ||
        (path.size() < other.size() && other.starts_with(path) && other[path.size()] == '.');
    if (overlap) {
      fail_at(ctx.source, line,
              path + " is set twice" +
                  (other == path ? std::string() : " (as part of " + other + " and " + path + ")") +
                  "; first at line " + std::to_string(other_line));
    }
  }
  if (ctx.source.has_lines) ctx.seen.emplace_back(path, line);
}

void Builder::claim_one_of(const SecondsAlternative& alt, const std::string& path, int line,
                           Context& ctx) {
  const std::string_view other = alt.samples == path ? alt.seconds : alt.samples;
  for (const auto& [seen, seen_line] : ctx.seen) {
    if (seen == other) {
      fail_at(ctx.source, line,
              "set one of " + std::string(alt.samples) + " [samples] and " +
                  std::string(alt.seconds) + " [s], not both (" + std::string(other) +
                  " is set at line " + std::to_string(seen_line) + ")");
    }
  }
  // The samples key of a later layer replaces a seconds value of an earlier one; a seconds
  // value replaces the samples once every layer is applied (resolve_seconds).
  if (alt.samples == path) {
    const auto& seconds = std::get<RealRef<Config>>(find_field(alt.seconds)->ref);
    seconds.ref(config) = 0.0;
  }
}

void Builder::record(const std::string& path, int line, const Context& ctx) {
  origins_.record(path, Origin{ctx.layer, ctx.source.at(line)});
}

void Builder::apply(const std::string& path, int key_line, const YamlNode& node, Context& ctx) {
  if (const ConfigField* field = find_field(path)) {
    claim(path, key_line, ctx);
    if (const SecondsAlternative* alt = seconds_alternative_of(path)) {
      claim_one_of(*alt, path, key_line, ctx);
    }
    if (const auto* list = std::get_if<SiteListRef<Config>>(&field->ref)) {
      replace_sites(*field, *list, path, node, ctx);
    } else {
      assign(config, *field, path, node, ctx.source);
      record(path, node.line, ctx);
    }
    return;
  }
  if (is_section(path)) {
    if (node.kind == YamlNode::Kind::kNull) return;  // a section with every key commented out
    if (node.kind != YamlNode::Kind::kMap) {
      fail_at(ctx.source, node.line,
              path + " must be a mapping of its keys (" + list_of(children_of(path)) + "), not " +
                  std::string(describe(node.kind)));
    }
    for (std::size_t i = 0; i < node.map_size(); ++i) {
      apply(join_path(path, node.key(i).text), node.key(i).line, node.value(i), ctx);
    }
    return;
  }
  for (const ConfigField& field : config_fields()) {
    const auto* list = std::get_if<SiteListRef<Config>>(&field.ref);
    if (list != nullptr && path.size() > field.path.size() && path.starts_with(field.path) &&
        path[field.path.size()] == '.') {
      apply_element(field, *list, path, key_line, node, ctx);
      return;
    }
  }
  fail_at(ctx.source, key_line, unknown_key_message(path));
}

void Builder::apply_element(const ConfigField& field, const SiteListRef<Config>& list,
                            const std::string& path, int key_line, const YamlNode& node,
                            Context& ctx) {
  std::string_view rest = std::string_view(path).substr(field.path.size() + 1);
  const std::string_view index_text = rest.substr(0, rest.find('.'));
  std::vector<hal::PztSite>& sites = list.ref(config);
  std::size_t index = 0;
  if (!all_digits(index_text) || index_text.size() > 6) {
    fail_at(ctx.source, key_line,
            "unknown key " + shorten(path) + ": elements of " + std::string(field.path) +
                " are addressed by index, e.g. " + std::string(field.path) + ".0.start_m");
  }
  std::from_chars(index_text.data(), index_text.data() + index_text.size(), index);
  if (index >= sites.size()) {
    fail_at(ctx.source, key_line,
            std::string(field.path) + "." + std::string(index_text) + ": there is no such site (" +
                std::string(field.path) + " has " + std::to_string(sites.size()) +
                " sites); to add sites, set the whole list");
  }
  const std::string element = std::string(field.path) + "." + std::string(index_text);
  rest.remove_prefix(index_text.size());
  if (rest.empty()) {
    if (node.kind != YamlNode::Kind::kMap) {
      fail_at(ctx.source, node.line,
              element + " must be a mapping of " + site_key_list() + ", not " +
                  std::string(describe(node.kind)));
    }
    for (std::size_t i = 0; i < node.map_size(); ++i) {
      apply_site_key(sites[index], element, node.key(i), node.value(i), ctx);
    }
    return;
  }
  YamlNode key;
  key.kind = YamlNode::Kind::kScalar;
  key.text = std::string(rest.substr(1));
  key.line = key_line;
  apply_site_key(sites[index], element, key, node, ctx);
}

void Builder::apply_site_key(hal::PztSite& site, const std::string& element, const YamlNode& key,
                             const YamlNode& value, Context& ctx) {
  const std::string path = element + "." + key.text;
  const SiteField* sub = find_site_field(key.text);
  if (sub == nullptr) fail_at(ctx.source, key.line, unknown_site_key_message(element, key.text));
  claim(path, key.line, ctx);
  assign(site, *sub, path, value, ctx.source);
  record(path, value.line, ctx);
}

void Builder::replace_sites(const ConfigField& field, const SiteListRef<Config>& list,
                            const std::string& path, const YamlNode& node, Context& ctx) {
  if (node.kind != YamlNode::Kind::kSequence) {
    fail_at(ctx.source, node.line,
            path + " (" + shown(node) + ") must be " + expected(field) +
                (node.kind == YamlNode::Kind::kNull ? "; write [] for no sites" : ""));
  }
  if (node.items.size() > list.max_items) {
    fail_at(ctx.source, node.line,
            path + " has " + std::to_string(node.items.size()) + " sites; at most " +
                std::to_string(list.max_items) + " are accepted");
  }
  std::vector<hal::PztSite> sites(node.items.size());
  std::vector<std::pair<std::string, int>> lines;
  for (std::size_t i = 0; i < node.items.size(); ++i) {
    const YamlNode& item = node.items[i];
    const std::string element = path + "." + std::to_string(i);
    lines.emplace_back(element, item.line);
    if (item.kind != YamlNode::Kind::kMap) {
      fail_at(ctx.source, item.line,
              element + " must be a mapping of " + site_key_list() + ", not " +
                  std::string(describe(item.kind)));
    }
    for (std::size_t k = 0; k < item.map_size(); ++k) {
      const SiteField* sub = find_site_field(item.key(k).text);
      if (sub == nullptr) {
        fail_at(ctx.source, item.key(k).line, unknown_site_key_message(element, item.key(k).text));
      }
      const std::string sub_path = element + "." + item.key(k).text;
      assign(sites[i], *sub, sub_path, item.value(k), ctx.source);
      lines.emplace_back(sub_path, item.value(k).line);
    }
    // Every key of a new element is required: silently filling in a struct default for a
    // forgotten key would put a film where nobody wrote one.
    for (const SiteField& sub : site_fields()) {
      bool present = false;
      for (std::size_t k = 0; k < item.map_size(); ++k) present |= item.key(k).text == sub.path;
      if (!present) {
        fail_at(ctx.source, item.line,
                element + "." + std::string(sub.path) + " is missing: expected " + expected(sub) +
                    " (each site needs " + site_key_list() + ")");
      }
    }
  }
  list.ref(config) = std::move(sites);
  origins_.forget_below(path);
  record(path, node.line, ctx);
  for (const auto& [sub_path, line] : lines) record(sub_path, line, ctx);
}

}  // namespace flexctl::config::detail
