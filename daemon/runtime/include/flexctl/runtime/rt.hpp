#pragma once

/// @file
/// Real-time utilities of the loop thread: memory locking and prefaulting, the CPU DMA latency
/// request, SCHED_FIFO threads with attributes set before the thread starts, the monotonic clock
/// and absolute-deadline sleeping, and the `realtime: enforce | best_effort` policy.

#include <pthread.h>
#include <sys/resource.h>

#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "flexctl/config/config.hpp"

namespace flexctl::runtime::rt {

/// Outcome of a setup step: ok, or a sentence that names the limit or capability at fault.
struct RtResult {
  bool ok = true;
  std::string message;  ///< empty when ok
  explicit operator bool() const noexcept { return ok; }
};

/// CLOCK_MONOTONIC now [ns]. @note Real-time safe (vDSO, no syscall on x86-64 and arm64).
[[nodiscard]] std::int64_t now_ns() noexcept;

/// Sleeps until the absolute CLOCK_MONOTONIC time `deadline_ns` (clock_nanosleep with
/// TIMER_ABSTIME), resuming after signal interruptions. Returns at once for a past deadline.
/// @note Real-time safe.
void sleep_until_ns(std::int64_t deadline_ns) noexcept;

/// The limits and capabilities that decide whether SCHED_FIFO and mlockall are allowed.
struct RtLimits {
  bool cap_sys_nice = false;      ///< CAP_SYS_NICE in the effective set
  bool cap_ipc_lock = false;      ///< CAP_IPC_LOCK in the effective set
  rlim_t rtprio_soft = 0;         ///< RLIMIT_RTPRIO soft limit (RLIM_INFINITY = unlimited)
  rlim_t rtprio_hard = 0;         ///< RLIMIT_RTPRIO hard limit
  rlim_t memlock_soft_bytes = 0;  ///< RLIMIT_MEMLOCK soft limit [bytes]
  rlim_t memlock_hard_bytes = 0;  ///< RLIMIT_MEMLOCK hard limit [bytes]
};

/// Reads the calling thread's capabilities (capget) and the process rlimits.
/// @note Not real-time safe.
[[nodiscard]] RtLimits probe_limits() noexcept;

/// Why SCHED_FIFO at `priority` is not allowed, e.g. "SCHED_FIFO priority 80 needs
/// CAP_SYS_NICE (not in the effective set) or RLIMIT_RTPRIO >= 80 (soft 0, hard 0); set
/// LimitRTPRIO=80 in the unit or `ulimit -r 80`"; empty when it is allowed.
[[nodiscard]] std::string fifo_denial(int priority, const RtLimits& limits);

/// mlockall(MCL_CURRENT | MCL_FUTURE). On failure the message gives errno and the
/// RLIMIT_MEMLOCK values (and whether CAP_IPC_LOCK is held). @note Not real-time safe.
[[nodiscard]] RtResult lock_memory();

/// Touches `kib` KiB of the calling thread's stack so the loop never page-faults on it, at most
/// what is left of the stack below the caller minus a 64 KiB margin. Returns the bytes touched.
/// Call on the real-time thread before the loop. @note Not real-time safe (call once, first).
std::size_t prefault_stack(std::size_t kib) noexcept;

/// Keeps freed heap memory in the process: no trimming and no mmap for large blocks (glibc
/// mallopt), so a block freed and allocated again reuses pages that are already mapped instead
/// of faulting in fresh ones (costly on a paravirtualised guest: docs/benchmarks.md, "Page
/// faults"). Process-wide.
/// @note Not real-time safe.
void retain_freed_heap() noexcept;

/// retain_freed_heap(), then touches `bytes` of heap so later setup allocations do not
/// page-fault. Process-wide. @note Not real-time safe.
void prefault_heap(std::size_t bytes) noexcept;

/// Holds /dev/cpu_dma_latency at 0 us for its lifetime (the PM QoS request lasts while the file
/// descriptor is open). Movable, not copyable.
class DmaLatencyRequest {
 public:
  DmaLatencyRequest() = default;
  ~DmaLatencyRequest();
  DmaLatencyRequest(DmaLatencyRequest&& other) noexcept;
  DmaLatencyRequest& operator=(DmaLatencyRequest&& other) noexcept;
  DmaLatencyRequest(const DmaLatencyRequest&) = delete;
  DmaLatencyRequest& operator=(const DmaLatencyRequest&) = delete;

  /// Opens the device and writes 0. The message names the device and errno on failure.
  [[nodiscard]] RtResult acquire();
  /// Closes the descriptor (ends the request). Idempotent.
  void release() noexcept;
  [[nodiscard]] bool held() const noexcept { return fd_ >= 0; }

 private:
  int fd_ = -1;
};

/// Keeps every other thread of the process off one CPU, the real-time thread's, while held. On a
/// kernel without PREEMPT_RT a thread inside a system call can hold off the wake-up of a higher
/// priority thread on its CPU, so the loop's CPU is for the loop alone: `acquire` takes the CPU
/// out of the affinity of every thread the process has (threads created later inherit their
/// creator's affinity, so they stay off it too); `release` gives it back to every thread that
/// lacks it, if the acquiring thread had it (a CPU left out of every affinity by `isolcpus=`
/// stays out). Movable, not copyable; the destructor releases.
class CpuExclusion {
 public:
  CpuExclusion() = default;
  ~CpuExclusion();
  CpuExclusion(CpuExclusion&& other) noexcept;
  CpuExclusion& operator=(CpuExclusion&& other) noexcept;
  CpuExclusion(const CpuExclusion&) = delete;
  CpuExclusion& operator=(const CpuExclusion&) = delete;

  /// Moves every thread of the process off `cpu` (held afterwards, even on failure, so that
  /// release() undoes what was done). The message names the threads that only `cpu` is
  /// allowed for (they keep it) or the error. @note Not real-time safe.
  [[nodiscard]] RtResult acquire(int cpu);
  /// Gives the CPU back (see the class comment). Idempotent. @note Not real-time safe.
  void release() noexcept;
  /// The CPU kept free, -1 when not held.
  [[nodiscard]] int cpu() const noexcept { return cpu_; }

 private:
  int cpu_ = -1;
  bool give_back_ = false;  // the acquiring thread was allowed on the CPU
};

/// Whether this process may pin a thread to `cpu`: in the calling thread's affinity, or
/// accepted by the kernel when asked for (a CPU that `isolcpus=` leaves out of every default
/// affinity can still be asked for). @note Not real-time safe (may migrate the caller briefly).
[[nodiscard]] bool cpu_available(int cpu) noexcept;

/// What the real-time setup achieved; `warnings` explains every shortfall (best_effort).
struct RtReport {
  bool sched_fifo = false;        ///< the loop thread runs SCHED_FIFO
  int priority = 0;               ///< its SCHED_FIFO priority (0 when not FIFO)
  int cpu = -1;                   ///< CPU it is pinned to, -1 when not pinned
  bool helpers_off_cpu = false;   ///< every other thread is kept off `cpu` (CpuExclusion)
  bool memory_locked = false;     ///< mlockall succeeded
  bool dma_latency_held = false;  ///< /dev/cpu_dma_latency is held at 0
  std::vector<std::string> warnings;
};

/// Thrown by `start_rt_thread` under `realtime: enforce` when a requirement cannot be met; the
/// message lists every missing capability or limit with its value.
class RtPolicyError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Settings of one real-time thread.
struct RtThreadConfig {
  config::RealtimePolicy policy = config::RealtimePolicy::kBestEffort;
  int priority = 80;                           ///< SCHED_FIFO priority (`loop.priority`)
  int cpu = -1;                                ///< CPU to pin to (`loop.cpu`), -1 = none
  std::size_t stack_bytes = 1u << 20;          ///< thread stack size [bytes]
  std::size_t prefault_heap_bytes = 8u << 20;  ///< heap to touch after mlockall [bytes]
  bool lock_memory = true;                     ///< mlockall before the thread starts
  bool hold_dma_latency = true;                ///< hold /dev/cpu_dma_latency at 0
  bool exclude_others_from_cpu = true;         ///< with `cpu` >= 0: CpuExclusion while it runs
};

/// A started real-time thread and the resources it holds.
struct RtThread {
  pthread_t handle{};
  RtReport report;
  DmaLatencyRequest dma_latency;
  CpuExclusion cpu_exclusion;  ///< release it after joining the thread
};

/// Locks memory, prefaults the heap, requests zero DMA latency, moves the process's other threads
/// off `cpu` (when set) and starts `entry(arg)` on a thread whose SCHED_FIFO priority and CPU
/// affinity are set in its attributes before it runs (PTHREAD_EXPLICIT_SCHED). `kEnforce`: any
/// requirement missing (SCHED_FIFO, mlockall, the latency request, the CPU, another CPU for the
/// other threads) throws RtPolicyError naming all of them and nothing is started.
/// `kBestEffort`: each shortfall becomes a warning and the thread runs with what was granted.
/// @throws std::invalid_argument on a priority outside 1..99 or a cpu beyond the CPU set size,
/// std::system_error when the thread cannot be created at all. @note Not real-time safe.
[[nodiscard]] RtThread start_rt_thread(const RtThreadConfig& cfg, void* (*entry)(void*), void* arg);

}  // namespace flexctl::runtime::rt
