// Allocation contract of the per-sample path: ControlCycle::step() (supervisor, history ring,
// telemetry push) and the loop thread of RtLoop, counted by the malloc interposer of
// tests/support/alloc_counter.cpp around 10,000 cycles.

#include <gtest/gtest.h>

#include <array>
#include <cstdint>
#include <filesystem>
#include <new>
#include <optional>
#include <span>
#include <string_view>
#include <vector>

#include "doubles.hpp"
#include "flexctl/runtime/cycle.hpp"
#include "flexctl/runtime/loop.hpp"
#include "flexctl/runtime/rt.hpp"
#include "flexctl/runtime/telemetry.hpp"
#include "support/alloc_counter.hpp"

namespace flexctl::runtime {
namespace {

using test::DaqScript;
using test::ProportionalScheme;
using test::ScriptedDaq;

constexpr std::uint64_t kCycles = 10'000;

std::filesystem::path out_dir(const char* name) {
  return std::filesystem::path(::testing::TempDir()) / "flexctl_alloc_test" / name;
}

TEST(AllocationContractTest, CounterSeesAllocations) {
  EXPECT_TRUE(flexctl::test::allocation_counter_works());
}

TEST(AllocationContractTest, ControlCycleStepNeverAllocates) {
  // Noisy inputs keep the stuck detector counting; telemetry and the clock are attached, as in
  // the real loop.
  ScriptedDaq daq(DaqScript{}, 1e-3);
  ProportionalScheme scheme;
  std::filesystem::create_directories(out_dir("cycle"));
  TelemetryWriter telemetry(out_dir("cycle") / "telemetry.csv", config::TelemetryParams{},
                            TelemetryInfo{});
  SensorContext sensors;
  sensors.theta_noisy = true;
  sensors.vibration_noisy = true;
  ControlCycle cycle(daq, scheme, config::SupervisorParams{}, 5, sensors,
                     CycleOptions{.sink = &telemetry, .clock = &rt::now_ns});
  cycle.request_arm();
  (void)cycle.step({.sample = 0});
  ASSERT_EQ(cycle.supervisor().state(), SupervisorState::kArmed);

  std::uint64_t allocations = 0;
  {
    const flexctl::test::AllocationCounter counter;
    for (std::uint64_t k = 1; k <= kCycles; ++k) {
      (void)cycle.step(
          {.sample = k, .t_s = static_cast<double>(k) * 0.01, .wake_ns = rt::now_ns()});
    }
    allocations = counter.count();
  }
  EXPECT_EQ(allocations, 0u);
  EXPECT_EQ(cycle.supervisor().state(), SupervisorState::kArmed);  // it ran armed throughout
  EXPECT_EQ(scheme.updates(), kCycles + 1);
  telemetry.close();
  EXPECT_EQ(telemetry.stats().written + telemetry.stats().dropped, kCycles + 1);
}

TEST(AllocationContractTest, FaultPathNeverAllocates) {
  ScriptedDaq daq(DaqScript{.fail_read_at = 100});
  ProportionalScheme scheme;
  ControlCycle cycle(daq, scheme, config::SupervisorParams{}, 5, SensorContext{});
  cycle.request_arm();
  std::uint64_t allocations = 0;
  {
    const flexctl::test::AllocationCounter counter;
    for (std::uint64_t k = 0; k < 200; ++k) (void)cycle.step({.sample = k});
    cycle.trip({.fault = Fault::kInternalError}, 200, 2.0);
    (void)cycle.make_safe();
    allocations = counter.count();
  }
  EXPECT_EQ(allocations, 0u);
  EXPECT_EQ(cycle.supervisor().fault(), Fault::kDaqReadError);
}

using flexctl::test::begin_count;
using flexctl::test::end_count;
using flexctl::test::LoopThreadCount;

RunOptions counted(LoopMode mode, double duration_s, LoopThreadCount& count) {
  RunOptions o;
  o.mode = mode;
  o.duration_s = duration_s;
  o.prefault_heap_kib = 1024;
  o.hooks = {.before_cycles = &begin_count, .after_cycles = &end_count, .context = &count};
  return o;
}

TEST(AllocationContractTest, SteppedLoopThreadNeverAllocates) {
  ScriptedDaq daq;
  ProportionalScheme scheme;
  config::LoopParams loop;
  loop.period_ms = 10.0;
  LoopThreadCount count;
  // 100 s at 10 ms = 10,000 cycles.
  RtLoop rt_loop(daq, scheme, loop, config::SupervisorParams{}, config::TelemetryParams{},
                 out_dir("stepped"), counted(LoopMode::kStepped, 100.0, count));
  rt_loop.arm();
  rt_loop.start();
  ASSERT_EQ(rt_loop.wait(), LoopExit::kDurationElapsed);
  EXPECT_EQ(rt_loop.stats().cycles, kCycles);
  EXPECT_EQ(count.allocations, 0u);
}

TEST(AllocationContractTest, RealTimeLoopThreadNeverAllocates) {
  ScriptedDaq daq;
  ProportionalScheme scheme;
  config::LoopParams loop;
  loop.period_ms = 1.0;
  loop.priority = 10;
  loop.overrun_burst = 1000;
  LoopThreadCount count;
  RtLoop rt_loop(daq, scheme, loop, config::SupervisorParams{}, config::TelemetryParams{},
                 out_dir("real_time"), counted(LoopMode::kRealTime, 0.2, count));
  rt_loop.arm();
  rt_loop.start();
  ASSERT_EQ(rt_loop.wait(), LoopExit::kDurationElapsed);
  EXPECT_EQ(rt_loop.stats().cycles, 200u);
  EXPECT_EQ(count.allocations, 0u);
}

// Negative control: the same hooks see an allocation made in the loop thread's cycles.
class AllocatingLaw final : public CycleLaw {
 public:
  void reset(const mpc::Vec2&, const mpc::Vec2&) noexcept override {}
  LawOutcome update(const mpc::Vec2&, mpc::Vec2& u) noexcept override {
    auto* volatile p = new (std::nothrow) double(1.0);
    u = {*p, 0.0};
    delete p;
    return {};
  }
  void commit(const mpc::Vec2&) noexcept override {}
  [[nodiscard]] std::span<const std::string_view> status_names() const noexcept override {
    return kNames;
  }

 private:
  static constexpr std::array<std::string_view, 1> kNames = {"allocating"};
};

TEST(AllocationContractTest, LoopThreadCounterCatchesAnAllocatingScheme) {
  ScriptedDaq daq;
  AllocatingLaw law;
  config::LoopParams loop;
  LoopThreadCount count;
  RtLoop rt_loop(daq, law, loop, config::SupervisorParams{}, config::TelemetryParams{}, {},
                 counted(LoopMode::kStepped, 1.0, count));
  rt_loop.arm();
  rt_loop.start();
  ASSERT_EQ(rt_loop.wait(), LoopExit::kDurationElapsed);
  // One per armed cycle: 99 of the 100, the last being the stop sample at 0 V (SAFE).
  EXPECT_GE(count.allocations, 99u);
}

}  // namespace
}  // namespace flexctl::runtime
