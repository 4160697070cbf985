#include "flexctl/runtime/rt.hpp"

#include <dirent.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <linux/capability.h>
#include <sched.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <string>
#include <thread>
#include <vector>

#include "doubles.hpp"
#include "flexctl/runtime/loop.hpp"

namespace flexctl::runtime {
namespace {

using test::ProportionalScheme;
using test::ScriptedDaq;
using ::testing::HasSubstr;

// Exit codes of the forked children (death tests): what they report back.
constexpr int kChildRefused = 42;
constexpr int kChildRanBestEffort = 43;
constexpr int kChildWrongOutcome = 1;

/// Removes capabilities from the calling thread's effective, permitted and inheritable sets.
bool drop_capabilities(std::initializer_list<unsigned> caps) {
  __user_cap_header_struct header{};
  header.version = _LINUX_CAPABILITY_VERSION_3;
  __user_cap_data_struct data[_LINUX_CAPABILITY_U32S_3]{};
  if (syscall(SYS_capget, &header, data) != 0) return false;
  for (unsigned cap : caps) {
    const std::uint32_t mask = ~(1u << (cap % 32));
    data[cap / 32].effective &= mask;
    data[cap / 32].permitted &= mask;
    data[cap / 32].inheritable &= mask;
  }
  return syscall(SYS_capset, &header, data) == 0;
}

bool set_limit(int resource, rlim_t value) {
  const rlimit r{value, value};
  return setrlimit(resource, &r) == 0;
}

config::LoopParams loop_params(config::RealtimePolicy policy, int priority = 80) {
  config::LoopParams p;
  p.period_ms = 2.0;
  p.realtime = policy;
  p.priority = priority;
  p.overrun_burst = 1000;
  return p;
}

RunOptions real_time(double duration_s) {
  RunOptions o;
  o.mode = LoopMode::kRealTime;
  o.duration_s = duration_s;
  o.prefault_heap_kib = 1024;
  return o;
}

// Child of the enforce test: no CAP_SYS_NICE, RLIMIT_RTPRIO 0. Must refuse, never drive.
[[noreturn]] void enforce_without_fifo_child() {
  if (!set_limit(RLIMIT_RTPRIO, 0) || !drop_capabilities({CAP_SYS_NICE})) {
    std::fprintf(stderr, "cannot drop the real-time privileges\n");
    _exit(kChildWrongOutcome);
  }
  ScriptedDaq daq;
  ProportionalScheme scheme;
  RtLoop loop(daq, scheme, loop_params(config::RealtimePolicy::kEnforce), {}, {}, {},
              real_time(0.05));
  loop.arm();
  try {
    loop.start();
  } catch (const rt::RtPolicyError& e) {
    std::fprintf(stderr, "%s\n", e.what());
    const bool never_driven = daq.writes() == 0 && test::last_write_is_zero(daq);
    _exit(never_driven && daq.reads() == 0 ? kChildRefused : kChildWrongOutcome);
  }
  std::fprintf(stderr, "start() did not refuse\n");
  _exit(kChildWrongOutcome);
}

TEST(RtPolicyDeathTest, EnforceWithoutSchedFifoRefusesNamingTheLimit) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_EXIT(enforce_without_fifo_child(), ::testing::ExitedWithCode(kChildRefused),
              "realtime: enforce refuses to start the loop: .*SCHED_FIFO priority 80 needs "
              "CAP_SYS_NICE \\(not in the effective set\\) or RLIMIT_RTPRIO >= 80 \\(soft 0, "
              "hard 0\\)");
}

bool drop_memory_lock() {
  return set_limit(RLIMIT_MEMLOCK, 65536) && drop_capabilities({CAP_IPC_LOCK});
}

// Child: no CAP_IPC_LOCK, RLIMIT_MEMLOCK 64 KiB. Enforce refuses before locking anything.
[[noreturn]] void enforce_without_memlock_child() {
  if (!drop_memory_lock()) {
    std::fprintf(stderr, "cannot drop the memory-lock privileges\n");
    _exit(kChildWrongOutcome);
  }
  ScriptedDaq daq;
  ProportionalScheme scheme;
  RtLoop loop(daq, scheme, loop_params(config::RealtimePolicy::kEnforce, 1), {}, {}, {},
              real_time(0.05));
  try {
    loop.start();
  } catch (const rt::RtPolicyError& e) {
    std::fprintf(stderr, "%s\n", e.what());
    _exit(kChildRefused);
  }
  _exit(kChildWrongOutcome);
}

TEST(RtPolicyDeathTest, EnforceWithoutMemoryLockRefusesNamingTheLimit) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_EXIT(enforce_without_memlock_child(), ::testing::ExitedWithCode(kChildRefused),
              "realtime: enforce refuses to start the loop: memory not locked: RLIMIT_MEMLOCK is "
              "65536 bytes \\(soft\\), 65536 \\(hard\\) and CAP_IPC_LOCK is not held; set "
              "LimitMEMLOCK=infinity");
}

// AddressSanitizer and ThreadSanitizer replace mlockall with a no-op that reports success, so
// the real failure and its message only exist in builds without them.
#if !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
[[noreturn]] void lock_memory_without_limit_child() {
  if (!drop_memory_lock()) _exit(kChildWrongOutcome);
  const rt::RtResult r = rt::lock_memory();
  std::fprintf(stderr, "%s\n", r.message.c_str());
  _exit(r.ok ? kChildWrongOutcome : kChildRefused);
}

TEST(RtPolicyDeathTest, LockMemoryFailureNamesTheLimit) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_EXIT(lock_memory_without_limit_child(), ::testing::ExitedWithCode(kChildRefused),
              "mlockall\\(MCL_CURRENT \\| MCL_FUTURE\\) failed: .*; RLIMIT_MEMLOCK is 65536 "
              "bytes \\(soft\\), 65536 \\(hard\\), CAP_IPC_LOCK not held; set "
              "LimitMEMLOCK=infinity");
}
#endif

// Child of the best-effort test: same missing privileges, the loop runs at normal priority.
std::atomic<int> g_policy_seen{-1};
void record_policy(void*) { g_policy_seen.store(sched_getscheduler(0)); }

[[noreturn]] void best_effort_without_fifo_child() {
  if (!set_limit(RLIMIT_RTPRIO, 0) || !drop_capabilities({CAP_SYS_NICE})) {
    _exit(kChildWrongOutcome);
  }
  ScriptedDaq daq;
  ProportionalScheme scheme;
  RunOptions o = real_time(0.05);
  o.hooks.before_cycles = &record_policy;
  RtLoop loop(daq, scheme, loop_params(config::RealtimePolicy::kBestEffort), {}, {}, {}, o);
  loop.arm();
  loop.start();
  const LoopExit e = loop.wait();
  const LoopStats s = loop.stats();
  for (const std::string& w : s.rt.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
  const bool ok = e == LoopExit::kDurationElapsed && s.cycles == 25 && !s.rt.sched_fifo &&
                  g_policy_seen.load() == SCHED_OTHER && test::last_write_is_zero(daq);
  _exit(ok ? kChildRanBestEffort : kChildWrongOutcome);
}

TEST(RtPolicyDeathTest, BestEffortWithoutSchedFifoRunsAndWarns) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_EXIT(best_effort_without_fifo_child(), ::testing::ExitedWithCode(kChildRanBestEffort),
              "warning: SCHED_FIFO priority 80 needs CAP_SYS_NICE");
}

TEST(RtLimitsTest, FifoDenialNamesWhatIsMissing) {
  rt::RtLimits l;
  l.rtprio_soft = 0;
  l.rtprio_hard = 50;
  const std::string m = rt::fifo_denial(80, l);
  EXPECT_NE(m.find("SCHED_FIFO priority 80"), std::string::npos) << m;
  EXPECT_NE(m.find("CAP_SYS_NICE"), std::string::npos);
  EXPECT_NE(m.find("RLIMIT_RTPRIO >= 80 (soft 0, hard 50)"), std::string::npos);
  EXPECT_NE(m.find("LimitRTPRIO=80"), std::string::npos);
  l.rtprio_soft = 80;
  EXPECT_EQ(rt::fifo_denial(80, l), "");
  l.rtprio_soft = RLIM_INFINITY;
  EXPECT_EQ(rt::fifo_denial(99, l), "");
  l.rtprio_soft = 0;
  l.cap_sys_nice = true;
  EXPECT_EQ(rt::fifo_denial(99, l), "");
}

TEST(RtLimitsTest, ProbeAgreesWithProcStatus) {
  std::ifstream status("/proc/self/status");
  std::string line;
  unsigned long long cap_eff = 0;
  while (std::getline(status, line)) {
    if (line.rfind("CapEff:", 0) == 0) cap_eff = std::stoull(line.substr(7), nullptr, 16);
  }
  const rt::RtLimits l = rt::probe_limits();
  EXPECT_EQ(l.cap_sys_nice, ((cap_eff >> CAP_SYS_NICE) & 1u) != 0);
  EXPECT_EQ(l.cap_ipc_lock, ((cap_eff >> CAP_IPC_LOCK) & 1u) != 0);
  rlimit r{};
  ASSERT_EQ(getrlimit(RLIMIT_RTPRIO, &r), 0);
  EXPECT_EQ(l.rtprio_soft, r.rlim_cur);
  ASSERT_EQ(getrlimit(RLIMIT_MEMLOCK, &r), 0);
  EXPECT_EQ(l.memlock_hard_bytes, r.rlim_max);
}

struct ThreadView {
  std::atomic<int> policy{-1};
  std::atomic<int> priority{-1};
  std::atomic<int> cpu{-1};
};

void observe_thread(void* ctx) {
  auto* v = static_cast<ThreadView*>(ctx);
  sched_param sp{};
  sched_getparam(0, &sp);
  v->policy.store(sched_getscheduler(0));
  v->priority.store(sp.sched_priority);
  v->cpu.store(sched_getcpu());
}

/// Runs a 20 ms best-effort loop at priority 7 pinned to `cpu`, `view` filled in by its thread.
LoopStats run_pinned(int cpu, ThreadView& view) {
  ScriptedDaq daq;
  ProportionalScheme scheme;
  config::LoopParams p = loop_params(config::RealtimePolicy::kBestEffort, 7);
  p.cpu = cpu;
  RunOptions o = real_time(0.02);
  o.hooks.before_cycles = &observe_thread;
  o.hooks.context = &view;
  RtLoop loop(daq, scheme, p, {}, {}, {}, o);
  loop.start();
  EXPECT_EQ(loop.wait(), LoopExit::kDurationElapsed);
  return loop.stats();
}

TEST(RtThreadTest, LoopThreadHasItsPolicyAndAffinityFromTheFirstInstruction) {
  ThreadView view;
  const LoopStats s = run_pinned(0, view);
  EXPECT_EQ(view.cpu.load(), 0);  // pinned by the attributes, before the thread ran
  EXPECT_EQ(s.rt.cpu, 0);
  if (rt::fifo_denial(7, rt::probe_limits()).empty()) {
    EXPECT_EQ(view.policy.load(), SCHED_FIFO);
    EXPECT_EQ(view.priority.load(), 7);
    EXPECT_TRUE(s.rt.sched_fifo);
  } else {
    EXPECT_EQ(view.policy.load(), SCHED_OTHER);
    EXPECT_FALSE(s.rt.sched_fifo);
    EXPECT_FALSE(s.rt.warnings.empty());
  }
}

/// The RtPolicyError message of starting a 10 ms loop with `p` (an enforce policy), or a note
/// that it started.
std::string enforce_refusal(ScriptedDaq& daq, ProportionalScheme& scheme,
                            const config::LoopParams& p) {
  RtLoop loop(daq, scheme, p, {}, {}, {}, real_time(0.01));
  try {
    loop.start();
  } catch (const rt::RtPolicyError& e) {
    return e.what();
  }
  return "(started without a refusal)";
}

TEST(RtThreadTest, BadPriorityAndUnavailableCpu) {
  ScriptedDaq daq;
  ProportionalScheme scheme;
  {
    RtLoop loop(daq, scheme, loop_params(config::RealtimePolicy::kBestEffort, 0), {}, {}, {},
                real_time(0.01));
    try {
      loop.start();
      FAIL() << "no exception";
    } catch (const std::invalid_argument& e) {
      EXPECT_STREQ(e.what(), "loop.priority (0) must be in 1..99");
    }
  }
  // A CPU this process may not use: enforce refuses naming it, best_effort runs unpinned.
  config::LoopParams p = loop_params(config::RealtimePolicy::kEnforce, 5);
  p.cpu = CPU_SETSIZE - 1;
  EXPECT_THAT(enforce_refusal(daq, scheme, p), HasSubstr("loop.cpu 1023 is not in the CPU set"));
  p.realtime = config::RealtimePolicy::kBestEffort;
  RtLoop loop(daq, scheme, p, {}, {}, {}, real_time(0.01));
  loop.start();
  EXPECT_EQ(loop.wait(), LoopExit::kDurationElapsed);
  EXPECT_EQ(loop.stats().rt.cpu, -1);
}

// ---- the loop's CPU is the loop's alone ------------------------------------------------------

/// The CPUs the calling thread may run on.
std::vector<int> allowed_cpus() {
  cpu_set_t set;
  std::vector<int> out;
  if (sched_getaffinity(0, sizeof set, &set) != 0) return out;
  for (int c = 0; c < CPU_SETSIZE; ++c) {
    if (CPU_ISSET(static_cast<std::size_t>(c), &set)) out.push_back(c);
  }
  return out;
}

bool may_run_on(pid_t tid, int cpu) {
  cpu_set_t set;
  return sched_getaffinity(tid, sizeof set, &set) == 0 &&
         CPU_ISSET(static_cast<std::size_t>(cpu), &set);
}

std::vector<pid_t> process_threads() {
  std::vector<pid_t> out;
  if (DIR* d = opendir("/proc/self/task")) {
    while (const dirent* e = readdir(d)) {
      if (e->d_name[0] != '.') out.push_back(static_cast<pid_t>(std::atoi(e->d_name)));
    }
    closedir(d);
  }
  return out;
}

std::string thread_name(pid_t tid) {
  std::ifstream in("/proc/self/task/" + std::to_string(tid) + "/comm");
  std::string name;
  std::getline(in, name);
  return name;
}

/// Narrows the calling thread's affinity for one test and restores it after.
class AffinityScope {
 public:
  explicit AffinityScope(const std::vector<int>& cpus) {
    sched_getaffinity(0, sizeof saved_, &saved_);
    cpu_set_t set;
    CPU_ZERO(&set);
    for (int c : cpus) CPU_SET(static_cast<std::size_t>(c), &set);
    ok_ = sched_setaffinity(0, sizeof set, &set) == 0;
  }
  ~AffinityScope() { sched_setaffinity(0, sizeof saved_, &saved_); }
  AffinityScope(const AffinityScope&) = delete;
  AffinityScope& operator=(const AffinityScope&) = delete;
  [[nodiscard]] bool ok() const { return ok_; }

 private:
  cpu_set_t saved_{};
  bool ok_ = false;
};

// The CI machine and the lab PC have at least two CPUs: one for the loop, one for the rest.
constexpr std::size_t kCpusNeeded = 2;

TEST(CpuExclusionTest, TakesTheCpuFromEveryThreadAndGivesItBack) {
  const std::vector<int> cpus = allowed_cpus();
  ASSERT_GE(cpus.size(), kCpusNeeded) << "one CPU kept free and one for the threads";
  const int cpu = cpus.front();
  std::atomic<pid_t> earlier_tid{0};
  std::atomic<bool> done{false};
  std::thread earlier([&] {
    earlier_tid.store(gettid());
    while (!done.load()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  });
  while (earlier_tid.load() == 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  {
    rt::CpuExclusion exclusion;
    const rt::RtResult r = exclusion.acquire(cpu);
    ASSERT_TRUE(r.ok) << r.message;
    EXPECT_EQ(exclusion.cpu(), cpu);
    for (const pid_t tid : process_threads()) {
      EXPECT_FALSE(may_run_on(tid, cpu)) << thread_name(tid) << " (" << tid << ")";
    }
    std::atomic<bool> later_off{false};
    std::thread later([&] { later_off.store(!may_run_on(gettid(), cpu)); });
    later.join();
    EXPECT_TRUE(later_off.load()) << "a thread created later inherits the exclusion";
    rt::CpuExclusion moved = std::move(exclusion);
    EXPECT_EQ(moved.cpu(), cpu);
    EXPECT_EQ(exclusion.cpu(), -1);  // NOLINT(bugprone-use-after-move): defined moved-from state
  }                                  // released by the destructor
  EXPECT_TRUE(may_run_on(gettid(), cpu));
  EXPECT_TRUE(may_run_on(earlier_tid.load(), cpu));
  done.store(true);
  earlier.join();
}

/// What the loop thread saw of the others, before its first cycle.
struct OthersView {
  int cpu = -1;
  std::atomic<int> others{0};         // threads besides the loop thread
  std::atomic<int> others_on_cpu{0};  // ... allowed on the loop's CPU
  std::atomic<bool> telemetry_seen{false};
  std::atomic<int> loop_cpus{0};  // CPUs the loop thread may run on
  std::atomic<bool> loop_on_its_cpu{false};
};

void observe_others(void* ctx) {
  auto* v = static_cast<OthersView*>(ctx);
  const pid_t self = gettid();
  for (const pid_t tid : process_threads()) {
    if (tid == self) continue;
    ++v->others;
    if (may_run_on(tid, v->cpu)) ++v->others_on_cpu;
    if (thread_name(tid) == "flexctl-telem") v->telemetry_seen.store(true);
  }
  cpu_set_t set;
  sched_getaffinity(0, sizeof set, &set);
  v->loop_cpus.store(CPU_COUNT(&set));
  v->loop_on_its_cpu.store(sched_getcpu() == v->cpu);
}

std::filesystem::path scratch_dir(const char* name) {
  const auto dir = std::filesystem::path(::testing::TempDir()) /
                   ("flexctl_rt_test_" + std::string(name) + "_" + std::to_string(getpid()));
  std::filesystem::remove_all(dir);
  return dir;
}

TEST(RtThreadTest, WithLoopCpuSetEveryOtherThreadStaysOffItUntilTheJoin) {
  const std::vector<int> cpus = allowed_cpus();
  ASSERT_GE(cpus.size(), kCpusNeeded) << "one CPU for the loop and one for the rest";
  ScriptedDaq daq;
  ProportionalScheme scheme;
  config::LoopParams p = loop_params(config::RealtimePolicy::kBestEffort, 7);
  p.cpu = cpus.back();
  OthersView view;
  view.cpu = p.cpu;
  RunOptions o = real_time(0.02);
  o.hooks.before_cycles = &observe_others;
  o.hooks.context = &view;
  const std::filesystem::path dir = scratch_dir("others_off_cpu");
  {
    RtLoop loop(daq, scheme, p, {}, {}, dir, o);  // with telemetry: the writer thread exists
    loop.start();
    EXPECT_FALSE(may_run_on(gettid(), p.cpu)) << "the calling thread, while the loop runs";
    EXPECT_EQ(loop.wait(), LoopExit::kDurationElapsed);
    EXPECT_TRUE(loop.stats().rt.helpers_off_cpu);
    for (const std::string& w : loop.stats().rt.warnings) {
      EXPECT_EQ(w.find("loop.cpu"), std::string::npos) << w;
    }
  }
  EXPECT_TRUE(view.telemetry_seen.load());
  EXPECT_GE(view.others.load(), 2);  // the caller and the telemetry writer at least
  EXPECT_EQ(view.others_on_cpu.load(), 0);
  EXPECT_EQ(view.loop_cpus.load(), 1);
  EXPECT_TRUE(view.loop_on_its_cpu.load());
  EXPECT_TRUE(may_run_on(gettid(), p.cpu)) << "given back after the join";
  std::filesystem::remove_all(dir);
}

TEST(RtThreadTest, ACpuLeftOutOfTheProcessAffinityLikeIsolcpusIsStillUsed) {
  const std::vector<int> cpus = allowed_cpus();
  ASSERT_GE(cpus.size(), kCpusNeeded) << "one CPU for the loop and one for the rest";
  const int cpu = cpus.back();
  // isolcpus= leaves the isolated CPU out of every process's default affinity.
  const AffinityScope isolated(std::vector<int>(cpus.begin(), cpus.end() - 1));
  ASSERT_TRUE(isolated.ok());
  ThreadView view;
  const LoopStats s = run_pinned(cpu, view);
  EXPECT_EQ(view.cpu.load(), cpu);
  EXPECT_EQ(s.rt.cpu, cpu);
  EXPECT_TRUE(s.rt.helpers_off_cpu);
  for (const std::string& w : s.rt.warnings) {
    EXPECT_EQ(w.find("loop.cpu"), std::string::npos) << w;
  }
  EXPECT_FALSE(may_run_on(gettid(), cpu)) << "an isolated CPU is not handed out afterwards";
}

TEST(RtThreadTest, TheOnlyCpuOfTheProcessIsRefusedUnderEnforceAndSharedUnderBestEffort) {
  const std::vector<int> cpus = allowed_cpus();
  ASSERT_FALSE(cpus.empty());
  const AffinityScope only({cpus.front()});
  ASSERT_TRUE(only.ok());
  ScriptedDaq daq;
  ProportionalScheme scheme;
  config::LoopParams p = loop_params(config::RealtimePolicy::kEnforce, 5);
  p.cpu = cpus.front();
  EXPECT_THAT(enforce_refusal(daq, scheme, p), HasSubstr("loop.cpu " + std::to_string(p.cpu) +
                                                         " is the only CPU this process may use"));
  p.realtime = config::RealtimePolicy::kBestEffort;
  RtLoop loop(daq, scheme, p, {}, {}, {}, real_time(0.01));
  loop.start();
  EXPECT_EQ(loop.wait(), LoopExit::kDurationElapsed);
  const LoopStats s = loop.stats();
  EXPECT_EQ(s.rt.cpu, p.cpu);
  EXPECT_FALSE(s.rt.helpers_off_cpu);
  bool warned = false;
  for (const std::string& w : s.rt.warnings) warned |= w.find("the only CPU") != std::string::npos;
  EXPECT_TRUE(warned);
}

struct PrefaultResult {
  std::size_t small = 0;
  std::size_t huge = 0;
  std::size_t stack = 0;  // the thread's real stack size (sanitizers may enlarge it)
};

void* prefault_on_small_stack(void* arg) {
  auto* r = static_cast<PrefaultResult*>(arg);
  pthread_attr_t attr;
  if (pthread_getattr_np(pthread_self(), &attr) == 0) {
    void* low = nullptr;
    pthread_attr_getstack(&attr, &low, &r->stack);
    pthread_attr_destroy(&attr);
  }
  r->small = rt::prefault_stack(16);
  r->huge = rt::prefault_stack(std::size_t{1} << 20);  // 1 GiB asked of a small stack
  return nullptr;
}

TEST(RtMemoryTest, PrefaultStackTouchesWhatIsAskedButNeverBeyondTheStack) {
  pthread_attr_t attr;
  pthread_attr_init(&attr);
  pthread_attr_setstacksize(&attr, 256 * 1024);
  PrefaultResult r;
  pthread_t t{};
  ASSERT_EQ(pthread_create(&t, &attr, &prefault_on_small_stack, &r), 0);
  pthread_attr_destroy(&attr);
  pthread_join(t, nullptr);
  ASSERT_GE(r.stack, 256u * 1024u);
  EXPECT_EQ(r.small, 16u * 1024u);
  EXPECT_GT(r.huge, 0u);
  EXPECT_LT(r.huge, r.stack);  // clamped to the stack: the thread survived to return it
}

TEST(RtClockTest, SleepUntilReturnsAtOrAfterTheDeadline) {
  const std::int64_t t0 = rt::now_ns();
  rt::sleep_until_ns(t0 - 1'000'000);  // past deadline: returns at once
  const std::int64_t deadline = rt::now_ns() + 200'000;
  rt::sleep_until_ns(deadline);
  EXPECT_GE(rt::now_ns(), deadline);  // clock_nanosleep(TIMER_ABSTIME) never wakes early
  EXPECT_GE(rt::now_ns(), t0);
}

TEST(RtDmaLatencyTest, HeldWhileOpenAndReleasedIdempotently) {
  rt::DmaLatencyRequest req;
  EXPECT_FALSE(req.held());
  const rt::RtResult r = req.acquire();
  if (r.ok) {
    EXPECT_TRUE(req.held());
    rt::DmaLatencyRequest moved = std::move(req);
    EXPECT_TRUE(moved.held());
    EXPECT_FALSE(req.held());  // NOLINT(bugprone-use-after-move): moved-from state is defined
    moved.release();
    moved.release();
    EXPECT_FALSE(moved.held());
  } else {
    EXPECT_NE(r.message.find("/dev/cpu_dma_latency"), std::string::npos) << r.message;
    EXPECT_FALSE(req.held());
  }
}

}  // namespace
}  // namespace flexctl::runtime
