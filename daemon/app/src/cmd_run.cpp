#include <spdlog/spdlog.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "flexctl/app/analyze.hpp"
#include "flexctl/app/commands.hpp"
#include "flexctl/app/json.hpp"
#include "flexctl/app/metrics.hpp"
#include "flexctl/app/rig.hpp"
#include "flexctl/app/run_json.hpp"
#include "flexctl/app/setup.hpp"
#include "flexctl/mpc/units.hpp"
#include "flexctl/runtime/fault_report.hpp"
#include "flexctl/runtime/loop.hpp"
#include "flexctl/runtime/scheme_law.hpp"
#include "flexctl/runtime/supervisor.hpp"

namespace flexctl::app {

namespace {

void print_status_line(const runtime::LiveStatus& s, double duration_s, double k_theta_v_per_rad) {
  std::fprintf(stderr,
               "\r\033[Krun t %8.2f s%s  %-6s theta %7.2f deg  v_m %7.2f V  v_p %7.1f V  "
               "overruns %llu  late max %.0f us",
               s.t_s,
               duration_s > 0 ? (" / " + std::to_string(static_cast<int>(duration_s))).c_str() : "",
               std::string(to_string(s.state)).c_str(),
               mpc::theta_deg_of(s.y[0], k_theta_v_per_rad), s.u_applied[0], s.u_applied[1],
               static_cast<unsigned long long>(s.overruns), s.wake_late_max_us);
}

}  // namespace

int cmd_run(const config::Config& cfg, const RunCommandOptions& opt) {
  const mpc::SchemeKind kind = mpc::parse_scheme(opt.scheme);
  if (opt.duration_s < 0.0) throw std::invalid_argument("--duration must be >= 0 s");

  const hal::BeamModel plant(cfg.plant);
  const double ts = period_s(cfg);
  const mpc::PlantStepModels models = step_models_for(cfg, plant, opt.model_path, opt.force);
  // Before anything touches the DAQ: an unstable tuning is refused (exit 2) unless forced.
  check_stability(cfg, plant, kind, models, opt.force);
  std::unique_ptr<mpc::Scheme> scheme = build_scheme(cfg, kind, models);
  runtime::SchemeLaw law(*scheme);
  Rig rig = open_rig(cfg, plant, true);

  std::filesystem::path out = opt.out_dir;
  bool temporary = false;
  if (out.empty()) {
    char tmpl[] = "/tmp/flexctl-run-XXXXXX";
    if (mkdtemp(tmpl) == nullptr) throw std::runtime_error("cannot create a temporary directory");
    out = tmpl;
    temporary = true;
  }
  std::filesystem::create_directories(out);

  runtime::RunOptions ro = run_options(
      cfg, rig, runtime::LoopMode::kRealTime,
      "flexctl run " + std::string(mpc::to_string(kind)) + " (" + cfg.daq.backend + ", real time)",
      true);
  ro.duration_s = opt.duration_s;
  // The Table 4 metrics of the run, from its records as the telemetry writer takes them.
  std::optional<MetricsAccumulator> metrics_sink;
  if (rig.truth) {
    // Until stopped: room for a minute up front; the tip store grows past it.
    const double expected_s = opt.duration_s > 0 ? opt.duration_s : 60.0;
    const auto expected = static_cast<std::size_t>(std::llround(expected_s / ts)) + 2;
    metrics_sink.emplace(ts, cfg.motion.setpoint_deg, expected);
    ro.records = &*metrics_sink;
  }
  runtime::RtLoop loop(*rig.daq, law, cfg.loop, cfg.supervisor, cfg.telemetry, out, ro);
  loop.arm();
  loop.start();
  spdlog::info(
      "running {} on {} at Ts = {} ms{}; telemetry {}", mpc::to_string(kind), cfg.daq.backend,
      cfg.loop.period_ms,
      opt.duration_s > 0 ? " for " + std::to_string(opt.duration_s) + " s" : " until stopped",
      loop.telemetry_path().string());
  const bool tty = isatty(STDERR_FILENO) == 1;
  while (loop.running()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    if (tty) {
      print_status_line(loop.live_status(), opt.duration_s, cfg.plant.potentiometer.gain_v_per_rad);
    }
  }
  const runtime::LoopExit exit = loop.wait();
  if (tty) std::fprintf(stderr, "\r\033[K");
  const runtime::LoopStats stats = loop.stats();
  if (stats.telemetry_dropped > 0) {
    spdlog::warn("{} telemetry records were dropped (gaps in the sample column)",
                 stats.telemetry_dropped);
  }
  if (!stats.telemetry_error.empty()) spdlog::error("telemetry: {}", stats.telemetry_error);
  if (loop.last_fault()) {
    const runtime::FaultReport& f = *loop.last_fault();
    if (outputs_zeroed(f)) {
      spdlog::error("fault {}; outputs set to 0 V; report {}", describe(f.info),
                    loop.fault_report_path().string());
    } else {
      spdlog::critical(
          "fault {}; writing 0 V failed, the outputs may still be driven: switch the amplifiers "
          "off or run flexctl safe-outputs; report {}",
          describe(f.info), loop.fault_report_path().string());
    }
  }

  std::optional<RunMetrics> metrics;
  if (metrics_sink && loop.stats().cycles > 0) metrics = metrics_sink->finish();
  if (opt.json) {
    JsonWriter j;
    j.begin_object().key("runs").begin_array().begin_object();
    j.key("scheme").value(mpc::to_string(kind)).key("backend").value(cfg.daq.backend);
    if (metrics) write_metrics_json(j, *metrics);
    j.end_object().end_array();
    write_loop_json(j, stats);
    if (!temporary) j.key("telemetry").value(loop.telemetry_path().string());
    j.end_object();
    std::cout << j.str() << "\n";
  } else {
    std::printf(
        "flexctl run %s on %s: %llu cycles, %llu overruns, wake latency p50 %.1f p99 %.1f "
        "max %.1f us, exit %s\n",
        std::string(mpc::to_string(kind)).c_str(), cfg.daq.backend.c_str(),
        static_cast<unsigned long long>(stats.cycles),
        static_cast<unsigned long long>(stats.overruns), stats.wake_latency_us.p50,
        stats.wake_latency_us.p99, stats.wake_latency_us.max, std::string(to_string(exit)).c_str());
    if (metrics) {
      // A run shorter than 15 s has no [14, 15] s window.
      char tip[32] = "-";
      if (metrics->tip_max_14_15_mm) {
        std::snprintf(tip, sizeof tip, "%.4f mm", *metrics->tip_max_14_15_mm);
      }
      std::printf("  tip 14-15 s %s, theta final %.3f deg, |v_m| %.3g V, |v_p| %.3g V\n", tip,
                  metrics->theta_final_deg, metrics->motor_v_peak, metrics->pzt_v_peak);
    }
    if (!temporary) std::printf("  telemetry %s\n", loop.telemetry_path().string().c_str());
  }
  if (temporary && !loop.last_fault()) {
    std::error_code ec;
    std::filesystem::remove_all(out, ec);
  }
  return exit_code(exit);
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
