#pragma once

/// @file
/// The `flexctl` subcommands as functions of the effective configuration and their options, so
/// the command line (main.cpp) only parses and tests can call them. Each returns the process
/// exit code of docs/outputs.md (0 success, 2 usage or configuration error, 3 run ended by a
/// fault, 1 internal error) or throws (config::ConfigError / std::invalid_argument -> 2).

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
  bool json = false;          ///< the JSON of docs/outputs.md instead of text
  std::string model_path;     ///< controllers on this model file's step models; empty = exact
};
[[nodiscard]] int cmd_analyze(const config::Config& cfg, const AnalyzeOptions& opt);

/// How a command that can run on the service was given its configuration: with --socket the
/// service's own configuration applies, so --preset, --config, --set and --backend are refused.
struct ConfigSource {
  bool given = false;  ///< --preset, --config, --set or --backend was given
};

/// `flexctl run`: a scheme in real time on the configured backend, locally or (with --socket)
/// as a job of the service.
struct RunCommandOptions {
  std::string scheme = "MP";  ///< a name of mpc::kSchemeNames
  std::string backend;        ///< sim or comedi; main() turns it into a daq.backend override
  double duration_s = 0.0;    ///< [s]; 0 = until SIGINT / SIGTERM or a fault
  std::optional<double> setpoint_deg;  ///< --setpoint [deg]; empty: motion.setpoint_deg
  bool json = false;                   ///< one JSON object (docs/outputs.md) instead of the lines
  /// The run directory; empty: ./flexctl-runs/<UTC time>-<scheme>/ (the service: its own).
  std::string out_dir;
  bool overwrite = false;  ///< accept a non-empty --out, replacing the run files in it
  bool force = false;      ///< arm even if the predicted closed loop is unstable
  std::string model_path;  ///< model file (step_models_for); `latest` and names: the service's
  std::string socket;      ///< --socket; empty: $FLEXCTL_SOCKET, else run locally
  ConfigSource config;
};
[[nodiscard]] int cmd_run(const config::Config& cfg, const RunCommandOptions& opt);

/// `flexctl identify`: the step-test plan through the loop, estimation, the model file, locally
/// or (with --socket) as a job of the service.
/// Exit codes: 0 model written (or stopped on request: no model), 3 aborted by a fault (travel
/// limit...; outputs at 0 V, no model), 2 bad configuration or output path, or data from which
/// no model can be estimated.
struct IdentifyOptions {
  std::string backend;     ///< sim or comedi; main() turns it into a daq.backend override
  std::string out;         ///< also write the model file here; empty: the run directory's only
  std::string run_dir;     ///< the run directory; empty: ./flexctl-runs/<UTC time>-identify/
  bool overwrite = false;  ///< accept a non-empty --run-dir
  bool real_time = false;  ///< sim: pace the plan at Ts (comedi always does)
  std::string plot_dir;    ///< write identified (and on sim exact) step responses + figure here
  bool json = false;       ///< one JSON object instead of the table
  std::string socket;      ///< --socket; empty: $FLEXCTL_SOCKET, else identify locally
  ConfigSource config;
};
[[nodiscard]] int cmd_identify(const config::Config& cfg, const IdentifyOptions& opt);

/// `flexctl safe-outputs`: 0 V on every output from a fresh process (ExecStopPost).
[[nodiscard]] int cmd_safe_outputs(const config::Config& cfg);

/// `flexctl daq-info`: driver, board, subdevices, ranges and calibration of the Comedi device,
/// or what the simulated DAQ models.
[[nodiscard]] int cmd_daq_info(const config::Config& cfg, bool json);

/// `flexctl serve`: hold the DAQ and serve the control socket (service.hpp) until SIGTERM.
struct ServeOptions {
  std::string socket = "/run/flexctl/flexctl.sock";  ///< Unix stream socket path
  std::string backend;    ///< sim or comedi; main() turns it into a daq.backend override
  std::string state_dir;  ///< runs/ and models/; empty = $STATE_DIRECTORY (systemd's)
};
[[nodiscard]] int cmd_serve(const config::Config& cfg, const ServeOptions& opt);

/// `flexctl status` / `stop` / `setpoint`: clients of a running `serve` (exit 2 when none
/// listens).
struct ClientOptions {
  std::string socket;         ///< --socket; empty: $FLEXCTL_SOCKET, else kDefaultSocketPath
  bool json = false;          ///< the JSON answer, not a line for people
  double setpoint_deg = 0.0;  ///< setpoint: the new setpoint [deg]
};
[[nodiscard]] int cmd_status(const ClientOptions& opt);
[[nodiscard]] int cmd_stop(const ClientOptions& opt);
[[nodiscard]] int cmd_setpoint(const ClientOptions& opt);

}  // namespace flexctl::app
