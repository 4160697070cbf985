#pragma once

/// @file
/// Numbers in messages (setup errors, status lines), one definition for the modules above the
/// hardware layer: mpc, identification, config, the runtime and the application. hal keeps its
/// own copy in hal/src/text.hpp, because hal and mpc are independent bottom modules.

#include <cstdio>
#include <string>

namespace flexctl::text {

/// v with `digits` significant digits, printf's %g (the default 6 is printf's own "%g").
/// @note Not real-time safe (allocates).
[[nodiscard]] inline std::string num(double v, int digits = 6) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.*g", digits, v);
  return buf;
}

}  // namespace flexctl::text
