#pragma once

/// @file
/// Numbers in the setup error messages of the mpc module.

#include <cstdio>
#include <string>

namespace flexctl::mpc::detail {

/// v with six significant digits (printf "%.6g"). Not real-time safe.
inline std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

}  // namespace flexctl::mpc::detail
