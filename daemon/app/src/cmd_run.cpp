#include <spdlog/spdlog.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <stdexcept>
#include <thread>

#include "flexctl/app/client.hpp"
#include "flexctl/app/client_job.hpp"
#include "flexctl/app/commands.hpp"
#include "flexctl/app/daq_lock.hpp"
#include "flexctl/app/json.hpp"
#include "flexctl/app/progress.hpp"
#include "flexctl/app/rig.hpp"
#include "flexctl/app/run_dir.hpp"
#include "flexctl/app/run_report.hpp"
#include "flexctl/app/scheme_run.hpp"
#include "flexctl/app/setup.hpp"
#include "flexctl/config/setpoint.hpp"
#include "flexctl/mpc/text.hpp"
#include "flexctl/runtime/fault_report.hpp"

namespace flexctl::app {

namespace {

/// Prints a finished run as `run` does, whether it ran here or on the service; returns its exit
/// code.
int print_report(const RunReport& r, bool json) {
  if (r.loop.telemetry_dropped > 0) {
    spdlog::warn("{} telemetry records were dropped (gaps in the sample column)",
                 r.loop.telemetry_dropped);
  }
  if (!r.loop.telemetry_error.empty()) spdlog::error("telemetry: {}", r.loop.telemetry_error);
  if (!r.fault.empty()) {
    const std::string report = (std::filesystem::path(r.run_dir) / kFaultReportFile).string();
    if (r.outputs_zeroed) {
      spdlog::error("fault {}; outputs set to 0 V; report {}", r.fault, report);
    } else {
      spdlog::critical(
          "fault {}; writing 0 V failed, the outputs may still be driven: switch the amplifiers "
          "off or run flexctl safe-outputs; report {}",
          r.fault, report);
    }
  }
  if (json) {
    std::cout << run_report_json(r) << "\n";
  } else {
    std::fputs(format_run_report(r).c_str(), stdout);
  }
  return r.exit_code;
}

/// Things the service decides for itself, refused with --socket rather than silently ignored.
void refuse_local_only(const RunCommandOptions& opt) {
  if (opt.config.given) {
    throw std::invalid_argument(
        "with --socket the service's configuration applies: --preset, --config, --set and "
        "--backend go to flexctl serve, not to run");
  }
  if (!opt.out_dir.empty() || opt.overwrite) {
    throw std::invalid_argument(
        "with --socket the run's data goes to the service's state directory (the answer names "
        "the run directory); --out and --overwrite are for local runs");
  }
}

int run_on_service(const std::string& socket, const RunCommandOptions& opt) {
  refuse_local_only(opt);
  JsonWriter req;
  req.begin_object().key("cmd").value("run").key("scheme").value(opt.scheme);
  if (opt.setpoint_deg) req.key("setpoint_deg").value(*opt.setpoint_deg);
  req.key("duration_s").value(opt.duration_s);
  if (!opt.model_path.empty()) req.key("model").value(opt.model_path);
  if (opt.force) req.key("force").value(true);
  req.end_object();
  const JsonValue last = run_served_job(socket, req.str());
  const JsonValue* report = last.find("report");
  if (report == nullptr) throw std::runtime_error("the service's last_run carries no report");
  return print_report(run_report_from_json(*report), opt.json);
}

int run_locally(const config::Config& base, const RunCommandOptions& opt) {
  const mpc::SchemeKind kind = mpc::parse_scheme(opt.scheme);
  if (opt.duration_s < 0.0) throw std::invalid_argument("--duration must be >= 0 s");
  if (opt.model_path == "latest") {
    throw std::invalid_argument(
        "--model latest names the service's newest model: add --socket, or give a file");
  }
  config::Config cfg = base;
  if (opt.setpoint_deg) {
    cfg.motion.setpoint_deg = *opt.setpoint_deg;
    const config::SetpointCheck check = config::check_setpoint(cfg, *opt.setpoint_deg);
    if (!check.ok()) {
      throw std::invalid_argument("--setpoint " + text::num(*opt.setpoint_deg) + " deg " +
                                  (check.beyond_theta_limit
                                       ? "is not within supervisor.theta_limit_deg " +
                                             text::num(cfg.supervisor.theta_limit_deg)
                                       : "is outside controller.constraints " +
                                             text::num(cfg.controller.constraints.theta_min_deg) +
                                             ".." +
                                             text::num(cfg.controller.constraints.theta_max_deg)));
    }
  }
  // Everything that can be refused is refused before the DAQ is touched.
  if (!opt.out_dir.empty()) prepare_out_dir(opt.out_dir, opt.overwrite);
  const DaqLock lock(cfg, "", false);
  const hal::BeamModel plant(cfg.plant);
  const ModelChoice models = choose_models(cfg, plant, opt.model_path);
  Rig rig = open_rig(cfg, plant, true);
  const std::filesystem::path dir = opt.out_dir.empty() ? new_run_dir(kDefaultRunsDir, opt.scheme)
                                                        : std::filesystem::path(opt.out_dir);
  SchemeRun run(cfg, plant, rig, models, dir,
                SchemeRunSpec{.scheme = kind, .duration_s = opt.duration_s, .force = opt.force});
  run.start();
  spdlog::info("running {} on {} at Ts = {} ms{}; run directory {}", opt.scheme, cfg.daq.backend,
               cfg.loop.period_ms,
               opt.duration_s > 0 ? " for " + text::num(opt.duration_s) + " s" : " until stopped",
               dir.string());
  const bool tty = isatty(STDERR_FILENO) == 1;
  while (run.running()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    if (tty) {
      Progress p = progress_of(run.loop().live_status(), cfg.plant.potentiometer.gain_v_per_rad);
      p.name = opt.scheme;
      p.duration_s = opt.duration_s;
      std::fputs(format_progress(p).c_str(), stderr);
    }
  }
  if (tty) std::fputs(clear_progress(), stderr);
  return print_report(run.finish(), opt.json);
}

}  // namespace

int cmd_run(const config::Config& cfg, const RunCommandOptions& opt) {
  const std::string socket = socket_path_from(opt.socket, "");
  if (!socket.empty()) return run_on_service(socket, opt);
  return run_locally(cfg, opt);
}

int cmd_safe_outputs(const config::Config& cfg) {
  const hal::BeamModel plant(cfg.plant);
  const Rig rig = open_rig(cfg, plant, false);
  const hal::IoStatus s = rig.daq->make_safe();
  if (s != hal::IoStatus::kOk) {
    spdlog::error("writing 0 V failed: {}", hal::to_string(s));
    return kExitFault;
  }
  spdlog::info("0 V written to every output ({})", cfg.daq.backend);
  return kExitOk;
}

}  // namespace flexctl::app
