#pragma once

/// @file
/// The `flexctl` subcommands as functions of the effective configuration and their options, so
/// the command line (main.cpp) only parses and tests can call them. Each returns the process
/// exit code of DESIGN.md section 7 (0 success, 2 usage or configuration error, 3 run ended by
/// a fault, 1 internal error) or throws (config::ConfigError / std::invalid_argument -> 2).

#include <optional>
#include <string>

#include "flexctl/config/config.hpp"

namespace flexctl::app {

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
  std::string model_path;      ///< identified model file (step_models_for); empty = exact models
  bool force = false;          ///< use a model file whose provenance differs in meaning
};
[[nodiscard]] int cmd_simulate(const config::Config& cfg, const SimulateOptions& opt);

/// `flexctl model`: the plant's frequencies, poles, coefficients and static gains.
struct ModelOptions {
  bool json = false;              ///< JSON instead of text
  std::string out_dir;            ///< write step_responses.csv (+ figure) here; empty = none
  double step_duration_s = 10.0;  ///< length of the written step responses [s]
  bool plots = true;              ///< with out_dir, plot the step responses
};
[[nodiscard]] int cmd_model(const config::Config& cfg, const ModelOptions& opt);

/// `flexctl analyze`: closed-loop poles and stability of a tuning on the configured plant.
struct AnalyzeOptions {
  std::string scheme = "MP";  ///< NC, MC, PC, MP or MIMO
  bool json = false;          ///< DESIGN.md section 7's JSON instead of text
  std::string model_path;     ///< controllers on this model file's step models; empty = exact
  bool force = false;         ///< use a model file whose provenance differs in meaning
};
[[nodiscard]] int cmd_analyze(const config::Config& cfg, const AnalyzeOptions& opt);

/// `flexctl run`: a scheme in real time on the configured backend.
struct RunCommandOptions {
  std::string scheme = "MP";  ///< NC, MC, PC, MP or MIMO
  std::string backend;        ///< sim or comedi; main() turns it into a daq.backend override
  double duration_s = 0.0;    ///< [s]; 0 = until SIGINT / SIGTERM or a fault
  bool json = false;          ///< one JSON object (metrics on sim, loop statistics)
  std::string out_dir;        ///< telemetry CSV and fault report; empty = a temporary directory
  /// Arm even if the predicted closed loop is unstable or unknown, or the model file's
  /// provenance differs in meaning.
  bool force = false;
  std::string model_path;  ///< identified model file (step_models_for); empty = exact models
};
[[nodiscard]] int cmd_run(const config::Config& cfg, const RunCommandOptions& opt);

/// `flexctl identify`: the step-test plan through the loop, estimation, the model file.
/// Exit codes: 0 model written, 3 aborted by a fault (travel limit...; outputs at 0 V, no
/// model), 1 interrupted or nothing usable estimated, 2 bad configuration or --out.
struct IdentifyOptions {
  std::string backend;     ///< sim or comedi; main() turns it into a daq.backend override
  std::string out;         ///< model file to write (YAML, config/model_file.hpp)
  bool real_time = false;  ///< sim: pace the plan at Ts (comedi always does)
  std::string plot_dir;    ///< write identified (and on sim exact) step responses + figure here
  bool json = false;       ///< one JSON object instead of the table
};
[[nodiscard]] int cmd_identify(const config::Config& cfg, const IdentifyOptions& opt);

/// `flexctl safe-outputs`: 0 V on every output from a fresh process (ExecStopPost).
[[nodiscard]] int cmd_safe_outputs(const config::Config& cfg);

/// `flexctl daq-info`: driver, board, subdevices, ranges and calibration of the Comedi device.
[[nodiscard]] int cmd_daq_info(const config::Config& cfg);

/// `flexctl serve`: hold the DAQ and serve the control socket (service.hpp) until SIGTERM.
struct ServeOptions {
  std::string socket = "/run/flexctl/flexctl.sock";  ///< Unix stream socket path
  std::string backend;  ///< sim or comedi; main() turns it into a daq.backend override
  std::string out_dir;  ///< per-run telemetry directories; empty = $STATE_DIRECTORY/runs, or none
};
[[nodiscard]] int cmd_serve(const config::Config& cfg, const ServeOptions& opt);

/// `flexctl status` / `flexctl stop`: clients of a running `serve` (exit 2 when none listens).
struct ClientOptions {
  std::string socket = "/run/flexctl/flexctl.sock";  ///< Unix stream socket path
  bool json = false;                                 ///< status: the JSON object, not a line
};
[[nodiscard]] int cmd_status(const ClientOptions& opt);
[[nodiscard]] int cmd_stop(const ClientOptions& opt);

}  // namespace flexctl::app
