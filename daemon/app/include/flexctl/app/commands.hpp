#pragma once

/// @file
/// The `flexctl` subcommands as functions of the effective configuration and their options, so
/// the command line (main.cpp) only parses and tests can call them. Each returns the process
/// exit code of docs/outputs.md (0 success, 2 usage or configuration error, 3 run ended by a
/// fault, 1 internal error) or throws (config::ConfigError / std::invalid_argument -> 2).

#include <optional>
#include <string>
#include <vector>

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

/// What `flexctl sweep` and `flexctl sweep merge` write besides the log.
struct SweepOutputOptions {
  bool json = false;     ///< the sweep's JSON (sweep_json.hpp) on stdout instead of the table
  std::string csv_path;  ///< one row per run to this file; empty = none
  std::string plot_dir;  ///< sweep.json and a figure (tools/plot_sweep.py) here; empty = none
  std::string metric = "damping_ratio_pct";  ///< the figure's y axis, a metric name
  std::string x;  ///< the figure's x axis: a varied key or a metric; empty = the first varied key
};

/// `flexctl sweep`: a grid of simulate runs on several threads (sweep.hpp). Faulted runs are
/// results: the exit code is 0 once every run of the shard has run.
struct SweepOptions {
  std::vector<std::string> vary;            ///< `key=a:b:n` or `key=v1,v2,...` each
  std::vector<std::string> schemes{"all"};  ///< scheme names, or all
  int seeds = 1;                            ///< runs per point
  double duration_s = 20.0;                 ///< simulated time per run [s]
  int jobs = 0;       ///< worker threads; 0 = one per CPU this process may run on
  std::string shard;  ///< "i/n"; empty = SLURM_ARRAY_TASK_ID/COUNT if set, else the whole grid
  SweepOutputOptions output;
};
[[nodiscard]] int cmd_sweep(const config::LoadRequest& base, const SweepOptions& opt);

/// `flexctl sweep merge`: the shards' JSON files joined into the whole sweep's results.
struct SweepMergeOptions {
  std::vector<std::string> files;  ///< the shards' `sweep --json` outputs
  SweepOutputOptions output;
};
[[nodiscard]] int cmd_sweep_merge(const SweepMergeOptions& opt);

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
  bool force = false;         ///< use a model file whose provenance differs in meaning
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
  /// Arm even if the predicted closed loop is unstable or unknown, or the model file's
  /// provenance differs in meaning.
  bool force = false;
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

/// `flexctl web`: the browser view's bridge (web.hpp) until SIGINT/SIGTERM.
struct WebCommandOptions {
  std::string listen = "127.0.0.1:8080";  ///< ADDR:PORT
  std::string socket;      ///< --socket; empty: $FLEXCTL_SOCKET, else kDefaultSocketPath
  std::string assets;      ///< the page's folder; empty: the source tree's, else the installed
  std::string chartjs;     ///< Chart.js folder; empty: web.hpp's kDefaultChartJsDir
  std::string token_file;  ///< empty: web.token in the runtime directory
  std::string runs_dir = "/var/lib/flexctl/runs";  ///< the service's runs/, read-only
  double rate_hz = 50.0;                           ///< the subscription's rate [Hz]
};
[[nodiscard]] int cmd_web(const WebCommandOptions& opt);

}  // namespace flexctl::app
