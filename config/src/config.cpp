#include "flexctl/config/config.hpp"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <limits>
#include <map>
#include <numeric>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

#include "errors.hpp"
#include "fields.hpp"
#include "origins.hpp"
#include "preset_lookup.hpp"
#include "validate.hpp"
#include "yaml_tree.hpp"

namespace flexctl::config {
namespace {

using detail::ConfigField;
using detail::Field;
using detail::join_path;
using detail::Layer;
using detail::list_of;
using detail::Overload;
using detail::shorten;
using detail::shown;
using detail::SiteField;
using detail::Source;
using detail::YamlNode;

constexpr std::string_view kDefaultPreset = "lab-rig";

// ---- scalar syntax (YAML 1.2 core schema, decimal only) ------------------------------------

bool all_digits(std::string_view s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; });
}

/// `[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?`
bool is_decimal_number(std::string_view s) {
  if (!s.empty() && (s[0] == '+' || s[0] == '-')) s.remove_prefix(1);
  const std::size_t e = s.find_first_of("eE");
  std::string_view mantissa = s.substr(0, e);
  if (e != std::string_view::npos) {
    std::string_view exponent = s.substr(e + 1);
    if (!exponent.empty() && (exponent[0] == '+' || exponent[0] == '-')) exponent.remove_prefix(1);
    if (!all_digits(exponent)) return false;
  }
  const std::size_t dot = mantissa.find('.');
  if (dot == std::string_view::npos) return all_digits(mantissa);
  const std::string_view whole = mantissa.substr(0, dot);
  const std::string_view frac = mantissa.substr(dot + 1);
  if (whole.empty()) return all_digits(frac);
  return all_digits(whole) && (frac.empty() || all_digits(frac));
}

bool is_non_finite_spelling(std::string_view s) {
  std::string l(s);
  for (char& c : l) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (!l.empty() && (l[0] == '+' || l[0] == '-')) l.erase(0, 1);
  return l == ".inf" || l == ".nan" || l == "inf" || l == "nan" || l == "infinity";
}

enum class NumberStatus : std::uint8_t { kOk, kNotNumber, kNonFinite, kUnrepresentable };

NumberStatus parse_real(std::string_view s, double& out) {
  if (is_non_finite_spelling(s)) return NumberStatus::kNonFinite;
  if (!is_decimal_number(s)) return NumberStatus::kNotNumber;
  if (s[0] == '+') s.remove_prefix(1);
  const auto r = std::from_chars(s.data(), s.data() + s.size(), out);
  if (r.ec == std::errc::result_out_of_range) return NumberStatus::kUnrepresentable;
  if (r.ec != std::errc() || r.ptr != s.data() + s.size()) return NumberStatus::kNotNumber;
  return std::isfinite(out) ? NumberStatus::kOk : NumberStatus::kNonFinite;
}

template <class T>
NumberStatus parse_integer(std::string_view s, T& out) {
  std::string_view digits = s;
  if (!digits.empty() && (digits[0] == '+' || digits[0] == '-')) digits.remove_prefix(1);
  if (!all_digits(digits)) return NumberStatus::kNotNumber;
  if (s[0] == '+') s.remove_prefix(1);
  const auto r = std::from_chars(s.data(), s.data() + s.size(), out);
  if (r.ec == std::errc::result_out_of_range) return NumberStatus::kUnrepresentable;
  if (r.ec != std::errc() || r.ptr != s.data() + s.size()) return NumberStatus::kNotNumber;
  return NumberStatus::kOk;
}

bool in_range(double v, const detail::RealRange& g) {
  if (g.sign_only) return v == 1.0 || v == -1.0;
  const bool lo = g.min_open ? v > g.min : v >= g.min;
  const bool hi = g.max_open ? v < g.max : v <= g.max;
  return lo && hi;
}

// ---- the builder: defaults, then layers applied in order -----------------------------------

class Builder {
 public:
  Config config;

  /// Applies one parsed document (a preset or a file). The top-level `preset` key has already
  /// chosen the base layer, so it is skipped here.
  void apply_document(const YamlNode& root, const Source& source, Layer layer) {
    if (root.kind == YamlNode::Kind::kNull) return;
    if (root.kind != YamlNode::Kind::kMap) {
      throw ConfigError(
          "the top level must be a mapping of keys (" + list_of(detail::children_of("")) +
          "), not " + std::string(detail::describe(root.kind)) + " (" + source.at(root.line) + ")");
    }
    Context ctx{source, layer, {}};
    for (std::size_t i = 0; i < root.map_size(); ++i) {
      if (root.key(i).text == "preset") continue;
      apply(root.key(i).text, root.key(i).line, root.value(i), ctx);
    }
  }

  /// Applies one `--set key.path=value`.
  void apply_override(std::string_view assignment) {
    const Source source{"--set " + shorten(assignment), false};
    const std::size_t eq = assignment.find('=');
    if (eq == std::string_view::npos) {
      throw ConfigError("expected key.path=value, e.g. loop.period_ms=10 (" + source.name + ")");
    }
    const std::string key = trim(assignment.substr(0, eq));
    if (key.empty()) {
      throw ConfigError("the key before '=' is empty (" + source.name + ")");
    }
    if (key == "preset") {
      throw ConfigError(
          "preset selects the base layer and cannot be changed by --set; use "
          "--preset (" +
          source.name + ")");
    }
    const YamlNode value = detail::parse_document(assignment.substr(eq + 1), source);
    Context ctx{source, Layer::kOverride, {}};
    apply(key, 0, value, ctx);
  }

  /// Where each value came from.
  [[nodiscard]] const detail::Origins& origins() const noexcept { return origins_; }

 private:
  struct Context {
    const Source& source;
    Layer layer;
    std::vector<std::pair<std::string, int>> seen;  ///< paths this source set, with lines
  };

  static std::string trim(std::string_view s) {
    while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
    while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
    return std::string(s);
  }

  [[noreturn]] static void fail(const std::string& message, const Source& source, int line) {
    throw ConfigError(message + " (" + source.at(line) + ")");
  }

  /// One source may set a value once: a path may not repeat, nor overlap a list set as a whole.
  void claim(const std::string& path, int line, Context& ctx) {
    for (const auto& [other, other_line] : ctx.seen) {
      const bool overlap =
          other == path ||
          (other.size() < path.size() && path.starts_with(other) && path[other.size()] == '.') ||
          (path.size() < other.size() && other.starts_with(path) && other[path.size()] == '.');
      if (overlap) {
        fail(path + " is set twice" +
                 (other == path ? std::string() : " (as part of " + other + " and " + path + ")") +
                 "; first at line " + std::to_string(other_line),
             ctx.source, line);
      }
    }
    if (ctx.source.has_lines) ctx.seen.emplace_back(path, line);
  }

  void record(const std::string& path, int line, const Context& ctx) {
    origins_.record(path, detail::Origin{ctx.layer, ctx.source.at(line)});
  }

  /// `key_line` is the line of the key naming `path` (0 for --set).
  void apply(const std::string& path, int key_line, const YamlNode& node, Context& ctx) {
    if (const ConfigField* field = detail::find_field(path)) {
      claim(path, key_line, ctx);
      if (const auto* list = std::get_if<detail::SiteListRef<Config>>(&field->ref)) {
        replace_sites(*field, *list, path, node, ctx);
      } else {
        assign(config, *field, path, node, ctx.source);
        record(path, node.line, ctx);
      }
      return;
    }
    if (detail::is_section(path)) {
      if (node.kind == YamlNode::Kind::kNull) return;  // a section with every key commented out
      if (node.kind != YamlNode::Kind::kMap) {
        fail(path + " must be a mapping of its keys (" + list_of(detail::children_of(path)) +
                 "), not " + std::string(detail::describe(node.kind)),
             ctx.source, node.line);
      }
      for (std::size_t i = 0; i < node.map_size(); ++i) {
        apply(join_path(path, node.key(i).text), node.key(i).line, node.value(i), ctx);
      }
      return;
    }
    for (const ConfigField& field : detail::config_fields()) {
      const auto* list = std::get_if<detail::SiteListRef<Config>>(&field.ref);
      if (list != nullptr && path.size() > field.path.size() && path.starts_with(field.path) &&
          path[field.path.size()] == '.') {
        apply_element(field, *list, path, key_line, node, ctx);
        return;
      }
    }
    fail(unknown_key_message(path), ctx.source, key_line);
  }

  /// `plant.pzt.sites.<i>` or `plant.pzt.sites.<i>.<key>`: edits one existing element.
  void apply_element(const ConfigField& field, const detail::SiteListRef<Config>& list,
                     const std::string& path, int key_line, const YamlNode& node, Context& ctx) {
    std::string_view rest = std::string_view(path).substr(field.path.size() + 1);
    const std::string_view index_text = rest.substr(0, rest.find('.'));
    std::vector<hal::PztSite>& sites = list.ref(config);
    std::size_t index = 0;
    if (!all_digits(index_text) || index_text.size() > 6) {
      fail("unknown key " + shorten(path) + ": elements of " + std::string(field.path) +
               " are addressed by index, e.g. " + std::string(field.path) + ".0.start_m",
           ctx.source, key_line);
    }
    std::from_chars(index_text.data(), index_text.data() + index_text.size(), index);
    if (index >= sites.size()) {
      fail(std::string(field.path) + "." + std::string(index_text) + ": there is no such site (" +
               std::string(field.path) + " has " + std::to_string(sites.size()) +
               " sites); to add sites, set the whole list",
           ctx.source, key_line);
    }
    const std::string element = std::string(field.path) + "." + std::string(index_text);
    rest.remove_prefix(index_text.size());
    if (rest.empty()) {
      if (node.kind != YamlNode::Kind::kMap) {
        fail(element + " must be a mapping of " + site_keys() + ", not " +
                 std::string(detail::describe(node.kind)),
             ctx.source, node.line);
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

  void apply_site_key(hal::PztSite& site, const std::string& element, const YamlNode& key,
                      const YamlNode& value, Context& ctx) {
    const std::string path = element + "." + key.text;
    const SiteField* sub = find_site_field(key.text);
    if (sub == nullptr) fail(unknown_site_key_message(element, key.text), ctx.source, key.line);
    claim(path, key.line, ctx);
    assign(site, *sub, path, value, ctx.source);
    record(path, value.line, ctx);
  }

  void replace_sites(const ConfigField& field, const detail::SiteListRef<Config>& list,
                     const std::string& path, const YamlNode& node, Context& ctx) {
    if (node.kind != YamlNode::Kind::kSequence) {
      fail(path + " (" + shown(node) + ") must be " + detail::expected(field) +
               (node.kind == YamlNode::Kind::kNull ? "; write [] for no sites" : ""),
           ctx.source, node.line);
    }
    if (node.items.size() > list.max_items) {
      fail(path + " has " + std::to_string(node.items.size()) + " sites; at most " +
               std::to_string(list.max_items) + " are accepted",
           ctx.source, node.line);
    }
    std::vector<hal::PztSite> sites(node.items.size());
    std::vector<std::pair<std::string, int>> lines;
    for (std::size_t i = 0; i < node.items.size(); ++i) {
      const YamlNode& item = node.items[i];
      const std::string element = path + "." + std::to_string(i);
      lines.emplace_back(element, item.line);
      if (item.kind != YamlNode::Kind::kMap) {
        fail(element + " must be a mapping of " + site_keys() + ", not " +
                 std::string(detail::describe(item.kind)),
             ctx.source, item.line);
      }
      for (std::size_t k = 0; k < item.map_size(); ++k) {
        const SiteField* sub = find_site_field(item.key(k).text);
        if (sub == nullptr) {
          fail(unknown_site_key_message(element, item.key(k).text), ctx.source, item.key(k).line);
        }
        const std::string sub_path = element + "." + item.key(k).text;
        assign(sites[i], *sub, sub_path, item.value(k), ctx.source);
        lines.emplace_back(sub_path, item.value(k).line);
      }
      // Every key of a new element is required: silently filling in a struct default for a
      // forgotten key would put a film where nobody wrote one.
      for (const SiteField& sub : detail::site_fields()) {
        bool present = false;
        for (std::size_t k = 0; k < item.map_size(); ++k) present |= item.key(k).text == sub.path;
        if (!present) {
          fail(element + "." + std::string(sub.path) + " is missing: expected " +
                   detail::expected(sub) + " (each site needs " + site_keys() + ")",
               ctx.source, item.line);
        }
      }
    }
    list.ref(config) = std::move(sites);
    origins_.forget_below(path);
    record(path, node.line, ctx);
    for (const auto& [sub_path, line] : lines) record(sub_path, line, ctx);
  }

  static const SiteField* find_site_field(std::string_view name) {
    for (const SiteField& s : detail::site_fields()) {
      if (s.path == name) return &s;
    }
    return nullptr;
  }

  static std::string site_keys() {
    std::string out;
    for (const SiteField& s : detail::site_fields()) {
      out += (out.empty() ? "" : ", ") + std::string(s.path);
    }
    return out;
  }

  static std::string unknown_site_key_message(const std::string& element, std::string_view name) {
    std::vector<std::string> names;
    for (const SiteField& s : detail::site_fields()) names.emplace_back(s.path);
    const std::string best = detail::closest(name, names);
    return "unknown key " + element + "." + shorten(name) +
           (best.empty() ? "; a site has " + site_keys()
                         : ", did you mean " + element + "." + best + "?");
  }

  /// Suggests, in order: a close sibling, the same key name in another section, the closest
  /// full path; else lists the keys of the deepest valid section.
  static std::string unknown_key_message(const std::string& path) {
    const std::string shown_path = shorten(path);
    const std::size_t dot = path.rfind('.');
    const std::string parent = dot == std::string::npos ? "" : path.substr(0, dot);
    const std::string name = dot == std::string::npos ? path : path.substr(dot + 1);
    std::string suggestion;
    if (detail::is_section(parent)) {
      const std::string best = detail::closest(name, detail::children_of(parent));
      if (!best.empty()) suggestion = join_path(parent, best);
    }
    std::vector<std::string> all;
    for (const ConfigField& f : detail::config_fields()) {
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
    if (suggestion.empty()) suggestion = detail::closest(path, all);
    if (!suggestion.empty()) {
      return "unknown key " + shown_path + ", did you mean " + suggestion + "?";
    }
    std::string section = parent;
    while (!detail::is_section(section)) {
      const std::size_t d = section.rfind('.');
      section = d == std::string::npos ? "" : section.substr(0, d);
    }
    return "unknown key " + shown_path + "; keys " +
           (section.empty() ? std::string("at the top level") : "under " + section) + ": " +
           list_of(detail::children_of(section));
  }

  /// Parses `node` into the field, checking type and range.
  template <class Root>
  static void assign(Root& root, const Field<Root>& field, const std::string& path,
                     const YamlNode& node, const Source& source) {
    const int line = node.line;
    const auto must_be = [&](const std::string& what) {
      fail(path + " (" + shown(node) + ") must be " + what, source, line);
    };
    if (node.kind == YamlNode::Kind::kNull) {
      fail(path + " has no value: expected " + detail::expected(field), source, line);
    }
    if (node.kind != YamlNode::Kind::kScalar) must_be(detail::expected(field));
    const std::string& text = node.text;
    const std::string unit = field.unit.empty() ? "" : " [" + std::string(field.unit) + "]";
    const bool quoted_ok = std::holds_alternative<detail::StringRef<Root>>(field.ref) ||
                           std::holds_alternative<detail::EnumRef<Root>>(field.ref);
    if (!node.plain && !quoted_ok) must_be(detail::expected(field) + ", not a quoted string");

    std::visit(Overload{
                   [&](const detail::RealRef<Root>& r) {
                     double v = 0.0;
                     switch (parse_real(text, v)) {
                       case NumberStatus::kOk:
                         break;
                       case NumberStatus::kNonFinite:
                         must_be(detail::expected(field) + ", not NaN or infinite");
                         break;
                       case NumberStatus::kUnrepresentable:
                         must_be(detail::expected(field) + " (it is beyond the range of a double)");
                         break;
                       case NumberStatus::kNotNumber:
                         must_be(detail::expected(field));
                         break;
                     }
                     if (!in_range(v, r.range)) must_be(detail::range_text(field) + unit);
                     r.ref(root) = v;
                   },
                   [&](const detail::IntRef<Root>& r) {
                     std::int64_t v = 0;
                     const NumberStatus s = parse_integer(text, v);
                     if (s == NumberStatus::kNotNumber) must_be(detail::expected(field));
                     if (s != NumberStatus::kOk || v < r.range.min || v > r.range.max) {
                       must_be(detail::range_text(field) + unit);
                     }
                     r.ref(root) = static_cast<int>(v);
                   },
                   [&](const detail::U64Ref<Root>& r) {
                     std::uint64_t v = 0;
                     if (text.starts_with('-') || parse_integer(text, v) != NumberStatus::kOk) {
                       must_be(detail::expected(field));
                     }
                     r.ref(root) = v;
                   },
                   [&](const detail::BoolRef<Root>& r) {
                     if (text == "true" || text == "True" || text == "TRUE") {
                       r.ref(root) = true;
                     } else if (text == "false" || text == "False" || text == "FALSE") {
                       r.ref(root) = false;
                     } else {
                       must_be(detail::expected(field));
                     }
                   },
                   [&](const detail::StringRef<Root>& r) {
                     if (r.choices != nullptr) {
                       const detail::Choices choices = r.choices();
                       if (std::find(choices.begin(), choices.end(), text) == choices.end()) {
                         must_be(detail::expected(field) + suggest_choice(text, choices));
                       }
                     } else if (text.empty() && !r.allow_empty) {
                       must_be(detail::expected(field));
                     }
                     r.ref(root) = text;
                   },
                   [&](const detail::EnumRef<Root>& r) {
                     const auto it = std::find(r.names.begin(), r.names.end(), text);
                     if (it == r.names.end()) {
                       must_be(detail::expected(field) + suggest_choice(text, r.names));
                     }
                     r.set(root, static_cast<int>(it - r.names.begin()));
                   },
                   [&](const detail::SiteListRef<Root>&) { must_be(detail::expected(field)); },
               },
               field.ref);
  }

  static std::string suggest_choice(std::string_view text, detail::Choices choices) {
    const std::vector<std::string> names(choices.begin(), choices.end());
    const std::string best = detail::closest(text, names);
    return best.empty() ? "" : "; did you mean " + best + "?";
  }

  detail::Origins origins_;
};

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

}  // namespace

Config load(const LoadRequest& request) {
  std::optional<YamlNode> file_root;
  const Source file_source{request.config_file, true};
  std::string file_preset;
  if (!request.config_file.empty()) {
    const std::string text = read_config_file(request.config_file);
    file_root = detail::parse_document(text, file_source);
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

  Builder builder;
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

  detail::validate(builder.config, builder.origins());
  return builder.config;
}

}  // namespace flexctl::config
