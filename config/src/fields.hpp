#pragma once

/// @file
/// Private: the one table of configuration keys. Every field of every configuration struct has
/// exactly one descriptor here (key path, type, accessor, valid range or choices, unit); parsing,
/// `--set`, validation, unknown-key suggestions, `to_yaml` and the tests' field-by-field
/// comparison are all driven by it.

#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "flexctl/config/config.hpp"

namespace flexctl::config::detail {

using Choices = std::span<const std::string_view>;

/// Visitor built from lambdas, for the `std::visit` over a field's reference.
template <class... F>
struct Overload : F... {
  using F::operator()...;
};
template <class... F>
Overload(F...) -> Overload<F...>;

/// Valid values of a real key: an interval with open or closed ends, or exactly -1 / +1.
struct RealRange {
  double min = -std::numeric_limits<double>::infinity();
  double max = std::numeric_limits<double>::infinity();
  bool min_open = false;
  bool max_open = false;
  bool sign_only = false;  ///< only -1 and +1 (a polarity)
};

/// Valid values of an integer key (closed interval).
struct IntRange {
  std::int64_t min = std::numeric_limits<int>::min();
  std::int64_t max = std::numeric_limits<int>::max();
};

template <class Root>
struct RealRef {
  double& (*ref)(Root&);
  RealRange range;
};
template <class Root>
struct IntRef {
  int& (*ref)(Root&);
  IntRange range;
};
template <class Root>
struct U64Ref {
  std::uint64_t& (*ref)(Root&);
};
template <class Root>
struct BoolRef {
  bool& (*ref)(Root&);
};
template <class Root>
struct StringRef {
  std::string& (*ref)(Root&);
  Choices (*choices)();  ///< nullptr = free text
  bool allow_empty;
};
/// Enumerations are stored by their underlying value; `names[v]` is the key text of value v.
template <class Root>
struct EnumRef {
  int (*get)(Root&);
  void (*set)(Root&, int);
  Choices names;
};
/// A list of PZT sites; its elements are described by `site_fields()`.
template <class Root>
struct SiteListRef {
  std::vector<hal::PztSite>& (*ref)(Root&);
  std::size_t max_items;
};

template <class Root>
using FieldRef = std::variant<RealRef<Root>, IntRef<Root>, U64Ref<Root>, BoolRef<Root>,
                              StringRef<Root>, EnumRef<Root>, SiteListRef<Root>>;

/// One key. `path` is relative to Root: `plant.beam.length_m` for Config, `start_m` for a site.
template <class Root>
struct Field {
  std::string_view path;
  std::string_view unit;  ///< printed in brackets; empty for dimensionless keys and choices
  std::string_view doc;   ///< symbol and meaning, the `to_yaml` comment
  FieldRef<Root> ref;
};

using ConfigField = Field<Config>;
using SiteField = Field<hal::PztSite>;

/// All keys of Config, in struct order (so each section's keys are contiguous).
[[nodiscard]] std::span<const ConfigField> config_fields();

/// Largest prediction or move horizon [samples].
inline constexpr int kMaxHorizon = 1000;

/// One setting that is a count of samples and may be given in seconds instead: two keys, of
/// which one source sets at most one; a later layer's key replaces the earlier layer's (the
/// seconds key is 0 while the samples key rules), and a seconds value is turned into samples
/// at the loop period once every layer is applied (validate.hpp), so that a rig file means the
/// same time at every period.
struct SecondsAlternative {
  std::string_view samples;  ///< the int key [samples]
  std::string_view seconds;  ///< the real key [s]; 0 = not in use
};
/// Every such pair.
[[nodiscard]] std::span<const SecondsAlternative> seconds_alternatives();
/// The pair `path` is one key of, or nullptr.
[[nodiscard]] const SecondsAlternative* seconds_alternative_of(std::string_view path);
/// Keys of one element of `plant.pzt.sites`.
[[nodiscard]] std::span<const SiteField> site_fields();

/// The key `path`, or nullptr.
[[nodiscard]] const ConfigField* find_field(std::string_view path);
/// The key `name` of a PZT site, or nullptr.
[[nodiscard]] const SiteField* find_site_field(std::string_view name);
/// A site's keys for messages: "start_m, length_m, ...".
[[nodiscard]] std::string site_key_list();
/// True if `path` names a section (a proper prefix of some key path, or "" for the root).
[[nodiscard]] bool is_section(std::string_view path);
/// Key names valid directly below section `path` (leaves and sub-sections), in table order.
[[nodiscard]] std::vector<std::string> children_of(std::string_view path);
/// `parent.child`, or `child` at the top level.
[[nodiscard]] std::string join_path(std::string_view parent, std::string_view child);
/// Names joined for messages: "a, b, c".
[[nodiscard]] std::string list_of(const std::vector<std::string>& names);

/// What a key accepts, for messages and comments: "a finite number > 0 [m]".
template <class Root>
[[nodiscard]] std::string expected(const Field<Root>& field);
/// The value range alone ("> 0", "in 1..10", "NC|MC|PC|MP|MIMO"); empty when unrestricted.
template <class Root>
[[nodiscard]] std::string range_text(const Field<Root>& field);
/// The value as `to_yaml` writes it (exact: doubles in shortest round-trip form).
template <class Root>
[[nodiscard]] std::string format_value(Root& root, const Field<Root>& field);
/// True if the field holds the same value in both (doubles compared exactly).
template <class Root>
[[nodiscard]] bool same_value(Root& a, Root& b, const Field<Root>& field);

/// Shortest text that reads back to exactly `v`.
[[nodiscard]] std::string format_real(double v);
/// Levenshtein distance (for suggestions).
[[nodiscard]] std::size_t edit_distance(std::string_view a, std::string_view b);
/// The closest of `candidates` to `word` if close enough to be a plausible typo, else "".
[[nodiscard]] std::string closest(std::string_view word, std::span<const std::string> candidates);

/// Paths of the fields that differ between two configurations (sites element-wise), in table
/// order: empty means equal. Used by the tests' round-trip checks.
[[nodiscard]] std::vector<std::string> differences(const Config& a, const Config& b);

}  // namespace flexctl::config::detail
