#include "flexctl/runtime/rt.hpp"

#include <alloca.h>
#include <dirent.h>
#include <fcntl.h>
#include <linux/capability.h>
#include <malloc.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <memory>
#include <system_error>
#include <utility>

namespace flexctl::runtime::rt {

namespace {

constexpr std::int64_t kNsPerS = 1'000'000'000;
constexpr const char* kDmaLatencyDevice = "/dev/cpu_dma_latency";

std::string rlim_text(rlim_t v) {
  return v == RLIM_INFINITY ? std::string("unlimited") : std::to_string(v);
}

std::string join(const std::vector<std::string>& parts, const char* sep) {
  std::string out;
  for (std::size_t i = 0; i < parts.size(); ++i) {
    if (i > 0) out += sep;
    out += parts[i];
  }
  return out;
}

std::size_t page_size() noexcept {
  const long p = sysconf(_SC_PAGESIZE);
  return p > 0 ? static_cast<std::size_t>(p) : 4096u;
}

/// Calls `f(tid)` for every thread of the process (/proc/self/task). Allocates nothing itself.
template <class F>
void for_each_thread(F&& f) {
  const std::unique_ptr<DIR, int (*)(DIR*)> d(::opendir("/proc/self/task"), &::closedir);
  if (!d) return;
  while (const dirent* e = ::readdir(d.get())) {
    char* end = nullptr;
    const long tid = std::strtol(e->d_name, &end, 10);
    if (end != e->d_name && *end == '\0' && tid > 0) f(static_cast<pid_t>(tid));
  }
}

/// "flexctl-telem (1234)": the thread's name from /proc and its id, for messages.
std::string thread_label(pid_t tid) {
  std::string name;
  const std::string path = "/proc/self/task/" + std::to_string(tid) + "/comm";
  if (std::FILE* f = std::fopen(path.c_str(), "r")) {
    char buf[32] = {};
    if (std::fgets(buf, sizeof buf, f) != nullptr) name = buf;
    std::fclose(f);
  }
  while (!name.empty() && name.back() == '\n') name.pop_back();
  return (name.empty() ? std::string("thread") : name) + " (" + std::to_string(tid) + ")";
}

/// The calling thread may run on a CPU other than `cpu`.
bool another_cpu_allowed(int cpu) noexcept {
  cpu_set_t own;
  if (sched_getaffinity(0, sizeof own, &own) != 0) return true;
  CPU_CLR(static_cast<std::size_t>(cpu), &own);
  return CPU_COUNT(&own) > 0;
}

}  // namespace

bool cpu_available(int cpu) noexcept {
  if (cpu < 0 || cpu >= CPU_SETSIZE) return false;
  const auto c = static_cast<std::size_t>(cpu);
  cpu_set_t own;
  if (sched_getaffinity(0, sizeof own, &own) != 0) return false;
  if (CPU_ISSET(c, &own)) return true;
  // Not in our affinity, which isolcpus= makes the normal case for the isolated loop CPU: the
  // kernel still grants it to whoever asks, and asking is the only sure test.
  cpu_set_t one;
  CPU_ZERO(&one);
  CPU_SET(c, &one);
  if (sched_setaffinity(0, sizeof one, &one) != 0) return false;
  (void)sched_setaffinity(0, sizeof own, &own);
  return true;
}

CpuExclusion::~CpuExclusion() { release(); }

CpuExclusion::CpuExclusion(CpuExclusion&& other) noexcept
    : cpu_(std::exchange(other.cpu_, -1)), give_back_(std::exchange(other.give_back_, false)) {}

CpuExclusion& CpuExclusion::operator=(CpuExclusion&& other) noexcept {
  if (this != &other) {
    release();
    cpu_ = std::exchange(other.cpu_, -1);
    give_back_ = std::exchange(other.give_back_, false);
  }
  return *this;
}

RtResult CpuExclusion::acquire(int cpu) {
  release();
  if (cpu < 0 || cpu >= CPU_SETSIZE) {
    return {false, "loop.cpu " + std::to_string(cpu) + " is not a CPU number"};
  }
  const auto c = static_cast<std::size_t>(cpu);
  cpu_set_t own;
  give_back_ = sched_getaffinity(0, sizeof own, &own) == 0 && CPU_ISSET(c, &own);
  cpu_ = cpu;
  // A thread created while the list is read inherits its creator's affinity, changed already or
  // not yet: go over the list again until a pass moves nobody.
  constexpr int kMaxPasses = 4;
  for (int pass = 0; pass < kMaxPasses; ++pass) {
    bool moved = false;
    for_each_thread([&](pid_t tid) noexcept {
      cpu_set_t set;
      if (sched_getaffinity(tid, sizeof set, &set) != 0 || !CPU_ISSET(c, &set)) return;
      if (CPU_COUNT(&set) == 1) return;  // nowhere else to go; reported below
      CPU_CLR(c, &set);
      moved = sched_setaffinity(tid, sizeof set, &set) == 0 || moved;
    });
    if (!moved) break;
  }
  std::vector<std::string> stuck;
  for_each_thread([&](pid_t tid) {
    cpu_set_t set;
    if (sched_getaffinity(tid, sizeof set, &set) != 0 || !CPU_ISSET(c, &set)) return;
    stuck.push_back(thread_label(tid) +
                    (CPU_COUNT(&set) == 1 ? ": allowed on no other CPU" : ": affinity refused"));
  });
  if (stuck.empty()) return {};
  return {false, "threads still share loop.cpu " + std::to_string(cpu) +
                     " with the loop: " + join(stuck, ", ")};
}

void CpuExclusion::release() noexcept {
  if (cpu_ < 0) return;
  const auto c = static_cast<std::size_t>(cpu_);
  if (give_back_) {
    for_each_thread([c](pid_t tid) noexcept {
      cpu_set_t set;
      if (sched_getaffinity(tid, sizeof set, &set) != 0 || CPU_ISSET(c, &set)) return;
      CPU_SET(c, &set);
      (void)sched_setaffinity(tid, sizeof set, &set);
    });
  }
  cpu_ = -1;
  give_back_ = false;
}

std::int64_t now_ns() noexcept {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * kNsPerS + ts.tv_nsec;
}

void sleep_until_ns(std::int64_t deadline_ns) noexcept {
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(deadline_ns / kNsPerS);
  ts.tv_nsec = static_cast<long>(deadline_ns % kNsPerS);
  // Absolute deadline: a signal that interrupts the sleep costs nothing, just sleep again.
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

RtLimits probe_limits() noexcept {
  RtLimits l;
  __user_cap_header_struct header{};
  header.version = _LINUX_CAPABILITY_VERSION_3;
  header.pid = 0;
  __user_cap_data_struct data[_LINUX_CAPABILITY_U32S_3]{};
  if (syscall(SYS_capget, &header, data) == 0) {
    const auto has = [&](unsigned cap) {
      return ((data[cap / 32].effective >> (cap % 32)) & 1u) != 0;
    };
    l.cap_sys_nice = has(CAP_SYS_NICE);
    l.cap_ipc_lock = has(CAP_IPC_LOCK);
  }
  rlimit r{};
  if (getrlimit(RLIMIT_RTPRIO, &r) == 0) {
    l.rtprio_soft = r.rlim_cur;
    l.rtprio_hard = r.rlim_max;
  }
  if (getrlimit(RLIMIT_MEMLOCK, &r) == 0) {
    l.memlock_soft_bytes = r.rlim_cur;
    l.memlock_hard_bytes = r.rlim_max;
  }
  return l;
}

std::string fifo_denial(int priority, const RtLimits& limits) {
  if (limits.cap_sys_nice) return {};
  if (limits.rtprio_soft == RLIM_INFINITY || limits.rtprio_soft >= static_cast<rlim_t>(priority)) {
    return {};
  }
  const std::string p = std::to_string(priority);
  return "SCHED_FIFO priority " + p +
         " needs CAP_SYS_NICE (not in the effective set) or RLIMIT_RTPRIO >= " + p + " (soft " +
         rlim_text(limits.rtprio_soft) + ", hard " + rlim_text(limits.rtprio_hard) +
         "); set LimitRTPRIO=" + p + " in the unit or `ulimit -r " + p + "`";
}

RtResult lock_memory() {
  const RtLimits l = probe_limits();
  if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0) return {};
  const int err = errno;
  return {false, std::string("mlockall(MCL_CURRENT | MCL_FUTURE) failed: ") + std::strerror(err) +
                     "; RLIMIT_MEMLOCK is " + rlim_text(l.memlock_soft_bytes) + " bytes (soft), " +
                     rlim_text(l.memlock_hard_bytes) + " (hard), CAP_IPC_LOCK " +
                     (l.cap_ipc_lock ? "held" : "not held") +
                     "; set LimitMEMLOCK=infinity in the unit or `ulimit -l unlimited`"};
}

__attribute__((noinline)) std::size_t prefault_stack(std::size_t kib) noexcept {
  std::size_t bytes = kib * 1024;
  // Never touch beyond the stack: static TLS (large under sanitizers) and the frames above us
  // already use part of it. Margin for the frames below and for signal delivery.
  constexpr std::size_t kMargin = 64 * 1024;
  pthread_attr_t attr;
  if (pthread_getattr_np(pthread_self(), &attr) == 0) {
    void* low = nullptr;
    std::size_t size = 0;
    if (pthread_attr_getstack(&attr, &low, &size) == 0) {
      const auto bottom = reinterpret_cast<std::uintptr_t>(low);
      // The frame address is on the real stack even when a sanitizer moves locals elsewhere.
      const auto here = reinterpret_cast<std::uintptr_t>(__builtin_frame_address(0));
      const std::size_t room = here > bottom + kMargin ? here - bottom - kMargin : 0;
      bytes = std::min(bytes, room);
    }
    pthread_attr_destroy(&attr);
  }
  if (bytes == 0) return 0;
  auto* p = static_cast<volatile unsigned char*>(alloca(bytes));
  const std::size_t page = page_size();
  for (std::size_t i = 0; i < bytes; i += page) p[i] = 0;
  return bytes;
}

void retain_freed_heap() noexcept {
  mallopt(M_TRIM_THRESHOLD, -1);
  mallopt(M_MMAP_MAX, 0);
}

void prefault_heap(std::size_t bytes) noexcept {
  // Freed memory stays in the process and big blocks come from the (locked) heap, not from a
  // fresh mmap that would fault on first touch in the loop.
  retain_freed_heap();
  if (bytes == 0) return;
  auto* p = static_cast<volatile unsigned char*>(std::malloc(bytes));
  if (p == nullptr) return;
  const std::size_t page = page_size();
  for (std::size_t i = 0; i < bytes; i += page) p[i] = 0;
  std::free(const_cast<unsigned char*>(p));
}

DmaLatencyRequest::~DmaLatencyRequest() { release(); }

DmaLatencyRequest::DmaLatencyRequest(DmaLatencyRequest&& other) noexcept
    : fd_(std::exchange(other.fd_, -1)) {}

DmaLatencyRequest& DmaLatencyRequest::operator=(DmaLatencyRequest&& other) noexcept {
  if (this != &other) {
    release();
    fd_ = std::exchange(other.fd_, -1);
  }
  return *this;
}

RtResult DmaLatencyRequest::acquire() {
  if (held()) return {};
  const int fd = ::open(kDmaLatencyDevice, O_RDWR | O_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    return {false, std::string("cannot open ") + kDmaLatencyDevice + ": " + std::strerror(err) +
                       " (root-only by default; a udev rule can give the service's group "
                       "write access)"};
  }
  const std::int32_t zero_us = 0;
  if (::write(fd, &zero_us, sizeof zero_us) != static_cast<ssize_t>(sizeof zero_us)) {
    const int err = errno;
    ::close(fd);
    return {false,
            std::string("cannot write 0 to ") + kDmaLatencyDevice + ": " + std::strerror(err)};
  }
  fd_ = fd;
  return {};
}

void DmaLatencyRequest::release() noexcept {
  if (fd_ >= 0) {
    ::close(fd_);
    fd_ = -1;
  }
}

RtThread start_rt_thread(const RtThreadConfig& cfg, void* (*entry)(void*), void* arg) {
  const int prio_min = sched_get_priority_min(SCHED_FIFO);
  const int prio_max = sched_get_priority_max(SCHED_FIFO);
  if (cfg.priority < prio_min || cfg.priority > prio_max) {
    throw std::invalid_argument("loop.priority (" + std::to_string(cfg.priority) + ") must be in " +
                                std::to_string(prio_min) + ".." + std::to_string(prio_max));
  }
  if (cfg.cpu >= CPU_SETSIZE) {
    throw std::invalid_argument("loop.cpu (" + std::to_string(cfg.cpu) + ") must be below " +
                                std::to_string(CPU_SETSIZE));
  }

  const bool enforce = cfg.policy == config::RealtimePolicy::kEnforce;
  const RtLimits limits = probe_limits();
  std::vector<std::string> problems;
  RtThread t;

  if (cfg.lock_memory) {
    if (!limits.cap_ipc_lock && limits.memlock_soft_bytes != RLIM_INFINITY) {
      // With a finite limit, MCL_FUTURE makes every allocation fail once the limit is reached;
      // better not to lock than to turn a later allocation into a crash.
      problems.push_back("memory not locked: RLIMIT_MEMLOCK is " +
                         rlim_text(limits.memlock_soft_bytes) + " bytes (soft), " +
                         rlim_text(limits.memlock_hard_bytes) +
                         " (hard) and CAP_IPC_LOCK is not held; set LimitMEMLOCK=infinity in "
                         "the unit or `ulimit -l unlimited`");
    } else if (const RtResult r = lock_memory(); r) {
      t.report.memory_locked = true;
    } else {
      problems.push_back(r.message);
    }
  }
  prefault_heap(cfg.prefault_heap_bytes);
  if (cfg.hold_dma_latency) {
    if (const RtResult r = t.dma_latency.acquire(); r) {
      t.report.dma_latency_held = true;
    } else {
      problems.push_back(r.message);
    }
  }
  std::string denial = fifo_denial(cfg.priority, limits);
  const bool want_fifo = denial.empty();
  if (!want_fifo) problems.push_back(std::move(denial));

  cpu_set_t cpus;
  CPU_ZERO(&cpus);
  bool pin = false;
  bool exclude = false;
  if (cfg.cpu >= 0) {
    if (cpu_available(cfg.cpu)) {
      CPU_SET(static_cast<std::size_t>(cfg.cpu), &cpus);
      pin = true;
      if (cfg.exclude_others_from_cpu) {
        exclude = another_cpu_allowed(cfg.cpu);
        if (!exclude) {
          problems.push_back("loop.cpu " + std::to_string(cfg.cpu) +
                             " is the only CPU this process may use, so its other threads "
                             "(telemetry, the service) share it with the loop; allow another CPU");
        }
      }
    } else {
      problems.push_back("loop.cpu " + std::to_string(cfg.cpu) +
                         " is not in the CPU set this process may use");
    }
  }

  if (enforce && !problems.empty()) {
    throw RtPolicyError("realtime: enforce refuses to start the loop: " + join(problems, "; "));
  }
  if (exclude) {
    if (RtResult r = t.cpu_exclusion.acquire(cfg.cpu); r) {
      t.report.helpers_off_cpu = true;
    } else if (enforce) {
      throw RtPolicyError("realtime: enforce refuses to start the loop: " + r.message);
    } else {
      problems.push_back(std::move(r.message));
    }
  }

  const auto create = [&](bool fifo) {
    pthread_attr_t attr;
    pthread_attr_init(&attr);
    pthread_attr_setstacksize(&attr, cfg.stack_bytes);
    if (fifo) {
      // Set before the thread exists: it never runs a single instruction at normal priority.
      sched_param sp{};
      sp.sched_priority = cfg.priority;
      pthread_attr_setinheritsched(&attr, PTHREAD_EXPLICIT_SCHED);
      pthread_attr_setschedpolicy(&attr, SCHED_FIFO);
      pthread_attr_setschedparam(&attr, &sp);
    }
    if (pin) pthread_attr_setaffinity_np(&attr, sizeof cpus, &cpus);
    const int rc = pthread_create(&t.handle, &attr, entry, arg);
    pthread_attr_destroy(&attr);
    return rc;
  };

  int rc = create(want_fifo);
  if (rc == EPERM && want_fifo) {
    std::string why = "SCHED_FIFO priority " + std::to_string(cfg.priority) +
                      " refused by the kernel (EPERM) although " +
                      (limits.cap_sys_nice ? std::string("CAP_SYS_NICE is held")
                                           : "RLIMIT_RTPRIO is " + rlim_text(limits.rtprio_soft)) +
                      ": the cgroup has no real-time budget (cpu.rt_runtime_us)";
    if (enforce) throw RtPolicyError("realtime: enforce refuses to start the loop: " + why);
    problems.push_back(std::move(why));
    rc = create(false);
  }
  if (rc != 0)
    throw std::system_error(rc, std::generic_category(), "cannot create the loop thread");

  int policy = 0;
  sched_param sp{};
  if (pthread_getschedparam(t.handle, &policy, &sp) == 0 && policy == SCHED_FIFO) {
    t.report.sched_fifo = true;
    t.report.priority = sp.sched_priority;
  }
  t.report.cpu = pin ? cfg.cpu : -1;
  t.report.warnings = std::move(problems);
  return t;
}

}  // namespace flexctl::runtime::rt
