// flexctl: the command line. Parses, loads the effective configuration and hands over to the
// subcommand functions of commands.hpp. One of the two places that catch (docs/architecture.md):
// every error becomes a message and an exit code here.

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>
#include <iostream>
#include <stdexcept>
#include <string>
#include <vector>

#include "flexctl/app/client.hpp"
#include "flexctl/app/commands.hpp"
#include "flexctl/app/metrics.hpp"
#include "flexctl/app/service.hpp"
#include "flexctl/config/config.hpp"
#include "flexctl/mpc/scheme.hpp"
#include "flexctl/runtime/rt.hpp"
#include "flexctl/version.hpp"

namespace {

/// The first word of the command line where a command belongs, when it names none: CLI11 only
/// says that a command is required. Values of the top-level options are skipped.
const std::string* unknown_command(const CLI::App& app, int argc, char** argv) {
  static std::string word;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--preset" || a == "--config" || a == "--set" || a == "--log-level") {
      ++i;
      continue;
    }
    if (a.empty() || a[0] == '-') continue;
    for (const CLI::App* sub : app.get_subcommands([](const CLI::App*) { return true; })) {
      if (sub->get_name() == a) return nullptr;
    }
    word = a;
    return &word;
  }
  return nullptr;
}

std::string command_list(const CLI::App& app) {
  std::string names;
  for (const CLI::App* sub : app.get_subcommands([](const CLI::App*) { return true; })) {
    names += (names.empty() ? "" : ", ") + sub->get_name();
  }
  return names;
}

using flexctl::app::kExitInternal;
using flexctl::app::kExitOk;
using flexctl::app::kExitUsage;

struct GlobalOptions {
  std::string preset;
  std::string config_file;
  std::vector<std::string> overrides;
  std::string log_level = "info";
};

void setup_logging(const std::string& level) {
  auto logger = spdlog::stderr_color_mt("flexctl");
  logger->set_pattern("%^[%l]%$ %v");
  spdlog::set_default_logger(logger);
  spdlog::set_level(spdlog::level::from_str(level));
}

flexctl::config::LoadRequest load_request(const GlobalOptions& g) {
  flexctl::config::LoadRequest req;
  req.preset = g.preset;
  req.config_file = g.config_file;
  req.overrides = g.overrides;
  return req;
}

/// The names --scheme accepts: every scheme, and `all` where several can run.
std::vector<std::string> scheme_choices(bool with_all) {
  std::vector<std::string> names(flexctl::mpc::kSchemeNames.begin(),
                                 flexctl::mpc::kSchemeNames.end());
  if (with_all) names.emplace_back("all");
  return names;
}

/// The output options of `sweep` and `sweep merge`.
void add_sweep_output_options(CLI::App& cmd, flexctl::app::SweepOutputOptions& o) {
  std::vector<std::string> metrics;
  for (const flexctl::app::MetricField& f : flexctl::app::kMetricFields) {
    metrics.emplace_back(f.name);
  }
  cmd.add_flag("--json", o.json, "Print the results as one JSON object instead of the table");
  cmd.add_option("--csv", o.csv_path, "Write one row per run to this CSV file");
  CLI::Option* plot =
      cmd.add_option("--plot", o.plot_dir,
                     "Write sweep.json and a figure of --metric against --x, one line per scheme, "
                     "error bars +-1 std over the seeds, to this directory");
  cmd.add_option("--metric", o.metric, "The figure's y axis")
      ->check(CLI::IsMember(metrics))
      ->default_val(o.metric);
  cmd.add_option("--x", o.x,
                 "The figure's x axis: a varied key or a metric (default: the first --vary key)")
      ->needs(plot);
}

/// Global options go on the app and every subcommand, so they work before or after it.
void add_global_options(CLI::App& app, GlobalOptions& g) {
  app.add_option("--preset", g.preset, "Built-in preset: lab-rig (default) or paper-simulation");
  app.add_option("--config", g.config_file, "YAML rig file (may be partial; see config show)");
  app.add_option("--set", g.overrides, "Override one key: --set key.path=value (repeatable)")
      ->take_all()
      ->allow_extra_args(false);
  app.add_option("--log-level", g.log_level, "trace, debug, info, warn, error, critical, off")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "critical", "off"}));
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"flexctl: predictive vibration control of a flexible one-link manipulator"};
  app.set_version_flag("--version",
                       std::string(flexctl::kVersion) + " (" + flexctl::kGitRevision + ")");
  app.require_subcommand(1);
  app.fallthrough();
  GlobalOptions g;
  add_global_options(app, g);

  CLI::App* config_cmd = app.add_subcommand("config", "Show the effective configuration");
  config_cmd->require_subcommand(1);
  CLI::App* config_show =
      config_cmd->add_subcommand("show", "Print the effective configuration as YAML");

  flexctl::app::ModelOptions model_opt;
  CLI::App* model = app.add_subcommand(
      "model", "The plant: modal frequencies, poles, PZT and sensor coefficients, static gains");
  model->add_flag("--json", model_opt.json, "Print one JSON object");
  model->add_option("--out", model_opt.out_dir,
                    "Write the open-loop step responses (CSV and figure) to this directory");
  model
      ->add_option("--step-duration", model_opt.step_duration_s,
                   "Length of the written step responses [s]")
      ->check(CLI::Range(0.01, 600.0));
  model->add_flag("!--no-plots", model_opt.plots, "With --out, skip the figure");

  flexctl::app::SimulateOptions sim;
  CLI::App* simulate = app.add_subcommand(
      "simulate", "Run schemes on the simulated rig faster than real time; report Table 4");
  simulate->add_option("--scheme", sim.scheme, flexctl::mpc::scheme_name_list() + ", or all")
      ->check(CLI::IsMember(scheme_choices(true)))
      ->default_val("all");
  simulate->add_option("--duration", sim.duration_s, "Simulated seconds per scheme")
      ->check(CLI::Range(0.01, 3600.0))
      ->default_val(20.0);
  simulate->add_flag("--json", sim.json, "Print one JSON object instead of the table");
  simulate->add_option("--out", sim.out_dir, "Write telemetry CSV and figures to this directory");
  simulate->add_flag("!--no-plots", sim.plots, "With --out, skip the figures");
  simulate->add_option("--model", sim.model_path,
                       "Control with the step models of this file (flexctl identify)");
  simulate->add_flag("--force", sim.force,
                     "Use --model even if it was identified with a sensor, gains or ranges that "
                     "differ from the configuration");
  simulate->footer(
      "Metrics, from the plant's true tip deflection w(L) and joint angle on the sub-step grid;\n"
      "null ('-') where the run does not define them. Beside them the paper's table of the\n"
      "preset's setting: Table 4 (simulation) for paper-simulation, Table 5 (experiment) for\n"
      "lab-rig.\n"
      "  tip_max_14_15_mm           max |w(L)| over [14 s, 15 s]; null for a run under 15 s\n"
      "  tip_max_after_rotation_mm  max |w(L)| over [t98, 15 s]; null without t98 or under 15 s\n"
      "  damping_ratio_pct          damping of the first vibration mode within 15 s: log\n"
      "                             decrement of the tip low-passed by a zero-phase 8th-order\n"
      "                             Butterworth at 5 Hz (10 Hz mode left at 1.5e-5), from the\n"
      "                             largest extremum on, over successive half cycles slower than\n"
      "                             0.1 s, above 1e-4 of the largest and above a noise floor\n"
      "                             where the window ends in one; null under three full cycles\n"
      "                             (e.g. an overdamped first mode)\n"
      "  theta_final_deg            mean joint angle over the last second of the run\n"
      "  rotation_time_s            t98: the first instant from which theta stays at or beyond\n"
      "                             98 % of the setpoint to the end of the run; else null\n"
      "  motor_v_peak, pzt_v_peak   max |v_m|, |v_p| at the actuators over the run\n"
      "  mean_angular_velocity_deg_s  0.8 setpoint / (t90 - t10), t10 and t90 the first\n"
      "                             instants theta reaches 10 % and 90 % of the setpoint\n"
      "                             (interpolated); null if it never reaches 90 %\n"
      "README, \"How close to the paper\", has the details and why the tables differ.");

  flexctl::app::SweepOptions sweep_opt;
  CLI::App* sweep = app.add_subcommand(
      "sweep", "Run a grid of simulations on every core; shards for a cluster; merge");
  sweep
      ->add_option("--vary", sweep_opt.vary,
                   "key.path=a:b:n (n values from a to b) or key.path=v1,v2,... (repeatable; "
                   "the grid is the product)")
      ->allow_extra_args(false);
  sweep->add_option("--scheme", sweep_opt.schemes, flexctl::mpc::scheme_name_list() + ", or all")
      ->delimiter(',')
      ->check(CLI::IsMember(scheme_choices(true)))
      ->default_str("all");
  sweep->add_option("--seeds", sweep_opt.seeds, "Runs per point, noise seeds sim.seed + 0, 1, ...")
      ->check(CLI::Range(1, 10000))
      ->default_val(1);
  sweep->add_option("--duration", sweep_opt.duration_s, "Simulated seconds per run")
      ->check(CLI::Range(0.01, 3600.0))
      ->default_val(20.0);
  sweep->add_option("--jobs", sweep_opt.jobs, "Worker threads (default: every available core)")
      ->check(CLI::Range(1, 4096));
  sweep->add_option("--shard", sweep_opt.shard,
                    "i/n: run the i-th of n disjoint slices (default: SLURM_ARRAY_TASK_ID / "
                    "SLURM_ARRAY_TASK_COUNT when set)");
  add_sweep_output_options(*sweep, sweep_opt.output);
  sweep->footer(
      "Points are the product of the --vary values (the first key slowest) times the schemes;\n"
      "each runs --seeds times with sim.seed + 0, 1, ... (the same noise at every point and\n"
      "scheme), as `flexctl simulate --set sim.seed=...` would run it. Every point's\n"
      "configuration and scheme are checked before the first run. A run that faults (or whose\n"
      "setup is refused) is a result: its status says so and its metrics are null. Exit code 0\n"
      "once every run has run. Metrics: see `flexctl simulate --help`.");
  flexctl::app::SweepMergeOptions merge_opt;
  CLI::App* sweep_merge = sweep->add_subcommand(
      "merge", "Join the JSON of a sweep's shards: the whole sweep's results, byte for byte");
  sweep_merge->add_option("files", merge_opt.files, "The shards' `sweep --json` outputs")
      ->required();
  add_sweep_output_options(*sweep_merge, merge_opt.output);
  sweep_merge->footer(
      "The files must be the slices of one sweep (--shard i/n or a Slurm job array): the same\n"
      "header, the same n, every slice once, each file exactly its slice's runs. The result is\n"
      "the unsharded run's, byte for byte. A missing, repeated, truncated or foreign file exits\n"
      "with code 2 and is named.");

  flexctl::app::AnalyzeOptions analyze_opt;
  CLI::App* analyze = app.add_subcommand(
      "analyze", "Closed-loop poles and stability of a tuning on the configured plant");
  analyze->add_option("--scheme", analyze_opt.scheme, flexctl::mpc::scheme_name_list())
      ->check(CLI::IsMember(scheme_choices(false)))
      ->default_val("MP");
  analyze->add_flag("--json", analyze_opt.json, "Print one JSON object");
  analyze->add_option("--model", analyze_opt.model_path,
                      "Controllers on the step models of this file (flexctl identify)");
  analyze->add_flag("--force", analyze_opt.force,
                    "Use --model even if it was identified with a sensor, gains or ranges that "
                    "differ from the configuration");

  flexctl::app::RunCommandOptions run_opt;
  CLI::App* run = app.add_subcommand(
      "run", "Control in real time (SCHED_FIFO loop) on the configured DAQ backend");
  run->add_option("--scheme", run_opt.scheme, flexctl::mpc::scheme_name_list())
      ->check(CLI::IsMember(scheme_choices(false)))
      ->default_val("MP");
  run->add_option("--backend", run_opt.backend, "sim or comedi (default: daq.backend)")
      ->check(CLI::IsMember({"sim", "comedi"}));
  run->add_option("--duration", run_opt.duration_s, "Seconds to run (default: until stopped)")
      ->check(CLI::Range(0.0, 1e7));
  run->add_option("--setpoint", run_opt.setpoint_deg,
                  "Joint-angle setpoint [deg] (default: motion.setpoint_deg)");
  run->add_flag("--json", run_opt.json, "Print one JSON object with the loop statistics");
  run->add_option("--out", run_opt.out_dir,
                  "The run directory (default: ./flexctl-runs/<UTC time>-<scheme>/)");
  run->add_flag("--overwrite", run_opt.overwrite,
                "Accept a non-empty --out, replacing the run files in it");
  run->add_flag("--force", run_opt.force,
                "Arm even if flexctl analyze predicts an unstable or unknown closed loop, or "
                "--model was identified with a sensor, gains or ranges that differ");
  run->add_option("--model", run_opt.model_path,
                  "Control with the step models of this file (flexctl identify); with "
                  "--socket also 'latest' or a name in the service's models/");
  run->add_option("--socket", run_opt.socket,
                  "Run as a job of the flexctl serve listening here (or $FLEXCTL_SOCKET)");

  flexctl::app::IdentifyOptions id_opt;
  CLI::App* identify = app.add_subcommand(
      "identify", "Play the step-test plan (identification.*) and write the step-model file");
  identify->add_option("--backend", id_opt.backend, "sim or comedi (default: daq.backend)")
      ->check(CLI::IsMember({"sim", "comedi"}));
  identify->add_option("--out", id_opt.out,
                       "Also write the model file here (it always goes to the run directory)");
  identify->add_option("--run-dir", id_opt.run_dir,
                       "The run directory (default: ./flexctl-runs/<UTC time>-identify/)");
  identify->add_flag("--overwrite", id_opt.overwrite,
                     "Accept a non-empty --run-dir, replacing the run files in it");
  identify->add_option("--socket", id_opt.socket,
                       "Identify as a job of the flexctl serve listening here (or "
                       "$FLEXCTL_SOCKET); the model goes to its state directory");
  identify->add_flag("--real-time", id_opt.real_time,
                     "On sim, pace the plan at the loop period (comedi always does)");
  identify->add_option("--plot", id_opt.plot_dir,
                       "Write identified (on sim also exact) step responses and a figure here");
  identify->add_flag("--json", id_opt.json, "Print one JSON object instead of the table");

  std::string safe_backend;
  CLI::App* safe = app.add_subcommand(
      "safe-outputs", "Write 0 V to every output from a fresh process (ExecStopPost)");
  safe->add_option("--backend", safe_backend, "sim or comedi (default: daq.backend)")
      ->check(CLI::IsMember({"sim", "comedi"}));

  bool daq_info_json = false;
  CLI::App* daq_info = app.add_subcommand(
      "daq-info", "Driver, board, subdevices, channels, ranges and calibration of the DAQ");
  daq_info->add_flag("--json", daq_info_json, "Print one JSON object");

  // Service: serve (the daemon) and its clients status / stop / setpoint.
  flexctl::app::ServeOptions serve_opt;
  CLI::App* serve = app.add_subcommand(
      "serve", "Hold the DAQ and run commands from the control socket (systemd service)");
  serve->add_option("--socket", serve_opt.socket, "Unix socket path")
      ->default_val(serve_opt.socket);
  serve->add_option("--backend", serve_opt.backend, "sim or comedi (default: daq.backend)")
      ->check(CLI::IsMember({"sim", "comedi"}));
  serve->add_option("--state-dir", serve_opt.state_dir,
                    "Directory of runs/ and models/ (default: $STATE_DIRECTORY)");
  flexctl::app::ClientOptions client_opt;
  const std::string socket_help = std::string("Unix socket path (default: $FLEXCTL_SOCKET, else ") +
                                  flexctl::app::kDefaultSocketPath + ")";
  CLI::App* status = app.add_subcommand("status", "Ask the running flexctl serve for its state");
  status->add_option("--socket", client_opt.socket, socket_help);
  status->add_flag("--json", client_opt.json, "Print the JSON status object");
  CLI::App* stop = app.add_subcommand("stop", "Stop the job of flexctl serve (outputs to 0 V)");
  stop->add_option("--socket", client_opt.socket, socket_help);
  CLI::App* setpoint = app.add_subcommand(
      "setpoint", "Change the setpoint of the running scheme at its next sample");
  setpoint->add_option("deg", client_opt.setpoint_deg, "The new joint-angle setpoint [deg]")
      ->required();
  setpoint->add_option("--socket", client_opt.socket, socket_help);
  setpoint->add_flag("--json", client_opt.json, "Print the JSON answer");

  flexctl::app::WebCommandOptions web_opt;
  CLI::App* web = app.add_subcommand(
      "web", "Serve the live view of the rig to a browser (a bridge to flexctl serve's socket)");
  web->add_option("--listen", web_opt.listen, "ADDR:PORT to listen on")
      ->default_val(web_opt.listen);
  web->add_option("--socket", web_opt.socket, socket_help);
  web->add_option("--assets", web_opt.assets,
                  "Folder of the page (default: the source tree's web/, else the installed one)");
  web->add_option("--chartjs", web_opt.chartjs,
                  "Folder of chart.min.js (default: /usr/share/javascript/chart.js)");
  web->add_option("--token-file", web_opt.token_file,
                  "Where to write the control token (default: $FLEXCTL_RUNTIME_DIR/web.token)");
  web->add_option("--runs-dir", web_opt.runs_dir,
                  "The service's runs/ to list and serve, read-only")
      ->default_val(web_opt.runs_dir);
  web->add_option("--rate", web_opt.rate_hz, "Events a second from the service [Hz]")
      ->check(CLI::Range(1.0, 100.0))
      ->default_val(web_opt.rate_hz);

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    if (const std::string* word = unknown_command(app, argc, argv)) {
      std::fprintf(stderr, "flexctl: unknown command '%s'; the commands are: %s\n", word->c_str(),
                   command_list(app).c_str());
      return kExitUsage;
    }
    app.exit(e);
    return kExitUsage;
  }

  setup_logging(g.log_level);
  // With --socket, run and identify are jobs of the service, under its configuration.
  const bool config_given = !g.preset.empty() || !g.config_file.empty() || !g.overrides.empty();
  run_opt.config.given = config_given || !run_opt.backend.empty();
  id_opt.config.given = config_given || !id_opt.backend.empty();
  // --backend is a configuration override like any --set, so it is validated with the rest
  // (e.g. daq.ideal with comedi) and comes last.
  for (const std::string* b :
       {&run_opt.backend, &safe_backend, &serve_opt.backend, &id_opt.backend}) {
    if (!b->empty()) g.overrides.push_back("daq.backend=" + *b);
  }
  try {
    const flexctl::config::Config cfg = flexctl::config::load(load_request(g));
    if (config_show->parsed()) {
      std::cout << flexctl::config::to_yaml(cfg);
      return kExitOk;
    }
    if (model->parsed()) return flexctl::app::cmd_model(cfg, model_opt);
    if (simulate->parsed()) return flexctl::app::cmd_simulate(cfg, sim);
    if (sweep_merge->parsed()) {
      // Options of sweep itself reach merge only through fallthrough: they would be ignored.
      for (const CLI::Option* o : sweep->get_options()) {
        if (o->count() > 0 && o->get_name() != "--help") {
          throw std::invalid_argument("sweep merge: " + o->get_name() +
                                      " belongs to sweep, not to merge");
        }
      }
      return flexctl::app::cmd_sweep_merge(merge_opt);
    }
    if (sweep->parsed()) return flexctl::app::cmd_sweep(load_request(g), sweep_opt);
    if (analyze->parsed()) return flexctl::app::cmd_analyze(cfg, analyze_opt);
    if (run->parsed()) return flexctl::app::cmd_run(cfg, run_opt);
    if (identify->parsed()) return flexctl::app::cmd_identify(cfg, id_opt);
    if (safe->parsed()) return flexctl::app::cmd_safe_outputs(cfg);
    if (daq_info->parsed()) return flexctl::app::cmd_daq_info(cfg, daq_info_json);
    if (serve->parsed()) return flexctl::app::cmd_serve(cfg, serve_opt);
    if (status->parsed()) return flexctl::app::cmd_status(client_opt);
    if (stop->parsed()) return flexctl::app::cmd_stop(client_opt);
    if (setpoint->parsed()) return flexctl::app::cmd_setpoint(client_opt);
    if (web->parsed()) return flexctl::app::cmd_web(web_opt);
    spdlog::error("no subcommand ran");
    return kExitUsage;
  } catch (const flexctl::app::ServiceError& e) {
    if (e.code() == "internal") {
      spdlog::error("internal error in the service: {}", e.what());
      return kExitInternal;
    }
    spdlog::error("the service refused: {} ({})", e.what(), e.code());
    return kExitUsage;
  } catch (const flexctl::app::NoDaemonError& e) {
    spdlog::error("{}", e.what());
    return kExitUsage;
  } catch (const flexctl::config::ConfigError& e) {
    spdlog::error("configuration: {}", e.what());
    return kExitUsage;
  } catch (const std::invalid_argument& e) {
    spdlog::error("{}", e.what());
    return kExitUsage;
  } catch (const flexctl::runtime::rt::RtPolicyError& e) {
    spdlog::error("real-time policy: {}", e.what());
    return kExitUsage;
  } catch (const std::exception& e) {
    spdlog::error("internal error: {}", e.what());
    return kExitInternal;
  }
}
