#include "scalars.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <string>
#include <system_error>

namespace flexctl::config::detail {
namespace {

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

template <class T>
NumberStatus parse_integer_as(std::string_view s, T& out) {
  std::string_view digits = s;
  if (!digits.empty() && (digits[0] == '+' || digits[0] == '-')) digits.remove_prefix(1);
  if (!all_digits(digits)) return NumberStatus::kNotNumber;
  if (s[0] == '+') s.remove_prefix(1);
  const auto r = std::from_chars(s.data(), s.data() + s.size(), out);
  if (r.ec == std::errc::result_out_of_range) return NumberStatus::kUnrepresentable;
  if (r.ec != std::errc() || r.ptr != s.data() + s.size()) return NumberStatus::kNotNumber;
  return NumberStatus::kOk;
}

}  // namespace

bool all_digits(std::string_view s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; });
}

NumberStatus parse_real(std::string_view s, double& out) {
  if (is_non_finite_spelling(s)) return NumberStatus::kNonFinite;
  if (!is_decimal_number(s)) return NumberStatus::kNotNumber;
  if (s[0] == '+') s.remove_prefix(1);
  const auto r = std::from_chars(s.data(), s.data() + s.size(), out);
  if (r.ec == std::errc::result_out_of_range) return NumberStatus::kUnrepresentable;
  if (r.ec != std::errc() || r.ptr != s.data() + s.size()) return NumberStatus::kNotNumber;
  return std::isfinite(out) ? NumberStatus::kOk : NumberStatus::kNonFinite;
}

NumberStatus parse_integer(std::string_view s, std::int64_t& out) {
  return parse_integer_as(s, out);
}

NumberStatus parse_integer(std::string_view s, std::uint64_t& out) {
  return parse_integer_as(s, out);
}

}  // namespace flexctl::config::detail
