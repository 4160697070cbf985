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

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <thread>
#include <type_traits>

#include "flexctl/config/config.hpp"
#include "flexctl/hal/daq.hpp"
#include "flexctl/mpc/scheme.hpp"
#include "flexctl/runtime/cycle.hpp"
#include "flexctl/runtime/fault_report.hpp"
#include "flexctl/runtime/law.hpp"
#include "flexctl/runtime/rt.hpp"
#include "flexctl/runtime/supervisor.hpp"
#include "flexctl/runtime/telemetry.hpp"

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

/// p50 / p99 / max of a latency distribution [us]; NaN when nothing was recorded.
struct Percentiles {
  double p50 = std::numeric_limits<double>::quiet_NaN();
  double p99 = std::numeric_limits<double>::quiet_NaN();
  double max = std::numeric_limits<double>::quiet_NaN();
};

/// Fixed-bin latency histogram: 1 us bins on [0, 1 ms), 100 us bins on [1 ms, 100 ms), one
/// overflow bin. Percentiles are the upper edge of the bin holding them (never above the exact
/// maximum, which is tracked separately), so p50/p99 are conservative to the bin width.
class LatencyHistogram {
 public:
  static constexpr std::size_t kFineBins = 1000;   ///< 1 us each, [0, 1000) us
  static constexpr std::size_t kCoarseBins = 990;  ///< 100 us each, [1000, 100000) us
  static constexpr std::size_t kBins = kFineBins + kCoarseBins + 1;

  /// Adds one value [us]; NaN is ignored, negatives count as 0. @note Real-time safe.
  void add(double us) noexcept;
  /// The q-quantile (0 < q <= 1) [us]; NaN when empty. @note Real-time safe.
  [[nodiscard]] double percentile(double q) const noexcept;
  [[nodiscard]] Percentiles summary() const noexcept;
  [[nodiscard]] std::uint64_t count() const noexcept { return count_; }
  [[nodiscard]] double max() const noexcept;

 private:
  [[nodiscard]] static double upper_edge(std::size_t bin) noexcept;
  std::array<std::uint64_t, kBins> bins_{};
  std::uint64_t count_ = 0;
  double max_ = 0.0;
};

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
  mpc::DmcStatus dmc_status = mpc::DmcStatus::kUnconstrained;
  std::uint64_t overruns = 0;
  std::uint64_t telemetry_dropped = 0;
  double wake_late_max_us = 0.0;  ///< worst wake lateness so far [us]
  double compute_max_us = 0.0;    ///< worst compute time so far [us]
};

/// Single-writer sequence lock over a trivially copyable value stored in relaxed atomic words
/// (no data race, no lock): the writer never waits; a reader retries while a write is in flight.
template <class T>
class SeqLock {
  static_assert(std::is_trivially_copyable_v<T> && std::is_default_constructible_v<T>);
  static constexpr std::size_t kWords = (sizeof(T) + sizeof(std::uint64_t) - 1) / 8;

 public:
  /// @note Real-time safe: wait-free, one writer thread only.
  void store(const T& value) noexcept {
    std::array<std::uint64_t, kWords> w{};
    std::memcpy(w.data(), &value, sizeof(T));
    const std::uint64_t s = seq_.load(std::memory_order_relaxed);
    seq_.store(s + 1, std::memory_order_relaxed);
    std::atomic_thread_fence(std::memory_order_release);
    for (std::size_t i = 0; i < kWords; ++i) words_[i].store(w[i], std::memory_order_relaxed);
    seq_.store(s + 2, std::memory_order_release);
  }

  /// A consistent copy of the last stored value. Any number of readers. Lock-free, not
  /// wait-free. @note Not for the real-time thread (it may retry).
  [[nodiscard]] T load() const noexcept {
    std::array<std::uint64_t, kWords> w{};
    for (;;) {
      const std::uint64_t s1 = seq_.load(std::memory_order_acquire);
      if ((s1 & 1u) != 0) {
        std::this_thread::yield();
        continue;
      }
      for (std::size_t i = 0; i < kWords; ++i) w[i] = words_[i].load(std::memory_order_relaxed);
      std::atomic_thread_fence(std::memory_order_acquire);
      if (seq_.load(std::memory_order_relaxed) == s1) break;
    }
    T value;
    std::memcpy(static_cast<void*>(&value), w.data(), sizeof(T));
    return value;
  }

 private:
  std::atomic<std::uint64_t> seq_{0};
  std::array<std::atomic<std::uint64_t>, kWords> words_{};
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
  /// The DAQ as a SimDaq, for the truth columns (nullptr on hardware). For a real-time run the
  /// caller also calls `set_real_time(true)` on it, so its slow-read faults really sleep.
  const hal::SimDaq* sim = nullptr;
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
  /// Allocates everything the loop uses and opens `<out_dir>/telemetry.csv` (no telemetry and
  /// no fault report file when `out_dir` is empty).
  /// @throws std::invalid_argument naming the setting (`loop.period_ms`, `supervisor.*`, ...),
  /// std::runtime_error when the output files cannot be created.
  RtLoop(hal::Daq& daq, mpc::Scheme& scheme, const config::LoopParams& loop,
         const config::SupervisorParams& supervisor, const config::TelemetryParams& telemetry,
         std::filesystem::path out_dir, RunOptions options = {});
  /// Same, with the cycle driven by any law (identification's PlanLaw), which must outlive it.
  RtLoop(hal::Daq& daq, CycleLaw& law, const config::LoopParams& loop,
         const config::SupervisorParams& supervisor, const config::TelemetryParams& telemetry,
         std::filesystem::path out_dir, RunOptions options = {});
  /// Stops and joins a loop still running (outputs zeroed by the thread's exit path).
  ~RtLoop();
  RtLoop(const RtLoop&) = delete;
  RtLoop& operator=(const RtLoop&) = delete;

  /// Real-time mode: memory lock, heap prefault, DMA latency request, SCHED_FIFO thread with
  /// affinity under `loop.realtime`; stepped mode: a plain thread. Installs the SIGINT/SIGTERM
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
  // Both public constructors: exactly one of scheme (wrapped in scheme_law_) and law is set.
  RtLoop(hal::Daq& daq, mpc::Scheme* scheme, CycleLaw* law, const config::LoopParams& loop,
         const config::SupervisorParams& supervisor, const config::TelemetryParams& telemetry,
         std::filesystem::path out_dir, RunOptions options);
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
  std::optional<SchemeLaw> scheme_law_;  // set when built from a scheme; before cycle_
  ControlCycle cycle_;

  std::atomic<bool> stop_{false};
  std::atomic<bool> arm_request_{false};
  std::atomic<bool> running_{false};
  std::atomic<std::uint64_t> heartbeat_{0};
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
  std::string telemetry_error_;
  std::optional<FaultReport> fault_report_;
  std::filesystem::path fault_report_path_;
};

}  // namespace flexctl::runtime
