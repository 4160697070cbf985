#include "flexctl/app/run_slot.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <stdexcept>
#include <utility>
#include <vector>

#include "flexctl/app/run_dir.hpp"
#include "flexctl/config/setpoint.hpp"
#include "flexctl/mpc/text.hpp"

namespace flexctl::app {

namespace {

namespace fs = std::filesystem;

/// The setpoint rules' refusal, or empty when `sp` passes them.
std::string setpoint_refusal(const config::Config& c, double sp) {
  const config::SetpointCheck check = config::check_setpoint(c, sp);
  if (check.beyond_theta_limit) {
    return "|setpoint_deg| " + text::num(std::abs(sp)) + " must be < supervisor.theta_limit_deg " +
           text::num(c.supervisor.theta_limit_deg);
  }
  if (check.outside_constraints) {
    const auto& k = c.controller.constraints;
    return "setpoint_deg " + text::num(sp) + " outside controller.constraints " +
           text::num(k.theta_min_deg) + ".." + text::num(k.theta_max_deg);
  }
  return {};
}

fs::path make_dir(const fs::path& d) {
  std::error_code ec;
  fs::create_directories(d, ec);
  if (ec || !fs::is_directory(d, ec)) {
    throw std::invalid_argument("the state directory's " + d.filename().string() + "/ (" +
                                d.string() + ") cannot be created: " + ec.message());
  }
  return d;
}

}  // namespace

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

RunSlot::RunSlot(const config::Config& cfg, const hal::BeamModel& plant, Rig& rig,
                 SlotOptions options)
    : cfg_(cfg),
      plant_(plant),
      rig_(rig),
      options_(std::move(options)),
      runs_dir_(make_dir(options_.state_dir / "runs")),
      models_dir_(make_dir(options_.state_dir / "models")),
      interrupted_(mark_interrupted_runs(runs_dir_)),
      run_cfg_(cfg) {
  for (const fs::path& d : interrupted_) {
    spdlog::warn(
        "the run {} was interrupted (the service ended without ending it); its "
        "telemetry is valid up to its last row",
        d.string());
  }
}

RunSlot::~RunSlot() { (void)poll(true); }

runtime::RtLoop* RunSlot::active() const noexcept {
  if (run_) return const_cast<runtime::RtLoop*>(&run_->loop());
  if (ident_) return const_cast<runtime::RtLoop*>(&ident_->run().loop());
  return nullptr;
}

const runtime::RtLoop* RunSlot::loop() const noexcept { return active(); }

const IdentificationRun* RunSlot::identification() const noexcept {
  return ident_ ? &ident_->run() : nullptr;
}

std::span<const std::string_view> RunSlot::law_status_names() const noexcept {
  if (run_) return run_->law().status_names();
  if (ident_) return ident_->run().law().status_names();
  return {};
}

SlotState RunSlot::state() const noexcept {
  if (job_) return stopping_ ? SlotState::kStopping : SlotState::kRunning;
  return last_ && last_->faulted ? SlotState::kFault : SlotState::kIdle;
}

fs::path RunSlot::resolve_model(const std::string& model) const {
  if (model.empty()) return {};
  std::error_code ec;
  if (model == "latest") {
    std::vector<fs::path> models;
    for (const auto& e : fs::directory_iterator(models_dir_, ec)) {
      if (e.is_regular_file(ec) && e.path().extension() == ".yaml") models.push_back(e.path());
    }
    if (models.empty()) {
      throw std::invalid_argument("model latest: there is no model in " + models_dir_.string() +
                                  " yet; run identify first");
    }
    return *std::max_element(models.begin(), models.end());  // the names start with UTC time
  }
  const fs::path p(model);
  if (p.is_absolute() || p.has_parent_path()) return p;
  return models_dir_ / p;  // a bare name: a model of models/
}

StartResult RunSlot::start_run(const RunRequest& req) {
  if (job_) return {false, "a run is active (" + job_name(*job_) + "); stop it first", true};
  config::Config c = cfg_;
  if (req.setpoint_deg) c.motion.setpoint_deg = *req.setpoint_deg;
  const double sp = c.motion.setpoint_deg;
  if (std::string why = setpoint_refusal(c, sp); !why.empty()) return {false, why};
  JobInfo job;
  job.id = job_counter_ + 1;
  job.kind = JobKind::kRun;
  job.scheme = req.scheme;
  job.setpoint_deg = sp;
  job.duration_s = req.duration_s;
  try {
    job.model_path = resolve_model(req.model);
    run_cfg_ = c;
    const ModelChoice models = choose_models(run_cfg_, plant_, job.model_path.string(), req.force);
    job.dir = new_run_dir(runs_dir_, mpc::to_string(req.scheme));
    run_ = std::make_unique<SchemeRun>(
        run_cfg_, plant_, rig_, models, job.dir,
        SchemeRunSpec{.scheme = req.scheme,
                      .duration_s = req.duration_s,
                      .force = req.force,
                      .mode = options_.mode,
                      .command = "serve run",
                      .handle_signals = false,  // the service sees SIGINT/SIGTERM itself
                      .lock_memory = options_.lock_memory,
                      .hold_dma_latency = options_.hold_dma_latency});
    run_->start();
  } catch (const std::exception& e) {
    run_.reset();
    (void)rig_.daq->make_safe();
    if (!job.dir.empty()) {
      std::error_code ec;
      fs::remove_all(job.dir, ec);  // nothing ran: no data to keep
    }
    spdlog::error("run {} refused: {}", mpc::to_string(req.scheme), e.what());
    return {false, "run refused: " + std::string(e.what())};
  }
  ++job_counter_;
  job_ = job;
  stopping_ = false;
  return {true,
          std::string(mpc::to_string(req.scheme)) + " setpoint " + text::num(sp) +
              " deg duration " +
              (req.duration_s > 0 ? text::num(req.duration_s) + " s" : std::string("until stop")) +
              ", model " + (job.model_path.empty() ? "exact" : job.model_path.string()) +
              ", run directory " + job.dir.string()};
}

StartResult RunSlot::start_identify() {
  if (job_) return {false, "a run is active (" + job_name(*job_) + "); stop it first", true};
  JobInfo job;
  job.id = job_counter_ + 1;
  job.kind = JobKind::kIdentify;
  try {
    job.dir = new_run_dir(runs_dir_, "identify");
    const fs::path model = models_dir_ / (job.dir.filename().string() + ".yaml");
    ident_ =
        std::make_unique<IdentifyJob>(cfg_, rig_, job.dir,
                                      IdentifySpec{.mode = options_.mode,
                                                   .command = "serve identify",
                                                   .model_out = model,
                                                   .handle_signals = false,
                                                   .lock_memory = options_.lock_memory,
                                                   .hold_dma_latency = options_.hold_dma_latency});
    ident_->start();
    job.model_path = model;
  } catch (const std::exception& e) {
    ident_.reset();
    (void)rig_.daq->make_safe();
    if (!job.dir.empty()) {
      std::error_code ec;
      fs::remove_all(job.dir, ec);
    }
    spdlog::error("identify refused: {}", e.what());
    return {false, "identify refused: " + std::string(e.what())};
  }
  job.duration_s = ident_->run().plan().duration_s();
  ++job_counter_;
  job_ = job;
  stopping_ = false;
  return {true, std::to_string(ident_->run().plan().length()) + " samples (" +
                    text::num(job.duration_s) + " s), model " + job.model_path.string() +
                    ", run directory " + job.dir.string()};
}

bool RunSlot::request_stop() noexcept {
  if (!job_) return false;
  if (run_) run_->request_stop();
  if (ident_) ident_->request_stop();
  stopping_ = true;
  return true;
}

StartResult RunSlot::set_setpoint(double sp) {
  if (!job_ || !run_ || stopping_) {
    return {false, job_ ? "the running job (" + job_name(*job_) + ") follows no setpoint"
                        : std::string("no run is active")};
  }
  if (std::string why = setpoint_refusal(run_cfg_, sp); !why.empty()) return {false, why};
  run_->request_setpoint(sp);
  job_->setpoint_deg = sp;
  return {true, "setpoint " + text::num(sp) + " deg from the next sample"};
}

std::optional<JobSummary> RunSlot::poll(bool force) {
  if (!job_) return std::nullopt;
  const runtime::RtLoop* l = active();
  if (!force && l != nullptr && l->running()) return std::nullopt;
  JobSummary s;
  s.job = *job_;
  if (run_) {
    const RunReport& r = run_->finish();
    s.exit = run_->loop().stats().exit;
    s.stats = r.loop;
    s.fault = r.fault;
    s.run = r;
  } else if (ident_) {
    const IdentifyReport& r = ident_->finish();
    s.exit = ident_->run().loop().stats().exit;
    s.stats = ident_->run().loop().stats();
    s.model_written = r.model_written;
    s.fault = r.error;
    if (!r.model_written) s.job.model_path.clear();
    s.identify = r;
  }
  s.faulted = s.exit == runtime::LoopExit::kFault || s.exit == runtime::LoopExit::kInternalError;
  run_.reset();
  ident_.reset();
  job_.reset();
  stopping_ = false;
  const hal::IoStatus zero = rig_.daq->make_safe();
  s.outputs_zeroed = zero == hal::IoStatus::kOk;
  if (s.run) s.run->outputs_zeroed = s.run->outputs_zeroed && s.outputs_zeroed;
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
    spdlog::info("run {} ended: {}, {} cycles, {} overruns; data in {}", name, to_string(s.exit),
                 s.stats.cycles, s.stats.overruns, s.job.dir.string());
  }
  (void)prune_runs(runs_dir_, static_cast<std::uint64_t>(cfg_.telemetry.keep_runs),
                   cfg_.telemetry.keep_bytes);
  last_ = s;
  return s;
}

}  // namespace flexctl::app
