#include "yaml_tree.hpp"

#include <yaml-cpp/eventhandler.h>
#include <yaml-cpp/exceptions.h>
#include <yaml-cpp/mark.h>
#include <yaml-cpp/parser.h>

#include <cstdint>
#include <cstdio>
#include <sstream>
#include <unordered_map>
#include <utility>

namespace flexctl::config::detail {
namespace {

constexpr std::string_view kNoAliases =
    "YAML anchors and aliases are not accepted in a flexctl config (it needs none, and expanding "
    "them is how alias bombs exhaust memory); write the values out";

[[noreturn]] void fail(const Source& source, int line, std::string_view what) {
  throw YamlError(std::string(what), source, line);
}

/// True if a node can start at column k of line l: a quote there opens a quoted scalar (a quote
/// inside a plain scalar, as in `rig_name: bob's rig`, does not).
bool node_starts_at(std::string_view l, std::size_t k, bool in_flow) {
  std::size_t q = k;
  while (q > 0 && (l[q - 1] == ' ' || l[q - 1] == '\t')) --q;
  if (q == 0) return true;
  const char p = l[q - 1];
  if (p == '[' || p == '{' || p == ',') return true;
  const bool spaced = q < k;
  if (p == '-' || p == '?') {
    return spaced && (q == 1 || l[q - 2] == ' ' || l[q - 2] == '\t');
  }
  return p == ':' && (spaced || in_flow);
}

/// Refuses binary garbage and UTF-16: the text must be well-formed UTF-8 without control
/// characters other than tab, LF and CR.
void check_encoding(std::string_view text, const Source& source) {
  int line = 1;
  for (std::size_t i = 0; i < text.size();) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c == '\n') {
      ++line;
      ++i;
      continue;
    }
    if (c < 0x80) {
      if ((c < 0x20 && c != '\t' && c != '\r') || c == 0x7F) {
        char hex[8];
        std::snprintf(hex, sizeof hex, "0x%02X", c);
        fail(source, line,
             std::string("binary data: control byte ") + hex +
                 " is not allowed in a configuration file (expected UTF-8 text)");
      }
      ++i;
      continue;
    }
    std::size_t len = 0;
    std::uint32_t cp = 0;
    if ((c & 0xE0) == 0xC0) {
      len = 2;
      cp = c & 0x1Fu;
    } else if ((c & 0xF0) == 0xE0) {
      len = 3;
      cp = c & 0x0Fu;
    } else if ((c & 0xF8) == 0xF0) {
      len = 4;
      cp = c & 0x07u;
    }
    bool ok = len != 0 && i + len <= text.size();
    for (std::size_t k = 1; ok && k < len; ++k) {
      const auto cc = static_cast<unsigned char>(text[i + k]);
      ok = (cc & 0xC0) == 0x80;
      cp = (cp << 6) | (cc & 0x3Fu);
    }
    // Reject overlong forms, UTF-16 surrogates and code points beyond U+10FFFF.
    static constexpr std::uint32_t kMinForLength[5] = {0, 0, 0x80, 0x800, 0x10000};
    ok = ok && cp >= kMinForLength[len] && cp <= 0x10FFFF && !(cp >= 0xD800 && cp <= 0xDFFF);
    if (!ok) {
      fail(source, line, "binary data: invalid UTF-8 byte sequence (expected UTF-8 text)");
    }
    i += len;
  }
}

/// Refuses nesting deeper than kMaxDepth before yaml-cpp, whose parser recurses once per level,
/// sees the text. The block-context count is an upper bound built from the indentation stack
/// plus `- ` / `? ` indicators; flow context counts `[` and `{` outside quotes and comments.
/// Scalars that merely look like structure can only raise the count, and the tree builder
/// enforces the same limit on the real structure as a second line of defence.
void check_nesting(std::string_view text, const Source& source) {
  int line = 0;
  int quote_line = 0;                // where the open quoted scalar started
  std::vector<std::size_t> indents;  // block indentation stack (columns)
  int flow = 0;
  bool in_double = false;
  bool in_single = false;
  bool in_block_scalar = false;
  std::size_t block_scalar_indent = 0;
  std::size_t begin = 0;
  const auto too_deep = [&](std::size_t depth) {
    fail(source, line,
         "nesting deeper than " + std::to_string(kMaxDepth) + " levels (" + std::to_string(depth) +
             " reached); a flexctl config needs at most 6");
  };
  while (begin <= text.size()) {
    std::size_t end = text.find('\n', begin);
    if (end == std::string_view::npos) end = text.size();
    std::string_view l = text.substr(begin, end - begin);
    begin = end + 1;
    ++line;
    if (!l.empty() && l.back() == '\r') l.remove_suffix(1);

    std::size_t indent = 0;
    while (indent < l.size() && l[indent] == ' ') ++indent;
    if (in_block_scalar) {
      if (indent == l.size() || indent > block_scalar_indent) continue;
      in_block_scalar = false;
    }
    const bool blank = indent == l.size() || l[indent] == '#';
    std::size_t scan_from = 0;
    if (!blank && flow == 0 && !in_double && !in_single) {
      while (!indents.empty() && indents.back() >= indent) indents.pop_back();
      indents.push_back(indent);
      std::size_t j = indent;
      while (j < l.size() && (l[j] == '-' || l[j] == '?') &&
             (j + 1 == l.size() || l[j + 1] == ' ')) {
        ++j;
        while (j < l.size() && l[j] == ' ') ++j;
        indents.push_back(j);
        if (indents.size() > static_cast<std::size_t>(kMaxDepth)) too_deep(indents.size());
      }
      if (indents.size() > static_cast<std::size_t>(kMaxDepth)) too_deep(indents.size());
      scan_from = j;
    }
    std::size_t content_end = l.size();
    for (std::size_t k = scan_from; k < l.size(); ++k) {
      const char ch = l[k];
      if (in_double) {
        if (ch == '\\') {
          ++k;
        } else if (ch == '"') {
          in_double = false;
        }
        continue;
      }
      if (in_single) {
        if (ch == '\'') {
          if (k + 1 < l.size() && l[k + 1] == '\'') {
            ++k;
          } else {
            in_single = false;
          }
        }
        continue;
      }
      const char prev = k == 0 ? ' ' : l[k - 1];
      if (ch == '#' && (prev == ' ' || prev == '\t' || k == 0)) {
        content_end = k;
        break;
      }
      if ((ch == '"' || ch == '\'') && node_starts_at(l, k, flow > 0)) {
        (ch == '"' ? in_double : in_single) = true;
        quote_line = line;
      } else if (ch == '[' || ch == '{') {
        ++flow;
        const std::size_t depth = indents.size() + static_cast<std::size_t>(flow);
        if (depth > static_cast<std::size_t>(kMaxDepth)) too_deep(depth);
      } else if ((ch == ']' || ch == '}') && flow > 0) {
        --flow;
      }
    }
    // A block scalar header (`key: |`, `- >-`) makes the following more-indented lines text.
    if (flow == 0 && !in_double && !in_single) {
      std::string_view content = l.substr(0, content_end);
      while (!content.empty() && (content.back() == ' ' || content.back() == '\t')) {
        content.remove_suffix(1);
      }
      std::size_t h = content.size();
      while (h > 0 && (content[h - 1] == '+' || content[h - 1] == '-' ||
                       (content[h - 1] >= '1' && content[h - 1] <= '9'))) {
        --h;
      }
      if (h > 0 && (content[h - 1] == '|' || content[h - 1] == '>') &&
          (h == 1 || content[h - 2] == ' ')) {
        in_block_scalar = true;
        block_scalar_indent = indents.empty() ? 0 : indents.back();
      }
    }
  }
  // yaml-cpp 0.7 accepts a multi-line quoted scalar that runs into the end of the text, which
  // would swallow the rest of the file into one string.
  if (in_double || in_single) {
    fail(source, quote_line,
         "malformed YAML: quoted string is not closed before the end of the text");
  }
}

/// Builds a YamlNode tree from yaml-cpp events, refusing what a configuration never needs.
class TreeBuilder final : public YAML::EventHandler {
 public:
  explicit TreeBuilder(const Source& source) : source_(source) {}

  [[nodiscard]] YamlNode take_root() { return std::move(root_); }

  void OnDocumentStart(const YAML::Mark& mark) override {
    if (++documents_ > 1) {
      fail(source_, line_of(mark), "more than one YAML document; a config file holds one");
    }
  }
  void OnDocumentEnd() override {}

  void OnNull(const YAML::Mark& mark, YAML::anchor_t anchor) override {
    check_anchor(mark, anchor);
    YamlNode node;
    node.kind = YamlNode::Kind::kNull;
    node.line = line_of(mark);
    add(std::move(node));
  }

  void OnAlias(const YAML::Mark& mark, YAML::anchor_t /*anchor*/) override {
    fail(source_, line_of(mark), kNoAliases);
  }

  void OnAnchor(const YAML::Mark& mark, const std::string& /*anchor_name*/) override {
    fail(source_, line_of(mark), kNoAliases);
  }

  void OnScalar(const YAML::Mark& mark, const std::string& tag, YAML::anchor_t anchor,
                const std::string& value) override {
    check_anchor(mark, anchor);
    check_tag(mark, tag);
    YamlNode node;
    node.kind = YamlNode::Kind::kScalar;
    node.text = value;
    node.plain = tag == "?";
    node.line = line_of(mark);
    add(std::move(node));
  }

  void OnSequenceStart(const YAML::Mark& mark, const std::string& tag, YAML::anchor_t anchor,
                       YAML::EmitterStyle::value /*style*/) override {
    open(mark, tag, anchor, YamlNode::Kind::kSequence);
  }
  void OnSequenceEnd() override { close(); }

  void OnMapStart(const YAML::Mark& mark, const std::string& tag, YAML::anchor_t anchor,
                  YAML::EmitterStyle::value /*style*/) override {
    open(mark, tag, anchor, YamlNode::Kind::kMap);
  }
  void OnMapEnd() override { close(); }

 private:
  /// A container being built, with the lines of its keys if it is a mapping.
  struct Open {
    YamlNode node;
    std::unordered_map<std::string, int> key_lines;
  };

  static int line_of(const YAML::Mark& mark) { return mark.line < 0 ? 1 : mark.line + 1; }

  void check_anchor(const YAML::Mark& mark, YAML::anchor_t anchor) const {
    if (anchor != YAML::NullAnchor) fail(source_, line_of(mark), kNoAliases);
  }

  void check_tag(const YAML::Mark& mark, const std::string& tag) const {
    // "?" = plain and untagged, "!" = quoted and untagged; anything else was written explicitly.
    if (!tag.empty() && tag != "?" && tag != "!") {
      fail(source_, line_of(mark),
           "YAML tags (" + tag + ") are not accepted in a flexctl config; write the plain value");
    }
  }

  void open(const YAML::Mark& mark, const std::string& tag, YAML::anchor_t anchor,
            YamlNode::Kind kind) {
    check_anchor(mark, anchor);
    check_tag(mark, tag);
    if (stack_.size() + 1 > static_cast<std::size_t>(kMaxDepth)) {
      fail(source_, line_of(mark),
           "nesting deeper than " + std::to_string(kMaxDepth) +
               " levels; a flexctl config needs at most 6");
    }
    Open entry;
    entry.node.kind = kind;
    entry.node.line = line_of(mark);
    stack_.push_back(std::move(entry));
  }

  void close() {
    YamlNode node = std::move(stack_.back().node);
    stack_.pop_back();
    add(std::move(node));
  }

  /// Dotted path of the open containers, for messages about keys.
  [[nodiscard]] std::string open_path() const {
    std::string path;
    for (const Open& open : stack_) {
      const YamlNode& c = open.node;
      std::string part;
      if (c.kind == YamlNode::Kind::kMap && c.items.size() % 2 == 1) {
        part = c.items.back().text;
      } else if (c.kind == YamlNode::Kind::kSequence) {
        part = std::to_string(c.items.size());
      } else {
        continue;
      }
      if (!path.empty()) path += '.';
      path += part;
    }
    return path;
  }

  void add(YamlNode node) {
    if (stack_.empty()) {
      root_ = std::move(node);
      return;
    }
    YamlNode& parent = stack_.back().node;
    if (parent.kind == YamlNode::Kind::kMap) {
      if (parent.items.size() % 2 == 0) {
        add_key(stack_.back(), std::move(node));
        return;
      }
      // yaml-cpp marks an empty value at the next token; the key's line is the useful one.
      if (node.kind == YamlNode::Kind::kNull) node.line = parent.items.back().line;
    }
    parent.items.push_back(std::move(node));
  }

  void add_key(Open& map, YamlNode key) {
    if (key.kind != YamlNode::Kind::kScalar || key.text.empty()) {
      const std::string where = open_path();
      fail(source_, key.line,
           std::string("mapping key") + (where.empty() ? "" : " under " + shorten(where)) + " is " +
               (key.kind == YamlNode::Kind::kScalar ? std::string("empty")
                                                    : std::string(describe(key.kind))) +
               "; keys are names such as length_m");
    }
    // A hash per open mapping: a 1 MiB file of distinct keys must not take quadratic time.
    const auto [it, inserted] = map.key_lines.try_emplace(key.text, key.line);
    if (!inserted) {
      std::string path = open_path();
      path += path.empty() ? "" : ".";
      path += key.text;
      fail(
          source_, key.line,
          "duplicate key " + shorten(path) + " (first at line " + std::to_string(it->second) + ")");
    }
    map.node.items.push_back(std::move(key));
  }

  const Source& source_;
  std::vector<Open> stack_;
  YamlNode root_;
  int documents_ = 0;
};

}  // namespace

std::string quote(std::string_view s) {
  std::string out = "\"";
  for (const char ch : s) {
    const auto c = static_cast<unsigned char>(ch);
    if (ch == '"' || ch == '\\') {
      out += '\\';
      out += ch;
    } else if (ch == '\n') {
      out += "\\n";
    } else if (ch == '\t') {
      out += "\\t";
    } else if (c < 0x20 || c == 0x7F) {
      char hex[8];
      std::snprintf(hex, sizeof hex, "\\x%02X", c);
      out += hex;
    } else {
      out += ch;
    }
  }
  out += '"';
  return out;
}

std::string shorten(std::string_view s) {
  constexpr std::size_t kMaxShown = 60;
  if (s.size() <= kMaxShown) return std::string(s);
  std::size_t cut = kMaxShown;
  while (cut > 0 && (static_cast<unsigned char>(s[cut]) & 0xC0) == 0x80) --cut;
  return std::string(s.substr(0, cut)) + "...";
}

YamlError::YamlError(const std::string& message, const Source& source, int line)
    : std::runtime_error(message + " (" + source.at(line) + ")"),
      source_name_(source.name),
      line_(source.has_lines && line > 0 ? line : 0) {}

std::string Source::at(int line) const {
  if (!has_lines || line <= 0) return name;
  return name + ":" + std::to_string(line);
}

std::string_view describe(YamlNode::Kind kind) noexcept {
  switch (kind) {
    case YamlNode::Kind::kNull:
      return "empty";
    case YamlNode::Kind::kScalar:
      return "a scalar";
    case YamlNode::Kind::kSequence:
      return "a sequence";
    case YamlNode::Kind::kMap:
      return "a mapping";
  }
  return "a node";
}

std::string shown(const YamlNode& node) {
  if (node.kind != YamlNode::Kind::kScalar) return std::string(describe(node.kind));
  if (!node.plain) return "\"" + shorten(node.text) + "\"";
  return shorten(node.text);
}

YamlNode parse_yaml(std::string_view text, const Source& source, std::size_t max_bytes) {
  if (text.size() > max_bytes) {
    fail(source, 0,
         "configuration text is " + std::to_string(text.size()) + " bytes; at most " +
             std::to_string(max_bytes) + " bytes are accepted");
  }
  check_encoding(text, source);
  check_nesting(text, source);
  TreeBuilder builder(source);
  try {
    std::istringstream in{std::string(text)};
    YAML::Parser parser(in);
    while (parser.HandleNextDocument(builder)) {
    }
  } catch (const YamlError&) {
    throw;
  } catch (const YAML::Exception& e) {
    const int line = e.mark.line < 0 ? 0 : e.mark.line + 1;
    // yaml-cpp resolves an alias to an undefined anchor before reporting the alias.
    if (e.msg == YAML::ErrorMsg::UNKNOWN_ANCHOR) fail(source, line, kNoAliases);
    fail(source, line, "malformed YAML: " + e.msg);
  } catch (const std::exception& e) {
    fail(source, 0, std::string("cannot parse YAML: ") + e.what());
  }
  YamlNode root = builder.take_root();
  if (root.line == 0) root.line = 1;
  return root;
}

}  // namespace flexctl::config::detail
