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

#include "flexctl/daemon/analyze.hpp"
#include "flexctl/daemon/commands.hpp"
#include "flexctl/daemon/fault_report.hpp"
#include "flexctl/daemon/json.hpp"
#include "flexctl/daemon/loop.hpp"
#include "flexctl/daemon/metrics.hpp"
#include "flexctl/daemon/setup.hpp"
#include "flexctl/daemon/supervisor.hpp"
#include "flexctl/hal/sim_daq.hpp"

namespace flexctl::daemon {

namespace {

/// The truth columns of a sim run's telemetry (theta_deg, tip_mm at Ts, applied voltages),
/// read back for the Table 4 metrics. Rows with NaN truth (hardware) give an empty trace.
TruthTrace read_truth(const std::filesystem::path& csv, double ts) {
  TruthTrace tr;
  tr.dt_s = ts;
  std::ifstream f(csv);
  std::string line;
  std::vector<std::string> header;
  while (std::getline(f, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) cells.push_back(cell);
    if (header.empty()) {
      header = cells;
      continue;
    }
    auto col = [&](const char* name) {
      for (std::size_t i = 0; i < header.size() && i < cells.size(); ++i) {
        if (header[i] == name) return std::strtod(cells[i].c_str(), nullptr);
      }
      return std::numeric_limits<double>::quiet_NaN();
    };
    const double theta = col("theta_deg");
    const double tip = col("tip_mm");
    if (!std::isfinite(theta) || !std::isfinite(tip)) return {};
    tr.push(col("t_s"), theta, tip, col("v_m_v"), col("v_p_v"));
  }
  return tr;
}

void print_status_line(const LiveStatus& s, double duration_s, double k_theta_v_per_rad) {
  std::fprintf(stderr,
               "\r\033[Krun t %8.2f s%s  %-6s theta %7.2f deg  v_m %7.2f V  v_p %7.1f V  "
               "overruns %llu  late max %.0f us",
               s.t_s,
               duration_s > 0 ? (" / " + std::to_string(static_cast<int>(duration_s))).c_str() : "",
               std::string(to_string(s.state)).c_str(),
               s.y[0] / k_theta_v_per_rad * 180.0 / std::numbers::pi, s.u_applied[0],
               s.u_applied[1], static_cast<unsigned long long>(s.overruns), s.wake_late_max_us);
}

}  // namespace

int cmd_run(const config::Config& cfg, const RunCommandOptions& opt) {
  const mpc::SchemeKind kind = mpc::parse_scheme(opt.scheme);
  if (opt.duration_s < 0.0) throw std::invalid_argument("--duration must be >= 0 s");

  const hal::BeamModel plant(cfg.plant);
  const double ts = period_s(cfg);
  const mpc::PlantStepModels models = step_models_for(cfg, plant, opt.model_path);
  // Before anything touches the DAQ: an unstable tuning is refused (exit 2) unless forced.
  check_stability(cfg, plant, kind, models, opt.force);
  std::unique_ptr<mpc::Scheme> scheme = build_scheme(cfg, kind, models);
  std::unique_ptr<hal::Daq> daq = make_daq(cfg, plant, true);

  std::filesystem::path out = opt.out_dir;
  bool temporary = false;
  if (out.empty()) {
    char tmpl[] = "/tmp/flexctl-run-XXXXXX";
    if (mkdtemp(tmpl) == nullptr) throw std::runtime_error("cannot create a temporary directory");
    out = tmpl;
    temporary = true;
  }
  std::filesystem::create_directories(out);

  RunOptions ro;
  ro.mode = LoopMode::kRealTime;
  ro.duration_s = opt.duration_s;
  ro.sensors = sensor_context(cfg);
  ro.sim = dynamic_cast<const hal::SimDaq*>(daq.get());
  ro.telemetry.title =
      "flexctl run " + std::string(mpc::to_string(kind)) + " (" + cfg.daq.backend + ", real time)";
  ro.telemetry.theta_is_truth = ro.sim != nullptr;
  ro.telemetry.config_summary = "preset " + cfg.preset + ", rig " + cfg.rig_name + ", setpoint " +
                                std::to_string(cfg.motion.setpoint_deg) + " deg";
  RtLoop loop(*daq, *scheme, cfg.loop, cfg.supervisor, cfg.telemetry, out, ro);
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
  const LoopExit exit = loop.wait();
  if (tty) std::fprintf(stderr, "\r\033[K");
  const LoopStats stats = loop.stats();
  if (stats.telemetry_dropped > 0) {
    spdlog::warn("{} telemetry records were dropped (gaps in the sample column)",
                 stats.telemetry_dropped);
  }
  if (!stats.telemetry_error.empty()) spdlog::error("telemetry: {}", stats.telemetry_error);
  if (loop.last_fault()) {
    const FaultReport& f = *loop.last_fault();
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
  if (ro.sim != nullptr) {
    const TruthTrace tr = read_truth(loop.telemetry_path(), ts);
    if (!tr.t_s.empty()) metrics = compute_metrics(tr, cfg.motion.setpoint_deg);
  }
  if (opt.json) {
    JsonWriter j;
    j.begin_object().key("runs").begin_array().begin_object();
    j.key("scheme").value(mpc::to_string(kind)).key("backend").value(cfg.daq.backend);
    if (metrics) {
      auto opt_value = [&](const char* k, const std::optional<double>& v) {
        j.key(k);
        if (v) {
          j.value(*v);
        } else {
          j.null();
        }
      };
      opt_value("tip_max_14_15_mm", metrics->tip_max_14_15_mm);
      opt_value("tip_max_after_rotation_mm", metrics->tip_max_after_rotation_mm);
      opt_value("damping_ratio_pct", metrics->damping_ratio_pct);
      j.key("theta_final_deg").value(metrics->theta_final_deg);
      opt_value("rotation_time_s", metrics->rotation_time_s);
      j.key("motor_v_peak").value(metrics->motor_v_peak);
      j.key("pzt_v_peak").value(metrics->pzt_v_peak);
    }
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
  std::unique_ptr<hal::Daq> daq = make_daq(cfg, plant, false);
  const hal::IoStatus s = daq->make_safe();
  if (s != hal::IoStatus::kOk) {
    spdlog::error("writing 0 V failed: {}", hal::to_string(s));
    return kExitFault;
  }
  spdlog::info("0 V written to every output ({})", cfg.daq.backend);
  return kExitOk;
}

}  // namespace flexctl::daemon
