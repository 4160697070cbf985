#include "flexctl/app/run_slot.hpp"

#include <spdlog/spdlog.h>

#include <cmath>
#include <ctime>
#include <exception>
#include <stdexcept>
#include <utility>

#include "flexctl/app/analyze.hpp"
#include "flexctl/app/identify.hpp"
#include "flexctl/app/setup.hpp"
#include "flexctl/config/model_file.hpp"
#include "flexctl/config/setpoint.hpp"
#include "flexctl/mpc/text.hpp"
#include "flexctl/runtime/fault_report.hpp"

namespace flexctl::app {

std::string_view to_string(SlotState s) noexcept {
  switch (s) {
    case SlotState::kIdle:
      return "idle";
    case SlotState::kRunning:
      return "running";
    case SlotState::kStopping:
      return "stopping";
    case SlotState::kFault:
      return "fault";
  }
  return "unknown";
}

std::string job_name(const JobInfo& job) {
  return job.kind == JobKind::kIdentify ? std::string("identify")
                                        : std::string(mpc::to_string(job.scheme));
}

RunSlot::RunSlot(const config::Config& cfg, const hal::BeamModel& plant,
                 const mpc::PlantStepModels& models, Rig& rig, SlotOptions options)
    : cfg_(cfg), plant_(plant), models_(models), rig_(rig), options_(std::move(options)) {}

RunSlot::~RunSlot() { (void)poll(true); }

runtime::RtLoop* RunSlot::active() const noexcept {
  if (loop_) return loop_.get();
  if (ident_) return &ident_->loop();
  return nullptr;
}

const runtime::RtLoop* RunSlot::loop() const noexcept { return active(); }

std::span<const std::string_view> RunSlot::law_status_names() const noexcept {
  if (law_) return law_->status_names();
  if (ident_) return ident_->law().status_names();
  return {};
}

SlotState RunSlot::state() const noexcept {
  if (job_) return stopping_ ? SlotState::kStopping : SlotState::kRunning;
  return last_ && last_->faulted ? SlotState::kFault : SlotState::kIdle;
}

std::filesystem::path RunSlot::new_job_dir(const std::string& what) {
  ++job_counter_;
  if (options_.out_dir.empty()) return {};
  char stamp[32];
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  std::strftime(stamp, sizeof stamp, "%Y%m%dT%H%M%SZ", &tm);
  const std::filesystem::path dir =
      options_.out_dir / (std::string(stamp) + "-" + std::to_string(job_counter_) + "-" + what);
  std::filesystem::create_directories(dir);
  return dir;
}

runtime::RunOptions RunSlot::job_options(const config::Config& cfg, std::string title,
                                         bool with_setpoint) const {
  runtime::RunOptions ro = run_options(cfg, rig_, options_.mode, std::move(title), with_setpoint);
  ro.handle_signals = false;  // the service sees SIGINT/SIGTERM itself
  ro.lock_memory = options_.lock_memory;
  ro.hold_dma_latency = options_.hold_dma_latency;
  return ro;
}

StartResult RunSlot::start_run(const RunRequest& req) {
  if (job_) return {false, "a run is active (" + job_name(*job_) + "); stop it first"};
  config::Config c = cfg_;
  if (req.setpoint_deg) c.motion.setpoint_deg = *req.setpoint_deg;
  const double sp = c.motion.setpoint_deg;
  const config::SetpointCheck check = config::check_setpoint(c, sp);
  if (check.beyond_theta_limit) {
    return {false, "|setpoint_deg| " + text::num(std::abs(sp)) +
                       " must be < supervisor.theta_limit_deg " +
                       text::num(c.supervisor.theta_limit_deg)};
  }
  if (check.outside_constraints) {
    const auto& k = c.controller.constraints;
    return {false, "setpoint_deg " + text::num(sp) + " outside controller.constraints " +
                       text::num(k.theta_min_deg) + ".." + text::num(k.theta_max_deg)};
  }
  JobInfo job{.kind = JobKind::kRun,
              .scheme = req.scheme,
              .setpoint_deg = sp,
              .duration_s = req.duration_s};
  try {
    check_stability(c, plant_, req.scheme, models_, false);
    scheme_ = build_scheme(c, req.scheme, models_);
    law_ = std::make_unique<runtime::SchemeLaw>(*scheme_);
    job.dir = new_job_dir(std::string(mpc::to_string(req.scheme)));
    runtime::RunOptions ro = job_options(
        c,
        "flexctl serve run " + std::string(mpc::to_string(req.scheme)) + " (" + c.daq.backend + ")",
        true);
    ro.duration_s = req.duration_s;
    loop_ = std::make_unique<runtime::RtLoop>(*rig_.daq, *law_, c.loop, c.supervisor, c.telemetry,
                                              job.dir, ro);
    loop_->arm();
    loop_->start();
  } catch (const std::exception& e) {
    loop_.reset();
    law_.reset();
    scheme_.reset();
    (void)rig_.daq->make_safe();
    spdlog::error("run {} refused: {}", mpc::to_string(req.scheme), e.what());
    return {false, "run refused: " + std::string(e.what())};
  }
  job_ = job;
  stopping_ = false;
  return {true,
          std::string(mpc::to_string(req.scheme)) + " setpoint " + text::num(sp) +
              " deg duration " +
              (req.duration_s > 0 ? text::num(req.duration_s) + " s" : std::string("until stop"))};
}

StartResult RunSlot::start_identify() {
  if (job_) return {false, "a run is active (" + job_name(*job_) + "); stop it first"};
  if (options_.out_dir.empty()) {
    return {false,
            "identify needs an output directory for the model file (serve --out, or "
            "$STATE_DIRECTORY)"};
  }
  JobInfo job{.kind = JobKind::kIdentify};
  try {
    job.dir = new_job_dir("identify");
    ident_ = std::make_unique<IdentificationRun>(
        cfg_, *rig_.daq,
        job_options(cfg_, "flexctl serve identify (" + cfg_.daq.backend + ")", false), job.dir);
    ident_->start();
  } catch (const std::exception& e) {
    ident_.reset();
    (void)rig_.daq->make_safe();
    spdlog::error("identify refused: {}", e.what());
    return {false, "identify refused: " + std::string(e.what())};
  }
  job.duration_s = ident_->plan().duration_s();
  job.model_path = job.dir / "model.yaml";
  job_ = job;
  stopping_ = false;
  return {true, std::to_string(ident_->plan().length()) + " samples (" + text::num(job.duration_s) +
                    " s), model " + job.model_path.string()};
}

bool RunSlot::request_stop() noexcept {
  runtime::RtLoop* l = active();
  if (l == nullptr) return false;
  l->request_stop();
  stopping_ = true;
  return true;
}

std::string RunSlot::estimate_and_write() {
  try {
    const identification::Identification id = estimate_run(*ident_);
    config::write_model_file(job_->model_path, id.models,
                             model_metadata(cfg_, cfg_.daq.backend, id.report));
    spdlog::info("identify: model written to {}\n{}", job_->model_path.string(),
                 format_identification(id, cfg_));
    return {};
  } catch (const std::exception& e) {
    spdlog::error("identify: no model written: {}", e.what());
    return std::string("estimation: ") + e.what();
  }
}

std::optional<JobSummary> RunSlot::poll(bool force) {
  runtime::RtLoop* l = active();
  if (l == nullptr) return std::nullopt;
  if (!force && l->running()) return std::nullopt;
  if (force) l->request_stop();
  JobSummary s;
  s.job = *job_;
  s.exit = l->wait();
  s.stats = l->stats();
  s.telemetry = l->telemetry_path();
  if (const auto& f = l->last_fault()) {
    s.fault = describe(f->info);
    if (!f->detail.empty()) s.fault += " (" + f->detail + ")";
  }
  s.faulted = s.exit == runtime::LoopExit::kFault || s.exit == runtime::LoopExit::kInternalError;
  if (ident_ && ident_->complete()) {
    s.fault = estimate_and_write();
    s.model_written = s.fault.empty();
  }
  loop_.reset();
  ident_.reset();
  law_.reset();
  scheme_.reset();
  job_.reset();
  stopping_ = false;
  const hal::IoStatus zero = rig_.daq->make_safe();
  s.outputs_zeroed = zero == hal::IoStatus::kOk;
  if (!s.outputs_zeroed) {
    spdlog::critical(
        "writing 0 V failed: {}; the amplifiers may still be driven: run flexctl safe-outputs",
        hal::to_string(zero));
  }
  const std::string name = job_name(s.job);
  if (s.faulted) {
    // Only claim 0 V when the DAQ took it (a write_error fault is the case where it may not).
    spdlog::error("run {} ended by {}: outputs {}{}", name, to_string(s.exit),
                  s.outputs_zeroed ? "at 0 V" : "NOT confirmed at 0 V",
                  s.fault.empty() ? "" : "; " + s.fault);
  } else {
    spdlog::info("run {} ended: {}, {} cycles, {} overruns", name, to_string(s.exit),
                 s.stats.cycles, s.stats.overruns);
  }
  last_ = s;
  return s;
}

}  // namespace flexctl::app
