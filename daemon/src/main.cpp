// flexctl: the command line. Parses, loads the effective configuration and hands over to the
// subcommand functions of commands.hpp. One of the two places that catch (STYLE.md): every
// error becomes a message and an exit code here.

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>
#include <iostream>
#include <stdexcept>
#include <string>
#include <vector>

#include "flexctl/config/config.hpp"
#include "flexctl/daemon/commands.hpp"
#include "flexctl/daemon/version.hpp"

namespace {

using flexctl::daemon::kExitInternal;
using flexctl::daemon::kExitOk;
using flexctl::daemon::kExitUsage;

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
  app.set_version_flag("--version", std::string(flexctl::kVersion) + " (" +
                                        flexctl::kGitRevision + ")");
  app.require_subcommand(1);
  app.fallthrough();
  GlobalOptions g;
  add_global_options(app, g);

  CLI::App* config_cmd = app.add_subcommand("config", "Show the effective configuration");
  config_cmd->require_subcommand(1);
  CLI::App* config_show =
      config_cmd->add_subcommand("show", "Print the effective configuration as YAML");

  flexctl::daemon::SimulateOptions sim;
  CLI::App* simulate = app.add_subcommand(
      "simulate", "Run schemes on the simulated rig faster than real time; report Table 4");
  simulate->add_option("--scheme", sim.scheme, "NC, MC, PC, MP, MIMO or all")
      ->check(CLI::IsMember({"NC", "MC", "PC", "MP", "MIMO", "all"}))
      ->default_val("all");
  simulate->add_option("--duration", sim.duration_s, "Simulated seconds per scheme")
      ->check(CLI::Range(0.01, 3600.0))
      ->default_val(20.0);
  simulate->add_flag("--json", sim.json, "Print one JSON object instead of the table");
  simulate->add_option("--out", sim.out_dir, "Write telemetry CSV and figures to this directory");
  simulate->add_flag("!--no-plots", sim.plots, "With --out, skip the figures");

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
  try {
    const flexctl::config::Config cfg = load_config(g);
    if (config_show->parsed()) {
      std::cout << flexctl::config::to_yaml(cfg);
      return kExitOk;
    }
    if (simulate->parsed()) return flexctl::daemon::cmd_simulate(cfg, sim);
    spdlog::error("no subcommand ran");
    return kExitUsage;
  } catch (const flexctl::config::ConfigError& e) {
    spdlog::error("configuration: {}", e.what());
    return kExitUsage;
  } catch (const std::invalid_argument& e) {
    spdlog::error("{}", e.what());
    return kExitUsage;
  } catch (const std::exception& e) {
    spdlog::error("internal error: {}", e.what());
    return kExitInternal;
  }
}
