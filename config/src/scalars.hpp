#pragma once

/// @file
/// Private: the scalar syntax of a configuration value: YAML 1.2 core schema, decimal numbers
/// only.

#include <cstdint>
#include <string_view>

namespace flexctl::config::detail {

/// Outcome of reading a number. Each kind gets its own message.
enum class NumberStatus : std::uint8_t { kOk, kNotNumber, kNonFinite, kUnrepresentable };

/// True if `s` is one or more decimal digits and nothing else.
[[nodiscard]] bool all_digits(std::string_view s);

/// `[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?` into `out`; NaN and infinity, however
/// spelt, are kNonFinite.
[[nodiscard]] NumberStatus parse_real(std::string_view s, double& out);

/// `[-+]?[0-9]+` into `out`; kUnrepresentable when it does not fit.
[[nodiscard]] NumberStatus parse_integer(std::string_view s, std::int64_t& out);
[[nodiscard]] NumberStatus parse_integer(std::string_view s, std::uint64_t& out);

}  // namespace flexctl::config::detail
