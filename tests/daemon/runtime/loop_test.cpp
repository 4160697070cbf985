#include "flexctl/runtime/loop.hpp"

#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <thread>

#include "doubles.hpp"
#include "support/file_size_limit.hpp"
#include "telemetry_util.hpp"

namespace flexctl::runtime {
namespace {

using test::DaqScript;
using test::ProportionalScheme;
using test::read_csv;
using test::ScriptedDaq;

// Guard against a hung loop in a broken build; not a timing assertion.
constexpr auto kHangGuard = std::chrono::seconds(20);

template <class Pred>
bool eventually(Pred pred) {
  const auto end = std::chrono::steady_clock::now() + kHangGuard;
  while (!pred()) {
    if (std::chrono::steady_clock::now() > end) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return true;
}

/// The last telemetry row is the loop's stop sample: recorded, SAFE, both outputs at 0 V.
::testing::AssertionResult ends_on_a_safe_row(const test::Csv& csv) {
  if (csv.rows.empty()) return ::testing::AssertionFailure() << "no rows";
  const auto& last = csv.rows.back();
  if (last[csv.column("status")] != "safe" || last[csv.column("v_m_v")] != "0" ||
      last[csv.column("v_p_v")] != "0" || last[csv.column("dmc_status")] != "none") {
    return ::testing::AssertionFailure()
           << "last row (sample " << last[0] << ") is " << last[csv.column("status")] << " at v_m "
           << last[csv.column("v_m_v")] << " V, v_p " << last[csv.column("v_p_v")] << " V";
  }
  if (csv.rows.size() >= 2 && csv.rows[csv.rows.size() - 2][csv.column("status")] != "armed") {
    return ::testing::AssertionFailure() << "the row before the stop sample is not armed";
  }
  return ::testing::AssertionSuccess();
}

/// The exit path wrote 0 V after the last sample, and the loop had been driving before.
::testing::AssertionResult left_through_make_safe(const ScriptedDaq& daq) {
  const auto& log = daq.log();
  if (log.size() < 2) return ::testing::AssertionFailure() << "fewer than two writes";
  const test::WriteEntry& last = log.back();
  if (last.motor_daq_v != 0.0 || last.pzt_daq_v != 0.0) {
    return ::testing::AssertionFailure() << "last write is " << last.motor_daq_v << " V";
  }
  if (last.after_read != daq.reads()) {
    return ::testing::AssertionFailure() << "last write is not after the last read";
  }
  bool drove = false;
  for (const auto& w : log) drove = drove || w.motor_daq_v != 0.0;
  if (!drove) return ::testing::AssertionFailure() << "the loop never drove the outputs";
  return ::testing::AssertionSuccess();
}

class RtLoopTest : public ::testing::Test {
 protected:
  RtLoopTest() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    out_ = std::filesystem::path(::testing::TempDir()) / "flexctl_loop_test" /
           (std::string(info->test_suite_name()) + "." + info->name());
    std::filesystem::remove_all(out_);
    loop_.period_ms = 10.0;
    loop_.realtime = config::RealtimePolicy::kBestEffort;
    loop_.priority = 10;         // low: this machine is shared
    loop_.overrun_burst = 1000;  // only the overrun test wants bursts to trip
    supervisor_.history_cycles = 20;
  }

  RunOptions stepped(double duration_s) const {
    RunOptions o;
    o.mode = LoopMode::kStepped;
    o.duration_s = duration_s;
    return o;
  }
  RunOptions real_time(double duration_s) const {
    RunOptions o;
    o.mode = LoopMode::kRealTime;
    o.duration_s = duration_s;
    o.prefault_heap_kib = 1024;
    return o;
  }

  std::filesystem::path out_;
  config::LoopParams loop_;
  config::SupervisorParams supervisor_;
  config::TelemetryParams telemetry_;
};

TEST_F(RtLoopTest, SteppedRunEndsAtTheDurationThroughMakeSafe) {
  ScriptedDaq daq;
  ProportionalScheme scheme;
  RtLoop loop(daq, scheme, loop_, supervisor_, telemetry_, out_, stepped(1.0));
  loop.arm();  // before start: the first sample arms
  loop.start();
  EXPECT_EQ(loop.wait(), LoopExit::kDurationElapsed);
  EXPECT_EQ(exit_code(LoopExit::kDurationElapsed), 0);
  const LoopStats s = loop.stats();
  EXPECT_EQ(s.cycles, 100u);  // 1 s at 10 ms
  EXPECT_EQ(s.period_us, 10000.0);
  EXPECT_EQ(s.exit, LoopExit::kDurationElapsed);
  EXPECT_EQ(s.wake_latency_us.max, 0.0);  // stepped: no sleeping
  EXPECT_EQ(daq.reads(), 100u);
  EXPECT_TRUE(left_through_make_safe(daq));
  EXPECT_FALSE(loop.last_fault().has_value());
  EXPECT_FALSE(std::filesystem::exists(out_ / "fault_report.txt"));

  const test::Csv csv = read_csv(loop.telemetry_path());
  ASSERT_EQ(csv.rows.size(), 100u);  // the last of the 100 samples is the stop sample
  for (std::size_t k = 0; k < csv.rows.size(); ++k) {
    EXPECT_EQ(std::stoull(csv.rows[k][0]), k);
    EXPECT_DOUBLE_EQ(std::stod(csv.rows[k][csv.column("t_s")]), static_cast<double>(k) * 0.01);
  }
  EXPECT_EQ(csv.rows[0][csv.column("status")], "armed");
  EXPECT_TRUE(ends_on_a_safe_row(csv));
  EXPECT_EQ(csv.trailer, "# dropped 0 records");
  EXPECT_EQ(s.telemetry_written, 100u);
}

TEST_F(RtLoopTest, StopRequestEndsTheLoopThroughMakeSafe) {
  ScriptedDaq daq;
  ProportionalScheme scheme;
  RtLoop loop(daq, scheme, loop_, supervisor_, telemetry_, out_, stepped(0.0));
  loop.arm();
  loop.start();
  ASSERT_TRUE(eventually([&] { return loop.heartbeat() >= 500; }));
  loop.request_stop();
  EXPECT_EQ(loop.wait(), LoopExit::kStopRequested);
  EXPECT_FALSE(loop.running());
  EXPECT_TRUE(left_through_make_safe(daq));
  // Complete after a stop: every record is a row or a counted drop (a stepped loop can outrun
  // the writer), rows in order, the trailer last.
  const LoopStats s = loop.stats();
  const test::Csv csv = read_csv(loop.telemetry_path());
  EXPECT_EQ(csv.rows.size() + s.telemetry_dropped, s.cycles);
  EXPECT_EQ(csv.rows.size(), s.telemetry_written);
  EXPECT_EQ(csv.trailer, "# dropped " + std::to_string(s.telemetry_dropped) + " records");
  for (std::size_t i = 1; i < csv.rows.size(); ++i) {
    ASSERT_LT(std::stoull(csv.rows[i - 1][0]), std::stoull(csv.rows[i][0]));
  }
  if (s.telemetry_dropped == 0) {
    EXPECT_TRUE(ends_on_a_safe_row(csv));
  }
  const LiveStatus live = loop.live_status();
  EXPECT_FALSE(live.running);
  EXPECT_EQ(live.u_applied[0], 0.0);
}

TEST_F(RtLoopTest, FaultEndsTheLoopWritesTheReportAndTheCompleteCsv) {
  ScriptedDaq daq(DaqScript{.fail_read_at = 50});
  ProportionalScheme scheme;
  RtLoop loop(daq, scheme, loop_, supervisor_, telemetry_, out_, stepped(0.0));
  loop.arm();
  loop.start();
  const LoopExit e = loop.wait();
  EXPECT_EQ(e, LoopExit::kFault);
  EXPECT_EQ(exit_code(e), 3);
  EXPECT_EQ(loop.stats().cycles, 50u);
  EXPECT_EQ(loop.stats().fault, Fault::kDaqReadError);
  EXPECT_TRUE(left_through_make_safe(daq));
  ASSERT_TRUE(loop.last_fault().has_value());
  const FaultReport& r = *loop.last_fault();
  EXPECT_EQ(r.info.fault, Fault::kDaqReadError);
  EXPECT_EQ(r.sample, 49u);
  ASSERT_EQ(r.cycles.size(), 20u);  // supervisor.history_cycles
  EXPECT_EQ(r.cycles.front().sample, 30u);
  EXPECT_EQ(r.cycles.back().sample, 49u);
  EXPECT_EQ(loop.fault_report_path(), out_ / "fault_report.txt");
  EXPECT_TRUE(std::filesystem::exists(out_ / "fault_report.txt"));

  const test::Csv csv = read_csv(loop.telemetry_path());
  ASSERT_EQ(csv.rows.size(), 50u);
  EXPECT_EQ(csv.rows.back()[csv.column("fault")], "daq_read_error");
  EXPECT_EQ(csv.rows.back()[csv.column("status")], "fault");
  EXPECT_EQ(csv.rows.back()[csv.column("v_m_v")], "0");
  EXPECT_EQ(csv.trailer, "# dropped 0 records");
}

// A disk that fills up in mid-run: the loop ends the run as a fault in the next sample, at 0 V,
// says why, and the CSV keeps only whole rows.
TEST_F(RtLoopTest, TelemetryThatCannotBeWrittenEndsTheRunAsAFaultAtZeroVolts) {
  // Above the writer's 64 KiB buffer, so the first buffer of rows reaches the file whole however
  // far the stepped loop runs ahead of the writer, and a later one is cut short.
  constexpr std::uint64_t kLimitBytes = 96 * 1024;
  ScriptedDaq daq;
  ProportionalScheme scheme;
  LoopExit e = LoopExit::kNotRun;
  std::string report;
  {
    const flexctl::test::FileSizeLimit limit(kLimitBytes);
    RtLoop loop(daq, scheme, loop_, supervisor_, telemetry_, out_, stepped(0.0));
    loop.arm();
    loop.start();
    e = loop.wait();
    const LoopStats s = loop.stats();
    EXPECT_EQ(s.fault, Fault::kTelemetryWrite);
    EXPECT_NE(s.telemetry_error.find("File too large"), std::string::npos) << s.telemetry_error;
    ASSERT_TRUE(loop.last_fault().has_value());
    EXPECT_EQ(loop.last_fault()->info.fault, Fault::kTelemetryWrite);
    report = format_fault_report(*loop.last_fault(), false);
  }
  EXPECT_EQ(e, LoopExit::kFault);
  EXPECT_EQ(exit_code(e), 3);
  EXPECT_TRUE(left_through_make_safe(daq));
  EXPECT_NE(report.find("telemetry_write: the telemetry CSV could not be written (File too large)"),
            std::string::npos)
      << report;
  EXPECT_TRUE(std::filesystem::exists(out_ / "fault_report.txt"));

  const test::Csv csv = read_csv(out_ / "telemetry.csv");
  ASSERT_GT(csv.rows.size(), 0u);
  for (std::size_t k = 0; k < csv.rows.size(); ++k) {
    ASSERT_EQ(csv.rows[k].size(), csv.header.size()) << "row " << k;
    if (k > 0) {
      ASSERT_LT(std::stoull(csv.rows[k - 1][0]), std::stoull(csv.rows[k][0]));
    }
  }
  EXPECT_LE(std::filesystem::file_size(out_ / "telemetry.csv"), kLimitBytes);
}

void throwing_hook(void*) { throw std::runtime_error("hook failed on purpose"); }

TEST_F(RtLoopTest, ExceptionInTheLoopThreadEndsThroughMakeSafe) {
  ScriptedDaq daq;
  ProportionalScheme scheme;
  RunOptions o = stepped(0.2);
  o.hooks.after_cycles = &throwing_hook;
  RtLoop loop(daq, scheme, loop_, supervisor_, telemetry_, out_, o);
  loop.arm();
  loop.start();
  const LoopExit e = loop.wait();
  EXPECT_EQ(e, LoopExit::kInternalError);
  EXPECT_EQ(exit_code(e), 1);
  EXPECT_TRUE(left_through_make_safe(daq));
  ASSERT_TRUE(loop.last_fault().has_value());
  EXPECT_EQ(loop.last_fault()->info.fault, Fault::kInternalError);
  EXPECT_EQ(loop.last_fault()->detail, "hook failed on purpose");
  EXPECT_EQ(loop.last_fault()->cycles.size(), 20u);
  // The exception path loses no telemetry: every sample is a row, then the trip's own row (the
  // next sample index, outputs at 0 V), and the trailer is written.
  const test::Csv csv = read_csv(loop.telemetry_path());
  ASSERT_EQ(csv.rows.size(), 21u);
  EXPECT_EQ(csv.rows.size(), loop.stats().cycles + 1);
  EXPECT_EQ(csv.rows.back()[0], "20");  // sample index: no gap after sample 19
  EXPECT_EQ(csv.rows.back()[csv.column("fault")], "internal_error");
  EXPECT_EQ(csv.rows.back()[csv.column("status")], "fault");
  EXPECT_EQ(csv.rows.back()[csv.column("v_m_v")], "0");
  EXPECT_EQ(csv.rows.back()[csv.column("v_p_v")], "0");
  EXPECT_EQ(csv.trailer, "# dropped 0 records");
  EXPECT_TRUE(std::filesystem::exists(out_ / "fault_report.txt"));
}

TEST_F(RtLoopTest, RealTimeRunReportsLatencyStatistics) {
  loop_.period_ms = 2.0;
  ScriptedDaq daq;
  ProportionalScheme scheme;
  RtLoop loop(daq, scheme, loop_, supervisor_, telemetry_, out_, real_time(0.1));
  loop.arm();
  loop.start();
  EXPECT_EQ(loop.wait(), LoopExit::kDurationElapsed);
  const LoopStats s = loop.stats();
  EXPECT_EQ(s.cycles, 50u);
  EXPECT_EQ(s.period_us, 2000.0);
  for (const Percentiles& p : {s.wake_latency_us, s.compute_us}) {
    EXPECT_TRUE(std::isfinite(p.p50));
    EXPECT_LE(p.p50, p.p99);
    EXPECT_LE(p.p99, p.max);
    EXPECT_GE(p.p50, 0.0);
  }
  EXPECT_TRUE(left_through_make_safe(daq));
  // When this process may use SCHED_FIFO, the loop really got it.
  if (rt::fifo_denial(loop_.priority, rt::probe_limits()).empty()) {
    EXPECT_TRUE(s.rt.sched_fifo);
    EXPECT_EQ(s.rt.priority, loop_.priority);
  }
  const test::Csv csv = read_csv(loop.telemetry_path());
  ASSERT_EQ(csv.rows.size(), 50u);
  EXPECT_TRUE(ends_on_a_safe_row(csv));
  double previous = -1.0;
  for (const auto& row : csv.rows) {
    const double t = std::stod(row[csv.column("t_s")]);
    EXPECT_GT(t, previous);  // scheduled times advance (re-anchoring never goes back)
    previous = t;
    EXPECT_GE(std::stod(row[csv.column("wake_late_us")]), 0.0);
  }
}

TEST_F(RtLoopTest, SlowReadsTripTheOverrunBurstFault) {
  loop_.period_ms = 2.0;
  loop_.overrun_burst = 3;
  // From read 10 on, every read takes 5 ms: each wake after that is more than a period late.
  ScriptedDaq daq(DaqScript{.slow_read_from = 10, .slow_read_ns = 5'000'000});
  ProportionalScheme scheme;
  // The duration only ends a broken run; the slow reads must fault it long before.
  RtLoop loop(daq, scheme, loop_, supervisor_, telemetry_, out_, real_time(10.0));
  loop.arm();
  loop.start();
  EXPECT_EQ(loop.wait(), LoopExit::kFault);
  const LoopStats s = loop.stats();
  EXPECT_EQ(s.fault, Fault::kOverrunBurst);
  EXPECT_GE(s.overruns, 3u);
  EXPECT_TRUE(left_through_make_safe(daq));
  ASSERT_TRUE(loop.last_fault().has_value());
  EXPECT_EQ(loop.last_fault()->info.count, 3u);
  const test::Csv csv = read_csv(loop.telemetry_path());
  ASSERT_FALSE(csv.rows.empty());
  EXPECT_EQ(csv.rows.back()[csv.column("overrun")], "1");
}

TEST_F(RtLoopTest, SustainedOverloadBelowTwoPeriodsTripsTheOverrunBurst) {
  loop_.period_ms = 2.0;
  loop_.overrun_burst = 5;
  // Every read from read 10 on takes 3 ms, 1.5 periods: no wake is ever a full period late,
  // yet every sample overruns its deadline.
  ScriptedDaq daq(DaqScript{.slow_read_from = 10, .slow_read_ns = 3'000'000});
  ProportionalScheme scheme;
  RtLoop loop(daq, scheme, loop_, supervisor_, telemetry_, out_, real_time(10.0));
  loop.arm();
  loop.start();
  EXPECT_EQ(loop.wait(), LoopExit::kFault);
  EXPECT_EQ(loop.stats().fault, Fault::kOverrunBurst);
  EXPECT_GE(loop.stats().overruns, 5u);
  EXPECT_TRUE(left_through_make_safe(daq));
}

class SignalStopTest : public RtLoopTest, public ::testing::WithParamInterface<int> {};

TEST_P(SignalStopTest, SignalStopsARealTimeLoopCleanlyWithZeroOutputs) {
  const int sig = GetParam();
  loop_.period_ms = 2.0;
  ScriptedDaq daq;
  ProportionalScheme scheme;
  struct sigaction before {};
  sigaction(sig, nullptr, &before);
  {
    // The duration only ends a run the signal failed to stop.
    RtLoop loop(daq, scheme, loop_, supervisor_, telemetry_, out_, real_time(20.0));
    loop.arm();
    loop.start();
    ASSERT_TRUE(eventually([&] { return loop.heartbeat() >= 20; }));
    ASSERT_TRUE(loop.running());
    ASSERT_EQ(kill(getpid(), sig), 0);
    const LoopExit e = loop.wait();
    EXPECT_EQ(e, LoopExit::kSignal);
    EXPECT_EQ(exit_code(e), 0);
    EXPECT_TRUE(left_through_make_safe(daq));
    const test::Csv csv = read_csv(loop.telemetry_path());
    EXPECT_EQ(csv.rows.size(), loop.stats().cycles);
    EXPECT_EQ(csv.trailer, "# dropped 0 records");
    EXPECT_TRUE(ends_on_a_safe_row(csv));
  }
  struct sigaction after {};
  sigaction(sig, nullptr, &after);
  EXPECT_EQ(after.sa_handler, before.sa_handler);  // handlers restored once the loop is done
}

INSTANTIATE_TEST_SUITE_P(Signals, SignalStopTest, ::testing::Values(SIGTERM, SIGINT),
                         [](const auto& param_info) {
                           return std::string(param_info.param == SIGTERM ? "SIGTERM" : "SIGINT");
                         });

TEST_F(RtLoopTest, LiveStatusIsConsistentWhileRunning) {
  ScriptedDaq daq;
  ProportionalScheme scheme;
  RtLoop loop(daq, scheme, loop_, supervisor_, telemetry_, out_, stepped(0.0));
  loop.arm();
  loop.start();
  ASSERT_TRUE(eventually([&] { return loop.heartbeat() >= 10; }));
  std::uint64_t last_cycles = 0;
  for (int i = 0; i < 2000; ++i) {
    const LiveStatus s = loop.live_status();
    ASSERT_TRUE(s.running);
    ASSERT_EQ(s.cycles, s.sample + 1);  // one snapshot, one sample: never torn
    ASSERT_DOUBLE_EQ(s.t_s, static_cast<double>(s.sample) * 0.01);
    ASSERT_GE(s.cycles, last_cycles);
    ASSERT_EQ(s.state, SupervisorState::kArmed);
    last_cycles = s.cycles;
  }
  loop.request_stop();
  EXPECT_EQ(loop.wait(), LoopExit::kStopRequested);
}

TEST_F(RtLoopTest, NotStartedLoopIsHarmless) {
  ScriptedDaq daq;
  ProportionalScheme scheme;
  RtLoop loop(daq, scheme, loop_, supervisor_, telemetry_, {}, stepped(1.0));
  EXPECT_EQ(loop.wait(), LoopExit::kNotRun);
  EXPECT_EQ(exit_code(LoopExit::kNotRun), 0);
  EXPECT_TRUE(loop.telemetry_path().empty());
  EXPECT_EQ(daq.reads(), 0u);
}

TEST_F(RtLoopTest, BadSettingsThrowNamingTheKey) {
  ScriptedDaq daq;
  ProportionalScheme scheme;
  loop_.period_ms = 0.0;
  try {
    RtLoop loop(daq, scheme, loop_, supervisor_, telemetry_, {}, stepped(1.0));
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "loop.period_ms (0) must be in (0, 60000]");
  }
  loop_.period_ms = 10.0;
  supervisor_.history_cycles = 0;
  EXPECT_THROW(RtLoop(daq, scheme, loop_, supervisor_, telemetry_, {}, stepped(1.0)),
               std::invalid_argument);
}

TEST(LatencyHistogramTest, PercentilesAreBinUpperEdgesCappedAtTheMax) {
  LatencyHistogram h;
  EXPECT_TRUE(std::isnan(h.percentile(0.5)));
  for (int i = 0; i < 98; ++i) h.add(10.2);  // bin [10, 11)
  h.add(1500.0);                             // bin [1500, 1600)
  h.add(250000.0);                           // overflow
  h.add(std::nan(""));                       // ignored
  EXPECT_EQ(h.count(), 100u);
  const Percentiles p = h.summary();
  EXPECT_EQ(p.p50, 11.0);
  EXPECT_EQ(p.p99, 1600.0);
  EXPECT_EQ(p.max, 250000.0);
  EXPECT_EQ(h.percentile(1.0), 250000.0);
  LatencyHistogram one;
  one.add(3.5);
  EXPECT_EQ(one.percentile(0.99), 3.5);  // never above the exact maximum
}

TEST(ExitCodeTest, MappingIsDocumented) {
  EXPECT_EQ(exit_code(LoopExit::kStopRequested), 0);
  EXPECT_EQ(exit_code(LoopExit::kSignal), 0);
  EXPECT_EQ(exit_code(LoopExit::kDurationElapsed), 0);
  EXPECT_EQ(exit_code(LoopExit::kFault), 3);
  EXPECT_EQ(exit_code(LoopExit::kInternalError), 1);
  EXPECT_EQ(to_string(LoopExit::kSignal), "signal");
}

}  // namespace
}  // namespace flexctl::runtime
