#include "flexctl/app/identify_job.hpp"

#include <spdlog/fmt/fmt.h>
#include <spdlog/spdlog.h>

#include <stdexcept>
#include <utility>

#include "flexctl/app/commands.hpp"
#include "flexctl/app/json.hpp"
#include "flexctl/config/model_file.hpp"
#include "flexctl/runtime/fault_report.hpp"
#include "flexctl/runtime/telemetry.hpp"

namespace flexctl::app {

namespace {

void write_pair_json(JsonWriter& j, const identification::PairReport& p) {
  j.begin_object();
  j.key("integrating").value(p.integrating);
  j.key("gain").value(p.gain);
  j.key("slope").value(p.slope);
  j.key("settling_time_s").value(p.settling_time_s);
  j.key("suggested_horizon").value(p.suggested_horizon);
  j.key("normalised_residual").value(p.normalised_residual);
  j.key("residual_to_noise").value(p.residual_to_noise);
  j.key("snr").value(p.snr);
  j.key("significant").value(p.significant);
  j.end_object();
}

}  // namespace

IdentifyJob::IdentifyJob(const config::Config& cfg, Rig& rig, std::filesystem::path dir,
                         IdentifySpec spec)
    : cfg_(cfg), dir_(std::move(dir)), spec_(std::move(spec)) {
  runtime::RunOptions ro = run_options(
      cfg, rig, spec_.mode, "flexctl " + spec_.command + " (" + cfg.daq.backend + ")", false);
  ro.handle_signals = spec_.handle_signals;
  ro.lock_memory = spec_.lock_memory;
  ro.hold_dma_latency = spec_.hold_dma_latency;
  ro.telemetry_file = kTelemetryFile;
  ro.fault_report_file = kFaultReportFile;
  run_ = std::make_unique<IdentificationRun>(cfg, *rig.daq, ro, dir_);
  manifest_.command = spec_.command;
  manifest_.job = "identify";
  manifest_.backend = cfg.daq.backend;
  manifest_.rig_name = cfg.rig_name;
  manifest_.model = "none (identification)";
  write_run_file(dir_, kConfigFile, config::to_yaml(cfg));
}

IdentifyJob::~IdentifyJob() {
  if (!report_) {
    try {
      (void)finish();
    } catch (const std::exception& e) {
      spdlog::error("identify {}: {}", dir_.string(), e.what());
    }
  }
}

std::filesystem::path IdentifyJob::model_path() const {
  return spec_.model_out.empty() ? dir_ / kModelFile : spec_.model_out;
}

void IdentifyJob::start() {
  manifest_.start_time = runtime::utc_timestamp();
  write_run_file(dir_, kManifestFile, manifest_json(manifest_));
  spdlog::info(
      "identify on {}{}: {} samples ({:.0f} s of test), {} repeats per MV, v_m {:g} V, "
      "v_p {:g} V, travel limit {:g} deg; run directory {}",
      cfg_.daq.backend,
      spec_.mode == runtime::LoopMode::kRealTime ? " in real time" : ", stepped time",
      run_->plan().length(), run_->plan().duration_s(), cfg_.identification.repeats,
      cfg_.identification.motor_amplitude_v, cfg_.identification.pzt_amplitude_v,
      cfg_.identification.travel_limit_deg, dir_.string());
  wall0_ = std::chrono::steady_clock::now();
  run_->start();
}

const IdentifyReport& IdentifyJob::finish() {
  if (report_) return *report_;
  if (run_->running()) run_->request_stop();
  const runtime::LoopExit exit = run_->wait();
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0_).count();
  IdentifyReport r;
  r.run_dir = dir_.string();
  JsonWriter j;
  j.begin_object().key("identify").begin_object();
  j.key("backend").value(cfg_.daq.backend);
  j.key("exit").value(to_string(exit));
  j.key("run_dir").value(r.run_dir);

  if (exit == runtime::LoopExit::kFault || exit == runtime::LoopExit::kInternalError) {
    // The fault, the sample, its place in the plan and the outputs of that sample (0 V: the
    // cycle zeroed them in the sample the fault latched).
    const std::optional<runtime::FaultReport>& f = run_->loop().last_fault();
    std::string what = "fault";
    mpc::Vec2 u{0.0, 0.0};
    std::uint64_t sample = 0;
    double t_s = 0.0;
    if (f) {
      what = describe(f->info);
      if (!f->detail.empty()) what += " (" + f->detail + ")";
      sample = f->sample;
      t_s = f->t_s;
      if (!f->cycles.empty()) u = f->cycles.back().u_applied;
    }
    const std::string place = describe_sample(run_->plan(), static_cast<std::int64_t>(sample));
    r.error = fmt::format(
        "identification aborted at t = {:.2f} s (sample {}, {}): {}; every output was set to "
        "0 V in that sample (v_m {:g} V, v_p {:g} V); no model written",
        t_s, sample, place, what, u[0], u[1]);
    r.exit_code = exit == runtime::LoopExit::kInternalError ? kExitInternal : kExitFault;
    j.key("fault").value(to_string(f ? f->info.fault : runtime::Fault::kNone));
    j.key("description").value(what);
    j.key("sample").value(static_cast<unsigned long long>(sample));
    j.key("t_s").value(t_s);
    j.key("segment").value(place);
    j.key("u_applied_v").begin_array().value(u[0]).value(u[1]).end_array();
    manifest_.fault = what;
  } else if (!run_->complete()) {
    // Stopped on request: nothing went wrong, but there is no model.
    r.error = fmt::format(
        "identification stopped ({}) after {} of {} samples; outputs at 0 V, "
        "no model written",
        to_string(exit), run_->recording().size(), run_->plan().length());
    r.exit_code = kExitOk;
    j.key("model").null();
  } else {
    try {
      identification::Identification id = estimate_run(*run_);
      const config::ModelMetadata meta = model_metadata(cfg_, cfg_.daq.backend, id.report);
      config::write_model_file((dir_ / kModelFile).string(), id.models, meta);
      if (!spec_.model_out.empty()) {
        config::write_model_file(spec_.model_out.string(), id.models, meta);
      }
      r.model_written = true;
      r.model_path = model_path().string();
      j.key("model").value(r.model_path);
      j.key("ts_s").value(id.report.ts_s);
      j.key("model_length").value(id.report.model_length);
      j.key("samples").value(static_cast<long long>(id.report.samples));
      j.key("duration_s").value(run_->plan().duration_s());
      j.key("wall_s").value(wall_s);
      j.key("pairs").begin_object();
      for (int cv = 0; cv < 2; ++cv) {
        for (int mv = 0; mv < 2; ++mv) {
          j.key(config::model_pair_key(cv, mv));
          write_pair_json(
              j, id.report.pair[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)]);
        }
      }
      j.end_object();
      j.key("noise_v").begin_object();
      j.key("theta").value(id.report.noise_v[0]).key("vibration").value(id.report.noise_v[1]);
      j.end_object();
      r.text = fmt::format("flexctl identify: {} on {}, model written to {}\n", cfg_.rig_name,
                           cfg_.daq.backend, r.model_path) +
               format_identification(id, cfg_);
      spdlog::info("played {} samples in {:.3f} s wall ({:.0f}x real time)", run_->plan().length(),
                   wall_s, run_->plan().duration_s() / wall_s);
      r.id = std::move(id);
      manifest_.model = r.model_path;
    } catch (const identification::EstimationError& e) {
      // The data did not show what a model needs (a plan too short for the noise, a sensor
      // that does not respond): the configuration or the wiring, not a bug.
      r.error = std::string("estimation: ") + e.what() + "; no model written";
      r.exit_code = kExitUsage;
      j.key("model").null();
      j.key("error").value(r.error);
      manifest_.fault = r.error;
    } catch (const config::ConfigError& e) {
      // The model could not be written (the disk, the path): the file is never half-written.
      r.error = std::string(e.what()) + "; no model written";
      r.exit_code = kExitUsage;
      r.model_written = false;
      j.key("model").null();
      j.key("error").value(r.error);
      manifest_.fault = r.error;
    }
  }
  j.end_object().end_object();
  r.json = j.str();
  if (!r.error.empty()) r.text = r.error + "\n";
  manifest_.end_time = runtime::utc_timestamp();
  manifest_.exit = std::string(to_string(exit));
  try {
    write_run_file(dir_, kManifestFile, manifest_json(manifest_));
  } catch (const std::exception& e) {
    spdlog::error("identify {}: {}", dir_.string(), e.what());
  }
  report_ = std::move(r);
  return *report_;
}

}  // namespace flexctl::app
