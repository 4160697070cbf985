#pragma once

/// @file
/// Numbers in hal's setup error messages, with ten significant digits (a parameter's value is
/// shown as it was given). hal sits beside mpc at the bottom and may not depend on it, so this
/// is hal's own copy of flexctl/mpc/text.hpp's helper.

#include <cstdio>
#include <string>

namespace flexctl::hal::detail {

/// v as printf "%.10g". @note Not real-time safe (allocates).
[[nodiscard]] inline std::string num(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.10g", v);
  return buf;
}

}  // namespace flexctl::hal::detail
