#pragma once

/// @file
/// The `flexctl` subcommands as functions of the effective configuration and their options, so
/// the command line (main.cpp) only parses and tests can call them. Each returns the process
/// exit code of DESIGN.md section 7 (0 success, 2 usage or configuration error, 3 run ended by
/// a fault, 1 internal error) or throws (config::ConfigError / std::invalid_argument -> 2).

#include <optional>
#include <string>

#include "flexctl/config/config.hpp"

namespace flexctl::daemon {

/// Process exit codes.
inline constexpr int kExitOk = 0;
inline constexpr int kExitInternal = 1;
inline constexpr int kExitUsage = 2;
inline constexpr int kExitFault = 3;

/// `flexctl simulate`.
struct SimulateOptions {
  std::string scheme = "all";  ///< NC, MC, PC, MP, MIMO or all
  double duration_s = 20.0;    ///< simulated time per scheme [s]
  bool json = false;           ///< one JSON object on stdout instead of the table
  std::string out_dir;         ///< telemetry CSV and figures per scheme; empty = none
  bool plots = true;           ///< run tools/plot_simulation.py when out_dir is set
};
[[nodiscard]] int cmd_simulate(const config::Config& cfg, const SimulateOptions& opt);

}  // namespace flexctl::daemon
