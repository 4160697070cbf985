#include "assign.hpp"

#include <algorithm>
#include <cstdint>
#include <variant>

#include "errors.hpp"
#include "scalars.hpp"
#include "suggestions.hpp"

namespace flexctl::config::detail {
namespace {

bool in_range(double v, const RealRange& g) {
  if (g.sign_only) return v == 1.0 || v == -1.0;
  const bool lo = g.min_open ? v > g.min : v >= g.min;
  const bool hi = g.max_open ? v < g.max : v <= g.max;
  return lo && hi;
}

}  // namespace

template <class Root>
void assign(Root& root, const Field<Root>& field, const std::string& path, const YamlNode& node,
            const Source& source) {
  const int line = node.line;
  const auto must_be = [&](const std::string& what) {
    fail_at(source, line, path + " (" + shown(node) + ") must be " + what);
  };
  if (node.kind == YamlNode::Kind::kNull) {
    fail_at(source, line, path + " has no value: expected " + expected(field));
  }
  if (node.kind != YamlNode::Kind::kScalar) must_be(expected(field));
  const std::string& text = node.text;
  const std::string unit = field.unit.empty() ? "" : " [" + std::string(field.unit) + "]";
  const bool quoted_ok = std::holds_alternative<StringRef<Root>>(field.ref) ||
                         std::holds_alternative<EnumRef<Root>>(field.ref);
  if (!node.plain && !quoted_ok) must_be(expected(field) + ", not a quoted string");

  std::visit(Overload{
                 [&](const RealRef<Root>& r) {
                   double v = 0.0;
                   switch (parse_real(text, v)) {
                     case NumberStatus::kOk:
                       break;
                     case NumberStatus::kNonFinite:
                       must_be(expected(field) + ", not NaN or infinite");
                       break;
                     case NumberStatus::kUnrepresentable:
                       must_be(expected(field) + " (it is beyond the range of a double)");
                       break;
                     case NumberStatus::kNotNumber:
                       must_be(expected(field));
                       break;
                   }
                   if (!in_range(v, r.range)) must_be(range_text(field) + unit);
                   r.ref(root) = v;
                 },
                 [&](const IntRef<Root>& r) {
                   std::int64_t v = 0;
                   const NumberStatus s = parse_integer(text, v);
                   if (s == NumberStatus::kNotNumber) must_be(expected(field));
                   if (s != NumberStatus::kOk || v < r.range.min || v > r.range.max) {
                     must_be(range_text(field) + unit);
                   }
                   r.ref(root) = static_cast<int>(v);
                 },
                 [&](const U64Ref<Root>& r) {
                   std::uint64_t v = 0;
                   if (text.starts_with('-') || parse_integer(text, v) != NumberStatus::kOk) {
                     must_be(expected(field));
                   }
                   r.ref(root) = v;
                 },
                 [&](const BoolRef<Root>& r) {
                   if (text == "true" || text == "True" || text == "TRUE") {
                     r.ref(root) = true;
                   } else if (text == "false" || text == "False" || text == "FALSE") {
                     r.ref(root) = false;
                   } else {
                     must_be(expected(field));
                   }
                 },
                 [&](const StringRef<Root>& r) {
                   if (r.choices != nullptr) {
                     const Choices choices = r.choices();
                     if (std::find(choices.begin(), choices.end(), text) == choices.end()) {
                       must_be(expected(field) + choice_suggestion(text, choices));
                     }
                   } else if (text.empty() && !r.allow_empty) {
                     must_be(expected(field));
                   }
                   r.ref(root) = text;
                 },
                 [&](const EnumRef<Root>& r) {
                   const auto it = std::find(r.names.begin(), r.names.end(), text);
                   if (it == r.names.end()) {
                     must_be(expected(field) + choice_suggestion(text, r.names));
                   }
                   r.set(root, static_cast<int>(it - r.names.begin()));
                 },
                 [&](const SiteListRef<Root>&) { must_be(expected(field)); },
             },
             field.ref);
}

template void assign(Config&, const ConfigField&, const std::string&, const YamlNode&,
                     const Source&);
template void assign(hal::PztSite&, const SiteField&, const std::string&, const YamlNode&,
                     const Source&);

}  // namespace flexctl::config::detail
