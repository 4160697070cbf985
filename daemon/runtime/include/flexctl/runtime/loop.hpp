#pragma once

/// @file
/// The control loop: a thread that runs ControlCycle at the configured period, waking by
/// absolute deadlines (real-time mode), or as fast as it can with t = k Ts (stepped mode).
///
/// Lifecycle: construct (opens the telemetry file, allocates everything) -> optionally `arm()`
/// -> `start()` (real-time setup under the configured policy, then the thread) -> `wait()`
/// (joins, closes telemetry, writes the fault report) -> `stats()`, `last_fault()`. The loop
/// ends on `request_stop()`, SIGINT/SIGTERM, the end of the requested duration, a supervisor
/// fault or an exception in the thread; every one of these leaves through `daq.make_safe()`.
/// A stop, a signal or the end of the duration takes effect in a sample, the last one: it reads
/// and checks as usual, then writes 0 V to every output (supervisor back to SAFE) and is recorded,
/// so the telemetry's last row shows the outputs at rest. A fault does the same in the sample
/// that found it. `duration_s` runs round(duration_s / Ts) samples, the last of them at 0 V.
///
/// Overrun: a sample whose deadline had already passed when the loop went to sleep for it (the
/// previous sample's work ran past its period) or that woke more than one period late. Overruns
/// are counted, flagged in the record (the supervisor trips on `loop.overrun_burst` in a row)
/// and re-anchor the schedule at the wake time instead of catching up.
///
/// Exit code mapping (`exit_code`): 0 clean end (stop, signal, duration), 3 fault (outputs were
/// zeroed), 1 internal error (exception in the loop thread; outputs were zeroed too).

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include "flexctl/config/config.hpp"
#include "flexctl/hal/daq.hpp"
#include "flexctl/runtime/cycle.hpp"
#include "flexctl/runtime/fault_report.hpp"
#include "flexctl/runtime/latency.hpp"
#include "flexctl/runtime/law.hpp"
#include "flexctl/runtime/record_sink.hpp"
#include "flexctl/runtime/rt.hpp"
#include "flexctl/runtime/seqlock.hpp"
#include "flexctl/runtime/supervisor.hpp"
#include "flexctl/runtime/telemetry.hpp"
#include "flexctl/runtime/truth_probe.hpp"

namespace flexctl::runtime {

/// How the loop paces itself.
enum class LoopMode : std::uint8_t {
  kRealTime,  ///< clock_nanosleep to absolute deadlines under the real-time policy
  kStepped,   ///< no sleeping, no real-time setup: t = k Ts, as fast as the cycle runs
};

/// Why the loop ended.
enum class LoopExit : std::uint8_t {
  kNotRun,           ///< not started, or still running
  kStopRequested,    ///< request_stop()
  kSignal,           ///< SIGINT or SIGTERM
  kDurationElapsed,  ///< the requested duration ran out
  kFault,            ///< the supervisor latched a fault
  kInternalError,    ///< an exception reached the loop wrapper
};

/// "not_run", "stop_requested", "signal", "duration_elapsed", "fault", "internal_error".
/// @note Real-time safe.
[[nodiscard]] std::string_view to_string(LoopExit e) noexcept;

/// Process exit code of a loop outcome: 0 clean (stop, signal, duration, not run), 3 fault,
/// 1 internal error. @note Real-time safe.
[[nodiscard]] int exit_code(LoopExit e) noexcept;

/// Final statistics of a run (`run --json` prints the `loop` object from them).
struct LoopStats {
  double period_us = 0.0;               ///< Ts [us]
  std::uint64_t cycles = 0;             ///< samples run
  std::uint64_t overruns = 0;           ///< overran samples (file comment), each re-anchored
  Percentiles wake_latency_us;          ///< wake time minus deadline [us] (0 in stepped mode)
  Percentiles compute_us;               ///< wake to outputs written [us]
  std::uint64_t telemetry_dropped = 0;  ///< records the ring refused (gaps in `sample`)
  std::uint64_t telemetry_written = 0;  ///< CSV rows written
  std::string telemetry_error;          ///< why the CSV is incomplete (disk full...), else empty
  LoopExit exit = LoopExit::kNotRun;
  Fault fault = Fault::kNone;
  rt::RtReport rt;  ///< what the real-time setup achieved (real-time mode)
};

/// A snapshot of the running loop, published by the loop thread every sample.
struct LiveStatus {
  bool running = false;      ///< the loop thread is between start and exit
  std::uint64_t cycles = 0;  ///< samples completed
  std::uint64_t sample = 0;  ///< index of the last sample
  double t_s = 0.0;          ///< its scheduled time [s]
  mpc::Vec2 y{};             ///< its measurement [V]
  mpc::Vec2 u_applied{};     ///< its applied outputs at the actuators [V]
  SupervisorState state = SupervisorState::kSafe;
  Fault fault = Fault::kNone;
  bool controlled = false;
  std::uint8_t law_status = 0;  ///< CycleRecord::law_status of the last sample
  double setpoint_deg = 0.0;    ///< CycleRecord::setpoint_deg of the last sample [deg]
  /// The simulated rig's true elastic tip deflection w(L) of the last sample [mm] (its truth
  /// probe); NaN on hardware, which has no such sensor.
  double tip_mm = std::numeric_limits<double>::quiet_NaN();
  std::uint64_t overruns = 0;
  std::uint64_t telemetry_dropped = 0;
  double wake_late_max_us = 0.0;  ///< worst wake lateness so far [us]
  double compute_max_us = 0.0;    ///< worst compute time so far [us]
};

/// Instrumentation called on the loop thread right before the first cycle and right after the
/// last one (before the exit path): an allocation counter, a tracer. A hook that throws takes the
/// internal-error exit path (outputs zeroed, exit code 1).
struct LoopHooks {
  void (*before_cycles)(void* context) = nullptr;
  void (*after_cycles)(void* context) = nullptr;
  void* context = nullptr;
};

/// Everything a run needs beyond the configuration sections.
struct RunOptions {
  LoopMode mode = LoopMode::kRealTime;
  double duration_s = 0.0;  ///< run length [s] (the last sample writes 0 V); 0 = until stopped
  /// Run length in samples, the last of them the 0 V stop sample; when > 0 it replaces
  /// duration_s (a plan of N samples runs N + 1).
  std::uint64_t cycles = 0;
  SensorContext sensors;  ///< see `sensor_context(cfg)`
  /// The plant's truth for the records (the simulated rig's, through the application; nullptr
  /// on hardware). It must outlive the loop. Its presence makes `theta_deg` the true angle.
  const TruthProbe* truth = nullptr;
  /// The joint-angle setpoint [deg] the law starts with (CycleOptions::setpoint_deg); NaN for a
  /// law that follows none.
  double setpoint_deg = std::numeric_limits<double>::quiet_NaN();
  /// Receives every record on the telemetry writer's thread, after its CSV row (the metrics of
  /// the run, for one); needs an output directory. It must outlive wait().
  RecordSink* records = nullptr;
  TelemetryInfo telemetry;  ///< CSV header text (period_s is set from LoopParams)
  std::string telemetry_file = "telemetry.csv";        ///< inside the output directory
  std::string fault_report_file = "fault_report.txt";  ///< inside the output directory
  bool handle_signals = true;            ///< SIGINT/SIGTERM stop the loop while it runs
  std::size_t stack_kib = 1024;          ///< loop thread stack [KiB]
  std::size_t prefault_stack_kib = 512;  ///< stack touched before the first cycle [KiB]
  std::size_t prefault_heap_kib = 8192;  ///< heap touched after mlockall [KiB]
  bool lock_memory = true;               ///< mlockall in real-time mode
  bool hold_dma_latency = true;          ///< hold /dev/cpu_dma_latency at 0 in real-time mode
  LoopHooks hooks;
};

/// The loop. See the file comment for the lifecycle. Thread-safe members: `request_stop`, `arm`,
/// `running`, `live_status`, `heartbeat` (any thread, any time). The rest: the owning thread.
class RtLoop {
 public:
  /// A loop driven by `law`, which the caller owns and which must outlive the loop. Allocates
  /// everything the loop uses and opens `<out_dir>/telemetry.csv` (no telemetry and no fault
  /// report file when `out_dir` is empty).
  /// @throws std::invalid_argument naming the setting (`loop.period_ms`, `supervisor.*`, ...),
  /// std::runtime_error when the output files cannot be created.
  RtLoop(hal::Daq& daq, CycleLaw& law, const config::LoopParams& loop,
         const config::SupervisorParams& supervisor, const config::TelemetryParams& telemetry,
         std::filesystem::path out_dir, RunOptions options = {});
  /// Stops and joins a loop still running (outputs zeroed by the thread's exit path).
  ~RtLoop();
  RtLoop(const RtLoop&) = delete;
  RtLoop& operator=(const RtLoop&) = delete;

  /// Real-time mode: memory lock, heap prefault, DMA latency request, SCHED_FIFO thread with
  /// affinity under `loop.realtime`, and with `loop.cpu` set every other thread of the process
  /// (the caller, the telemetry writer, any other) kept off that CPU until wait() has joined the
  /// loop (rt::CpuExclusion); stepped mode: a plain thread. Installs the SIGINT/SIGTERM
  /// handlers (`RunOptions::handle_signals`).
  /// @throws rt::RtPolicyError under `enforce` (message names the missing capability or limit
  /// with its value; nothing was started, the outputs were never driven), std::logic_error when
  /// called twice, std::system_error when no thread can be created.
  void start();

  /// Joins the loop thread, closes the telemetry file (trailer with the drop count) and writes
  /// the fault report after a fault. Returns why the loop ended; kNotRun if never started.
  /// Idempotent; never throws (telemetry failures go to `stats().telemetry_error`).
  LoopExit wait() noexcept;

  /// Asks the loop to end after the current sample. @note Real-time safe, any thread.
  void request_stop() noexcept { stop_.store(true, std::memory_order_relaxed); }
  /// Asks the supervisor to arm at the next sample (also before start(): the first sample).
  /// @note Real-time safe, any thread.
  void arm() noexcept { arm_request_.store(true, std::memory_order_release); }

  /// Hands the law a new joint-angle setpoint [deg] at the next sample (ControlCycle::
  /// set_setpoint on the loop thread); a later request before that sample replaces it. The
  /// caller checks the value against the configuration's rules. @note Real-time safe, any
  /// thread: one lock-free store.
  void request_setpoint(double theta_sp_deg) noexcept {
    setpoint_request_.store(theta_sp_deg, std::memory_order_relaxed);
    setpoint_seq_.fetch_add(1, std::memory_order_release);
  }

  /// True from start() until the loop thread has left through its exit path (outputs at 0 V).
  [[nodiscard]] bool running() const noexcept { return running_.load(std::memory_order_acquire); }
  /// Latest snapshot, consistent, without locks. @note Any thread; not the loop thread.
  [[nodiscard]] LiveStatus live_status() const noexcept { return live_.load(); }
  /// Increments once per sample; a watchdog thread checks that it advances.
  /// @note Real-time safe, any thread.
  [[nodiscard]] std::uint64_t heartbeat() const noexcept {
    return heartbeat_.load(std::memory_order_relaxed);
  }

  /// Final statistics; complete after wait() (before that, the counters so far and no
  /// percentiles). @note Not real-time safe.
  [[nodiscard]] LoopStats stats() const;
  /// The fault report after a faulted run (also after an internal error), else nullopt.
  /// Valid after wait().
  [[nodiscard]] const std::optional<FaultReport>& last_fault() const noexcept {
    return fault_report_;
  }
  /// Path of the written fault report, empty when none was written.
  [[nodiscard]] const std::filesystem::path& fault_report_path() const noexcept {
    return fault_report_path_;
  }
  /// Path of the telemetry CSV, empty without an output directory.
  [[nodiscard]] std::filesystem::path telemetry_path() const;

 private:
  void finish_setup();
  static void* thread_entry(void* self) noexcept;
  void thread_main() noexcept;
  void run_cycles() noexcept;
  void publish(const CycleRecord& rec) noexcept;
  [[nodiscard]] bool stop_requested() const noexcept;

  hal::Daq& daq_;
  config::LoopParams loop_;
  RunOptions options_;
  std::filesystem::path out_dir_;
  std::int64_t period_ns_;
  double period_s_;
  std::uint64_t max_cycles_;  // 0 = unbounded
  std::unique_ptr<TelemetryWriter> telemetry_;
  ControlCycle cycle_;

  std::atomic<bool> stop_{false};
  std::atomic<bool> arm_request_{false};
  std::atomic<bool> running_{false};
  std::atomic<std::uint64_t> heartbeat_{0};
  std::atomic<double> setpoint_request_{0.0};
  std::atomic<std::uint64_t> setpoint_seq_{0};
  std::uint64_t setpoint_seen_ = 0;  // loop thread: the last request handed over
  SeqLock<LiveStatus> live_;

  // Owned by the loop thread while it runs; read by others after the join.
  std::uint64_t next_sample_ = 0;
  std::uint64_t overruns_ = 0;
  LatencyHistogram wake_hist_;
  LatencyHistogram compute_hist_;
  LoopExit exit_ = LoopExit::kNotRun;
  std::string internal_error_;

  bool started_ = false;
  bool joined_ = false;
  bool signals_installed_ = false;
  pthread_t thread_{};
  rt::RtReport rt_report_;
  rt::DmaLatencyRequest dma_latency_;
  rt::CpuExclusion cpu_exclusion_;  // the other threads kept off loop.cpu until the join
  std::string telemetry_error_;
  std::optional<FaultReport> fault_report_;
  std::filesystem::path fault_report_path_;
};

}  // namespace flexctl::runtime
