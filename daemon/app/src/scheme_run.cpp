#include "flexctl/app/scheme_run.hpp"

#include <spdlog/spdlog.h>

#include <cmath>
#include <fstream>
#include <stdexcept>
#include <utility>

#include "flexctl/app/analyze.hpp"
#include "flexctl/app/setup.hpp"
#include "flexctl/runtime/fault_report.hpp"
#include "flexctl/runtime/telemetry.hpp"

namespace flexctl::app {

namespace {

/// The `checksum:` value of a model file (the reader has checked it), for run.json.
std::string model_checksum(const std::string& path) {
  std::ifstream f(path);
  std::string line;
  while (std::getline(f, line)) {
    if (line.rfind("checksum:", 0) != 0) continue;
    std::string v = line.substr(9);
    v.erase(0, v.find_first_not_of(" \""));
    v.erase(v.find_last_not_of(" \"") + 1);
    return v;
  }
  return {};
}

}  // namespace

ModelChoice choose_models(const config::Config& cfg, const hal::BeamModel& plant,
                          const std::string& model_path) {
  ModelChoice c;
  c.models = step_models_for(cfg, plant, model_path);
  c.path = model_path;
  if (!model_path.empty()) c.checksum = model_checksum(model_path);
  return c;
}

SchemeRun::SchemeRun(const config::Config& cfg, const hal::BeamModel& plant, Rig& rig,
                     const ModelChoice& models, std::filesystem::path dir, SchemeRunSpec spec)
    : cfg_(cfg), rig_(rig), dir_(std::move(dir)), spec_(std::move(spec)) {
  // Before anything touches the DAQ: an unstable tuning is refused (exit 2) unless forced.
  check_stability(cfg, plant, spec_.scheme, models.models, spec_.force);
  scheme_ = build_scheme(cfg, spec_.scheme, models.models);
  law_ = std::make_unique<runtime::SchemeLaw>(*scheme_);

  const double ts = period_s(cfg);
  runtime::RunOptions ro = run_options(
      cfg, rig, spec_.mode,
      "flexctl " + spec_.command + " " + std::string(mpc::to_string(spec_.scheme)) + " (" +
          cfg.daq.backend + (spec_.mode == runtime::LoopMode::kRealTime ? ", real time)" : ")"),
      true);
  ro.duration_s = spec_.duration_s;
  ro.handle_signals = spec_.handle_signals;
  ro.lock_memory = spec_.lock_memory;
  ro.hold_dma_latency = spec_.hold_dma_latency;
  ro.telemetry_file = kTelemetryFile;
  ro.fault_report_file = kFaultReportFile;
  if (rig.truth) {
    // Until stopped: room for a minute up front; the tip store grows past it.
    const double expected_s = spec_.duration_s > 0 ? spec_.duration_s : 60.0;
    metrics_.emplace(ts, cfg.motion.setpoint_deg,
                     static_cast<std::size_t>(std::llround(expected_s / ts)) + 2);
  }
  sinks_ = std::make_unique<SinkPair>(counts_, metrics_ ? &*metrics_ : nullptr);
  ro.records = sinks_.get();

  manifest_.command = spec_.command;
  manifest_.job = std::string(mpc::to_string(spec_.scheme));
  manifest_.backend = cfg.daq.backend;
  manifest_.rig_name = cfg.rig_name;
  manifest_.model = models.path.empty() ? "exact" : models.path;
  manifest_.model_checksum = models.checksum;
  manifest_.setpoint_deg = cfg.motion.setpoint_deg;
  write_run_file(dir_, kConfigFile, config::to_yaml(cfg));
  loop_ = std::make_unique<runtime::RtLoop>(*rig.daq, *law_, cfg.loop, cfg.supervisor,
                                            cfg.telemetry, dir_, ro);
}

SchemeRun::~SchemeRun() {
  if (!report_) {
    try {
      (void)finish();
    } catch (const std::exception& e) {
      spdlog::error("run {}: {}", dir_.string(), e.what());
    }
  }
}

void SchemeRun::start() {
  manifest_.start_time = runtime::utc_timestamp();
  write_run_file(dir_, kManifestFile, manifest_json(manifest_));
  loop_->arm();
  loop_->start();
}

void SchemeRun::request_setpoint(double theta_sp_deg) {
  loop_->request_setpoint(theta_sp_deg);
  manifest_.setpoint_changes.emplace_back(loop_->live_status().t_s, theta_sp_deg);
}

const RunReport& SchemeRun::finish() {
  if (report_) return *report_;
  loop_->request_stop();
  const runtime::LoopExit exit = loop_->wait();
  RunReport r;
  r.scheme = std::string(mpc::to_string(spec_.scheme));
  r.backend = cfg_.daq.backend;
  r.loop = loop_->stats();
  r.exit = std::string(to_string(exit));
  r.exit_code = runtime::exit_code(exit);
  r.dmc_status_counts = counts_.counts();
  r.max_qp_iterations = counts_.max_iterations();
  if (const auto& f = loop_->last_fault()) {
    r.fault = runtime::describe(f->info);
    if (!f->detail.empty()) r.fault += " (" + f->detail + ")";
    r.outputs_zeroed = runtime::outputs_zeroed(*f);
  }
  if (metrics_ && r.loop.cycles > 0) {
    try {
      r.metrics = metrics_->finish();
    } catch (const std::exception& e) {
      spdlog::error("run {}: no metrics: {}", dir_.string(), e.what());
    }
  }
  r.run_dir = dir_.string();
  r.telemetry = loop_->telemetry_path().string();
  r.model = manifest_.model;
  manifest_.end_time = runtime::utc_timestamp();
  manifest_.exit = r.exit;
  manifest_.fault = r.fault;
  report_ = std::move(r);
  try {
    write_run_file(dir_, kMetricsFile, run_metrics_json(*report_) + "\n");
    write_run_file(dir_, kManifestFile, manifest_json(manifest_));
  } catch (const std::exception& e) {
    // The run itself is over and at 0 V; say what is missing rather than lose the report.
    spdlog::error("run {}: {}", dir_.string(), e.what());
  }
  return *report_;
}

}  // namespace flexctl::app
