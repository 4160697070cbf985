#include "flexctl/runtime/loop.hpp"

#include <pthread.h>

#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <system_error>

#include "flexctl/runtime/signals.hpp"
#include "spdlog/spdlog.h"

namespace flexctl::runtime {

namespace {

constexpr double kNsToUs = 1e-3;
constexpr double kNsToS = 1e-9;
constexpr double kMaxPeriodMs = 60'000.0;

std::int64_t checked_period_ns(const config::LoopParams& loop) {
  if (!std::isfinite(loop.period_ms) || loop.period_ms <= 0.0 || loop.period_ms > kMaxPeriodMs) {
    char buf[128];
    std::snprintf(buf, sizeof buf, "loop.period_ms (%g) must be in (0, %g]", loop.period_ms,
                  kMaxPeriodMs);
    throw std::invalid_argument(buf);
  }
  return std::llround(loop.period_ms * 1e6);
}

std::uint64_t cycles_for(double duration_s, double period_s) {
  if (!std::isfinite(duration_s) || duration_s < 0.0) {
    char buf[128];
    std::snprintf(buf, sizeof buf, "duration (%g s) must be >= 0 (0 = until stopped)", duration_s);
    throw std::invalid_argument(buf);
  }
  if (duration_s == 0.0) return 0;
  const auto n = static_cast<std::uint64_t>(std::llround(duration_s / period_s));
  return n > 0 ? n : 1;
}

std::unique_ptr<TelemetryWriter> open_telemetry(const std::filesystem::path& out_dir,
                                                const RunOptions& options,
                                                const config::TelemetryParams& params,
                                                double period_s, const CycleLaw& law) {
  if (out_dir.empty()) return nullptr;
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec) {
    throw std::runtime_error("cannot create the output directory '" + out_dir.string() +
                             "': " + ec.message());
  }
  TelemetryInfo info = options.telemetry;
  info.period_s = period_s;
  info.law_status_names = law.status_names();
  if (options.truth != nullptr) info.theta_is_truth = true;
  return std::make_unique<TelemetryWriter>(out_dir / options.telemetry_file, params, info, true,
                                           options.records);
}

}  // namespace

std::string_view to_string(LoopExit e) noexcept {
  switch (e) {
    case LoopExit::kNotRun:
      return "not_run";
    case LoopExit::kStopRequested:
      return "stop_requested";
    case LoopExit::kSignal:
      return "signal";
    case LoopExit::kDurationElapsed:
      return "duration_elapsed";
    case LoopExit::kFault:
      return "fault";
    case LoopExit::kInternalError:
      return "internal_error";
  }
  return "unknown";
}

int exit_code(LoopExit e) noexcept {
  switch (e) {
    case LoopExit::kNotRun:
    case LoopExit::kStopRequested:
    case LoopExit::kSignal:
    case LoopExit::kDurationElapsed:
      return 0;
    case LoopExit::kFault:
      return 3;
    case LoopExit::kInternalError:
      return 1;
  }
  return 1;
}

// ---- RtLoop ----------------------------------------------------------------------------------

RtLoop::RtLoop(hal::Daq& daq, CycleLaw& law, const config::LoopParams& loop,
               const config::SupervisorParams& supervisor, const config::TelemetryParams& telemetry,
               std::filesystem::path out_dir, RunOptions options)
    : daq_(daq),
      loop_(loop),
      options_(std::move(options)),
      out_dir_(std::move(out_dir)),
      period_ns_(checked_period_ns(loop)),
      period_s_(static_cast<double>(period_ns_) * kNsToS),
      max_cycles_(options_.cycles > 0 ? options_.cycles
                                      : cycles_for(options_.duration_s, period_s_)),
      telemetry_(open_telemetry(out_dir_, options_, telemetry, period_s_, law)),
      cycle_(daq, law, supervisor, loop.overrun_burst, options_.sensors,
             CycleOptions{.truth = options_.truth,
                          .setpoint_deg = options_.setpoint_deg,
                          .sink = telemetry_.get(),
                          .clock = &rt::now_ns}) {
  finish_setup();
}

void RtLoop::finish_setup() {
  if (options_.prefault_stack_kib + 64 > options_.stack_kib) {
    throw std::invalid_argument(
        "prefault_stack_kib (" + std::to_string(options_.prefault_stack_kib) +
        ") must leave 64 KiB of the " + std::to_string(options_.stack_kib) + " KiB loop stack");
  }
  LiveStatus initial;
  live_.store(initial);
}

RtLoop::~RtLoop() {
  request_stop();
  (void)wait();
}

std::filesystem::path RtLoop::telemetry_path() const {
  return telemetry_ ? telemetry_->path() : std::filesystem::path{};
}

void RtLoop::start() {
  if (started_) throw std::logic_error("RtLoop::start() called twice");
  if (options_.handle_signals) {
    install_stop_signals();
    signals_installed_ = true;
  }
  running_.store(true, std::memory_order_release);
  try {
    if (options_.mode == LoopMode::kRealTime) {
      rt::RtThreadConfig cfg;
      cfg.policy = loop_.realtime;
      cfg.priority = loop_.priority;
      cfg.cpu = loop_.cpu;
      cfg.stack_bytes = options_.stack_kib * 1024;
      cfg.prefault_heap_bytes = options_.prefault_heap_kib * 1024;
      cfg.lock_memory = options_.lock_memory;
      cfg.hold_dma_latency = options_.hold_dma_latency;
      rt::RtThread t = rt::start_rt_thread(cfg, &RtLoop::thread_entry, this);
      thread_ = t.handle;
      rt_report_ = std::move(t.report);
      dma_latency_ = std::move(t.dma_latency);
      cpu_exclusion_ = std::move(t.cpu_exclusion);
      for (const std::string& w : rt_report_.warnings) {
        spdlog::warn("realtime: best_effort: {}", w);
      }
    } else {
      pthread_attr_t attr;
      pthread_attr_init(&attr);
      pthread_attr_setstacksize(&attr, options_.stack_kib * 1024);
      const int rc = pthread_create(&thread_, &attr, &RtLoop::thread_entry, this);
      pthread_attr_destroy(&attr);
      if (rc != 0) {
        throw std::system_error(rc, std::generic_category(), "cannot create the loop thread");
      }
    }
  } catch (...) {
    // Refused or failed before any sample: the outputs were never driven; say so to the DAQ.
    (void)cycle_.make_safe();
    running_.store(false, std::memory_order_release);
    if (signals_installed_) {
      uninstall_stop_signals();
      signals_installed_ = false;
    }
    throw;
  }
  started_ = true;
}

void* RtLoop::thread_entry(void* self) noexcept {
  static_cast<RtLoop*>(self)->thread_main();
  return nullptr;
}

bool RtLoop::stop_requested() const noexcept {
  return stop_.load(std::memory_order_relaxed) ||
         (options_.handle_signals && stop_signal_received() != 0);
}

void RtLoop::thread_main() noexcept {
  block_stop_signals();
  pthread_setname_np(pthread_self(), "flexctl-loop");  // for top -H, chrt -p, perf
  try {
    if (options_.mode == LoopMode::kRealTime) rt::prefault_stack(options_.prefault_stack_kib);
    if (options_.hooks.before_cycles != nullptr)
      options_.hooks.before_cycles(options_.hooks.context);
    run_cycles();
    if (options_.hooks.after_cycles != nullptr) options_.hooks.after_cycles(options_.hooks.context);
  } catch (const std::exception& e) {
    exit_ = LoopExit::kInternalError;
    cycle_.trip({.fault = Fault::kInternalError}, next_sample_,
                static_cast<double>(next_sample_) * period_s_);
    try {
      internal_error_ = e.what();
    } catch (...) {  // out of memory for the message: the exit code still says it all
    }
  } catch (...) {
    exit_ = LoopExit::kInternalError;
    cycle_.trip({.fault = Fault::kInternalError}, next_sample_,
                static_cast<double>(next_sample_) * period_s_);
  }
  // The one way out of the thread, whatever ended the loop.
  (void)cycle_.make_safe();
  LiveStatus s = live_.load();
  s.running = false;
  s.state = cycle_.supervisor().state();
  s.fault = cycle_.supervisor().fault();
  s.u_applied = {0.0, 0.0};
  live_.store(s);
  running_.store(false, std::memory_order_release);
}

void RtLoop::publish(const CycleRecord& rec) noexcept {
  LiveStatus s;
  s.running = true;
  s.cycles = rec.sample + 1;
  s.sample = rec.sample;
  s.t_s = rec.t_s;
  s.y = rec.y;
  s.u_applied = rec.u_applied;
  s.state = rec.state;
  s.fault = rec.fault;
  s.controlled = rec.controlled;
  s.law_status = rec.law_status;
  s.setpoint_deg = rec.setpoint_deg;
  s.tip_mm = rec.truth.tip_mm;
  s.overruns = overruns_;
  s.telemetry_dropped = telemetry_ ? telemetry_->stats().dropped : 0;
  s.wake_late_max_us = wake_hist_.count() > 0 ? wake_hist_.max() : 0.0;
  s.compute_max_us = compute_hist_.count() > 0 ? compute_hist_.max() : 0.0;
  live_.store(s);
}

void RtLoop::run_cycles() noexcept {
  const bool stepped = options_.mode == LoopMode::kStepped;
  const std::int64_t period = period_ns_;
  // Sample 0 is one period after the start: the setup above has had time to settle.
  const std::int64_t t0 = rt::now_ns() + (stepped ? 0 : period);
  std::int64_t next = t0;
  bool last_sample = false;
  for (;;) {
    CycleInput in{.sample = next_sample_};
    if (stepped) {
      in.t_s = static_cast<double>(next_sample_) * period_s_;
      in.wake_ns = rt::now_ns();
    } else {
      // The previous sample ran past this deadline: it overran its period even if this wake
      // is less than a period late (a steady 1.5 Ts cycle never wakes a full period late).
      const bool missed = rt::now_ns() >= next;
      rt::sleep_until_ns(next);
      const std::int64_t wake = rt::now_ns();
      const std::int64_t late = wake - next;
      in.t_s = static_cast<double>(next - t0) * kNsToS;
      in.wake_late_us = static_cast<double>(late) * kNsToUs;
      in.wake_ns = wake;
      if (missed || late > period) {
        // Re-anchor instead of catching up: a burst of back-to-back cycles would feed the DMC
        // stale moves.
        in.overrun = true;
        ++overruns_;
        next = wake;
      }
    }
    // Decided after the wake, so a stop zeroes the outputs within one period, in a sample that
    // is recorded: leaving after the last controlled sample would zero them in make_safe()
    // unrecorded, and the telemetry would end on a driven row.
    if (!last_sample) {
      if (stop_requested()) {
        exit_ =
            stop_.load(std::memory_order_relaxed) ? LoopExit::kStopRequested : LoopExit::kSignal;
        last_sample = true;
      } else if (max_cycles_ != 0 && next_sample_ + 1 >= max_cycles_) {
        exit_ = LoopExit::kDurationElapsed;
        last_sample = true;
      }
      if (last_sample) cycle_.request_disarm();
    }
    if (const std::uint64_t seq = setpoint_seq_.load(std::memory_order_acquire);
        seq != setpoint_seen_) {
      setpoint_seen_ = seq;
      (void)cycle_.set_setpoint(setpoint_request_.load(std::memory_order_relaxed));
    }
    if (arm_request_.load(std::memory_order_relaxed) &&
        arm_request_.exchange(false, std::memory_order_acq_rel)) {
      cycle_.request_arm();
    }
    if (telemetry_ != nullptr && !cycle_.faulted()) {
      // A run whose record cannot be kept is not worth continuing: end it as a fault, in a
      // sample of its own that zeroes the outputs (a disk that fills up ends the run safely).
      if (const int err = telemetry_->write_error(); err != 0) {
        cycle_.trip({.fault = Fault::kTelemetryWrite, .count = static_cast<std::uint64_t>(err)},
                    in.sample, in.t_s);
        publish(cycle_.last());
        ++next_sample_;
        exit_ = LoopExit::kFault;
        return;
      }
    }
    const CycleRecord& rec = cycle_.step(in);
    wake_hist_.add(rec.wake_late_us);
    compute_hist_.add(rec.compute_us);
    heartbeat_.fetch_add(1, std::memory_order_relaxed);
    publish(rec);
    ++next_sample_;
    if (cycle_.faulted()) {
      exit_ = LoopExit::kFault;
      return;
    }
    if (last_sample) return;
    next += period;
  }
}

LoopExit RtLoop::wait() noexcept {
  if (!started_ || joined_) return exit_;
  pthread_join(thread_, nullptr);
  joined_ = true;
  dma_latency_.release();
  cpu_exclusion_.release();
  try {
    if (telemetry_) telemetry_->close();
  } catch (const std::exception& e) {
    telemetry_error_ = e.what();
    spdlog::error("{}", telemetry_error_);
  }
  if (cycle_.faulted()) {
    try {
      fault_report_ = make_fault_report(cycle_, internal_error_);
      if (!out_dir_.empty()) {
        const std::filesystem::path file = out_dir_ / options_.fault_report_file;
        write_fault_report(*fault_report_, file, options_.truth != nullptr);
        fault_report_path_ = file;
      }
    } catch (const std::exception& e) {
      spdlog::error("{}", e.what());
    }
  }
  // Only now: a second Ctrl-C or SIGTERM while the CSV's tail and the report were being written
  // would otherwise take the default action and cut them short.
  if (signals_installed_) {
    uninstall_stop_signals();
    signals_installed_ = false;
  }
  return exit_;
}

LoopStats RtLoop::stats() const {
  LoopStats s;
  s.period_us = static_cast<double>(period_ns_) * kNsToUs;
  s.rt = rt_report_;
  if (telemetry_) {
    const TelemetryStats t = telemetry_->stats();
    s.telemetry_dropped = t.dropped;
    s.telemetry_written = t.written;
  }
  if (!joined_) {
    const LiveStatus live = live_.load();
    s.cycles = live.cycles;
    s.overruns = live.overruns;
    s.fault = live.fault;
    return s;
  }
  s.cycles = next_sample_;
  s.overruns = overruns_;
  s.wake_latency_us = wake_hist_.summary();
  s.compute_us = compute_hist_.summary();
  s.telemetry_error = telemetry_error_;
  s.exit = exit_;
  s.fault = cycle_.supervisor().fault();
  return s;
}

}  // namespace flexctl::runtime
