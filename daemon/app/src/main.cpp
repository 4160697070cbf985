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

#include "flexctl/app/commands.hpp"
#include "flexctl/app/service.hpp"
#include "flexctl/config/config.hpp"
#include "flexctl/mpc/scheme.hpp"
#include "flexctl/runtime/rt.hpp"
#include "flexctl/version.hpp"

namespace {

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

flexctl::config::Config load_config(const GlobalOptions& g) {
  flexctl::config::LoadRequest req;
  req.preset = g.preset;
  req.config_file = g.config_file;
  req.overrides = g.overrides;
  return flexctl::config::load(req);
}

/// The names --scheme accepts: every scheme, and `all` where several can run.
std::vector<std::string> scheme_choices(bool with_all) {
  std::vector<std::string> names(flexctl::mpc::kSchemeNames.begin(),
                                 flexctl::mpc::kSchemeNames.end());
  if (with_all) names.emplace_back("all");
  return names;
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
      "README, \"How close to the paper\", has the details and why the tables differ.");

  flexctl::app::AnalyzeOptions analyze_opt;
  CLI::App* analyze = app.add_subcommand(
      "analyze", "Closed-loop poles and stability of a tuning on the configured plant");
  analyze->add_option("--scheme", analyze_opt.scheme, flexctl::mpc::scheme_name_list())
      ->check(CLI::IsMember(scheme_choices(false)))
      ->default_val("MP");
  analyze->add_flag("--json", analyze_opt.json, "Print one JSON object");
  analyze->add_option("--model", analyze_opt.model_path,
                      "Controllers on the step models of this file (flexctl identify)");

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
                "Arm even if flexctl analyze predicts an unstable closed loop");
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

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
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
    const flexctl::config::Config cfg = load_config(g);
    if (config_show->parsed()) {
      std::cout << flexctl::config::to_yaml(cfg);
      return kExitOk;
    }
    if (model->parsed()) return flexctl::app::cmd_model(cfg, model_opt);
    if (simulate->parsed()) return flexctl::app::cmd_simulate(cfg, sim);
    if (analyze->parsed()) return flexctl::app::cmd_analyze(cfg, analyze_opt);
    if (run->parsed()) return flexctl::app::cmd_run(cfg, run_opt);
    if (identify->parsed()) return flexctl::app::cmd_identify(cfg, id_opt);
    if (safe->parsed()) return flexctl::app::cmd_safe_outputs(cfg);
    if (daq_info->parsed()) return flexctl::app::cmd_daq_info(cfg, daq_info_json);
    if (serve->parsed()) return flexctl::app::cmd_serve(cfg, serve_opt);
    if (status->parsed()) return flexctl::app::cmd_status(client_opt);
    if (stop->parsed()) return flexctl::app::cmd_stop(client_opt);
    if (setpoint->parsed()) return flexctl::app::cmd_setpoint(client_opt);
    spdlog::error("no subcommand ran");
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
