#include "flexctl/runtime/cycle.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "doubles.hpp"
#include "flexctl/runtime/fault_report.hpp"

namespace flexctl::runtime {
namespace {

using test::DaqScript;
using test::ProportionalScheme;
using test::SchemeScript;
using test::ScriptedDaq;
using test::zero_from_read;

constexpr double kTs = 0.01;  // sample time of the scripted runs [s]

config::SupervisorParams supervisor_params() {
  config::SupervisorParams p;
  p.stuck_samples = 20;
  p.qp_iteration_limit_burst = 4;
  p.history_cycles = 50;
  return p;
}

CycleInput at(std::uint64_t k, bool overrun = false) {
  return {.sample = k, .t_s = static_cast<double>(k) * kTs, .overrun = overrun};
}

TEST(ControlCycleTest, SafeWritesZeroAndLeavesTheSchemeAlone) {
  ScriptedDaq daq;
  ProportionalScheme scheme;
  ControlCycle cycle(daq, scheme, supervisor_params(), 5, SensorContext{});
  for (std::uint64_t k = 0; k < 10; ++k) {
    const CycleRecord& r = cycle.step(at(k));
    EXPECT_EQ(r.state, SupervisorState::kSafe);
    EXPECT_FALSE(r.controlled);
    EXPECT_EQ(r.u_applied[0], 0.0);
    EXPECT_EQ(r.u_applied[1], 0.0);
  }
  EXPECT_EQ(scheme.updates(), 0u);
  EXPECT_EQ(scheme.resets(), 0u);
  EXPECT_EQ(daq.log().size(), 10u);
  EXPECT_TRUE(zero_from_read(daq, 1));
}

TEST(ControlCycleTest, ArmResetsBumplesslyAndCommitsWhatWasApplied) {
  ScriptedDaq daq;
  // kp = 1000 V/V on a 0.5 V error asks 500 V: the motor amplifier limits it to 24 V.
  ProportionalScheme scheme(0.5, 1000.0);
  ControlCycle cycle(daq, scheme, supervisor_params(), 5, SensorContext{});
  (void)cycle.step(at(0));
  cycle.request_arm();
  const CycleRecord& r = cycle.step(at(1));
  EXPECT_EQ(r.state, SupervisorState::kArmed);
  EXPECT_TRUE(r.controlled);
  EXPECT_EQ(scheme.resets(), 1u);
  EXPECT_EQ(scheme.reset_y()[0], r.y[0]);  // profile starts at this sample's measurement
  EXPECT_EQ(scheme.reset_u()[0], 0.0);
  EXPECT_NEAR(r.u_cmd[0], 500.0, 1e-9);
  EXPECT_EQ(r.u_applied[0], 24.0);
  EXPECT_EQ(r.write_status, hal::IoStatus::kSaturated);
  EXPECT_EQ(scheme.last_commit()[0], 24.0);  // the profile learns the clamped move
  EXPECT_EQ(scheme.commits(), 1u);
  (void)cycle.step(at(2));
  EXPECT_EQ(scheme.resets(), 1u);  // arming once, not every sample
}

// The last sample of a run that no fault ended (loop.hpp): recorded, at 0 V, controller idle.
TEST(ControlCycleTest, DisarmRequestMakesTheNextSampleARecordedSafeSampleAtZeroVolts) {
  ScriptedDaq daq;
  ProportionalScheme scheme;
  ControlCycle cycle(daq, scheme, supervisor_params(), 5, SensorContext{});
  cycle.request_arm();
  for (std::uint64_t k = 0; k < 5; ++k) ASSERT_NE(cycle.step(at(k)).u_applied[0], 0.0) << k;
  const std::uint64_t updates = scheme.updates();
  const std::uint64_t reads = daq.reads();
  cycle.request_disarm();
  const CycleRecord& r = cycle.step(at(5));
  EXPECT_EQ(daq.reads(), reads + 1);  // the stop sample still reads and checks its inputs
  EXPECT_EQ(r.sample, 5u);
  EXPECT_EQ(r.state, SupervisorState::kSafe);
  EXPECT_EQ(r.fault, Fault::kNone);
  EXPECT_FALSE(r.controlled);
  EXPECT_EQ(r.u_applied[0], 0.0);
  EXPECT_EQ(r.u_applied[1], 0.0);
  EXPECT_EQ(r.write_status, hal::IoStatus::kOk);
  EXPECT_EQ(scheme.updates(), updates);
  EXPECT_TRUE(zero_from_read(daq, reads + 1));
  EXPECT_EQ(cycle.history().snapshot().back().sample, 5u);
  // Stopping is for good: an arm request after it is ignored.
  cycle.request_arm();
  EXPECT_EQ(cycle.step(at(6)).state, SupervisorState::kSafe);
  EXPECT_EQ(scheme.resets(), 1u);
}

TEST(ControlCycleTest, FaultFoundInTheStopSampleStillLatches) {
  ScriptedDaq daq(DaqScript{.fail_read_at = 4});
  ProportionalScheme scheme;
  ControlCycle cycle(daq, scheme, supervisor_params(), 5, SensorContext{});
  cycle.request_arm();
  for (std::uint64_t k = 0; k < 3; ++k) (void)cycle.step(at(k));
  cycle.request_disarm();
  const CycleRecord& r = cycle.step(at(3));
  EXPECT_EQ(r.state, SupervisorState::kFault);
  EXPECT_EQ(r.fault, Fault::kDaqReadError);
  EXPECT_EQ(r.u_applied[0], 0.0);
  EXPECT_EQ(cycle.fault_sample(), 3u);
  EXPECT_EQ(cycle.state_before_fault(), SupervisorState::kArmed);
}

TEST(ControlCycleTest, ArmRequestIsRefusedWhenThatSampleFails) {
  ScriptedDaq daq(DaqScript{.fail_read_at = 2});
  ProportionalScheme scheme;
  ControlCycle cycle(daq, scheme, supervisor_params(), 5, SensorContext{});
  (void)cycle.step(at(0));
  cycle.request_arm();
  const CycleRecord& r = cycle.step(at(1));
  EXPECT_EQ(r.state, SupervisorState::kFault);
  EXPECT_EQ(scheme.resets(), 0u);
  EXPECT_EQ(scheme.updates(), 0u);
}

// The failure path every exit must take: a DAQ that fails on cycle 3 leaves the outputs at 0 V and
// a fault record with cycles 1..3 (samples 0, 1, 2).
TEST(ControlCycleTest, DaqFailingOnCycleThreeLeavesZeroVoltsAndThreeCycleRecord) {
  ScriptedDaq daq(DaqScript{.fail_read_at = 3});
  ProportionalScheme scheme;
  ControlCycle cycle(daq, scheme, supervisor_params(), 5, SensorContext{});
  cycle.request_arm();
  std::uint64_t k = 0;
  while (!cycle.faulted() && k < 10) (void)cycle.step(at(k++));
  ASSERT_TRUE(cycle.faulted());
  EXPECT_EQ(k, 3u);
  EXPECT_EQ(cycle.supervisor().fault(), Fault::kDaqReadError);
  EXPECT_TRUE(zero_from_read(daq, 3));
  EXPECT_NE(daq.log()[1].motor_daq_v, 0.0);  // cycle 2 really drove the motor

  const FaultReport report = make_fault_report(cycle);
  EXPECT_EQ(report.sample, 2u);
  EXPECT_EQ(report.state_before, SupervisorState::kArmed);
  ASSERT_EQ(report.cycles.size(), 3u);
  for (std::uint64_t i = 0; i < 3; ++i) EXPECT_EQ(report.cycles[i].sample, i);
  EXPECT_EQ(report.cycles[2].read_status, hal::IoStatus::kReadError);
  EXPECT_EQ(report.cycles[2].u_applied[0], 0.0);
  EXPECT_EQ(report.cycles[2].fault, Fault::kDaqReadError);
  EXPECT_EQ(report.cycles[1].state, SupervisorState::kArmed);

  const std::string text = format_fault_report(report, false);
  EXPECT_NE(text.find("fault: daq_read_error\n"), std::string::npos) << text;
  EXPECT_NE(text.find("description: daq_read_error: DAQ returned read_error"), std::string::npos);
  EXPECT_NE(text.find("sample: 2\n"), std::string::npos);
  EXPECT_NE(text.find("cycles: 3 (oldest first)\n"), std::string::npos);
  EXPECT_TRUE(outputs_zeroed(report));
  EXPECT_NE(text.find("outputs: 0 V written to every output in sample 2\n"), std::string::npos);
  std::istringstream lines(text);
  std::string line;
  int rows = 0;
  bool header_seen = false;
  while (std::getline(lines, line)) {
    if (line.rfind("sample,t_s,", 0) == 0) {
      header_seen = true;
    } else if (header_seen) {
      EXPECT_EQ(line.substr(0, 2), std::to_string(rows) + ",");
      ++rows;
    }
  }
  EXPECT_EQ(rows, 3);

  const auto dir = std::filesystem::path(::testing::TempDir()) / "cycle_fault_report";
  std::filesystem::create_directories(dir);
  write_fault_report(report, dir / "fault_report.txt", false);
  std::ifstream f(dir / "fault_report.txt");
  std::stringstream content;
  content << f.rdbuf();
  EXPECT_EQ(content.str().substr(content.str().find("fault:")), text.substr(text.find("fault:")));
}

// A card that takes no write at all, 0 V included: the record and the report must not claim
// 0 V on outputs that still hold the last move.
TEST(ControlCycleTest, FailedZeroingRecordsTheHeldOutputsNotZeroVolts) {
  ScriptedDaq daq(DaqScript{.dead_outputs_from = 6});
  ProportionalScheme scheme;
  ControlCycle cycle(daq, scheme, supervisor_params(), 5, SensorContext{});
  cycle.request_arm();
  std::uint64_t k = 0;
  mpc::Vec2 held{};
  while (!cycle.faulted() && k < 10) {
    const CycleRecord& r = cycle.step(at(k++));
    if (!cycle.faulted()) held = r.u_applied;
  }
  ASSERT_TRUE(cycle.faulted());
  EXPECT_EQ(cycle.supervisor().fault(), Fault::kDaqWriteError);
  const CycleRecord& last = cycle.last();
  EXPECT_EQ(last.write_status, hal::IoStatus::kWriteError);
  ASSERT_NE(held[0], 0.0);
  EXPECT_EQ(last.u_applied[0], held[0]);
  EXPECT_EQ(last.u_applied[1], held[1]);

  const FaultReport report = make_fault_report(cycle);
  EXPECT_FALSE(outputs_zeroed(report));
  const std::string text = format_fault_report(report, false);
  EXPECT_NE(text.find("outputs: writing 0 V failed in sample 5 (write_error); the outputs may "
                      "still be driven"),
            std::string::npos)
      << text;
  EXPECT_EQ(text.find("0 V written to every output"), std::string::npos) << text;
}

TEST(ControlCycleTest, HistoryKeepsTheLastNCyclesOldestFirst) {
  ScriptedDaq daq;
  ProportionalScheme scheme;
  config::SupervisorParams p = supervisor_params();
  p.history_cycles = 7;
  ControlCycle cycle(daq, scheme, p, 5, SensorContext{});
  for (std::uint64_t k = 0; k < 30; ++k) (void)cycle.step(at(k));
  const auto h = cycle.history().snapshot();
  ASSERT_EQ(h.size(), 7u);
  for (std::size_t i = 0; i < h.size(); ++i) EXPECT_EQ(h[i].sample, 23 + i);
}

/// One way to trip each fault from a scripted DAQ, scheme or timing.
struct FaultCase {
  const char* name;
  Fault fault;
  DaqScript daq;
  SchemeScript scheme;
  SensorContext sensors;
  std::uint64_t overrun_from = 0;     // samples >= this one are overruns (0 = none)
  std::uint64_t expected_sample = 0;  // sample in which the fault must latch
  bool write_fault = false;           // a failed non-zero write precedes the zeroing
};

void PrintTo(const FaultCase& c, std::ostream* os) { *os << c.name; }

SensorContext noisy() {
  SensorContext s;
  s.theta_noisy = true;
  s.vibration_noisy = true;
  return s;
}

// Read n happens in sample n - 1; the scheme's update n in sample n - 1 (armed from sample 0).
// overrun_burst = 5, stuck_samples = 20, qp_iteration_limit_burst = 4.
const FaultCase kFaultCases[] = {
    {"sensor_rail", Fault::kSensorRail, {.rail_theta_at = 6}, {}, {}, 0, 5},
    // Frozen from read 6: reads 5 and 6 agree, so the 20th identical reading is read 24.
    {"sensor_stuck", Fault::kSensorStuck, {.stuck_from = 6}, {}, noisy(), 0, 4 + 19, false},
    {"non_finite_input", Fault::kNonFiniteInput, {.nan_theta_at = 6}, {}, {}, 0, 5},
    {"angle_limit", Fault::kAngleLimit, {.theta_jump_at = 6, .theta_jump_v = -0.9}, {}, {}, 0, 5},
    {"vibration_limit",
     Fault::kVibrationLimit,
     {.vib_jump_at = 6, .vib_jump_v = 9.8},
     {},
     {},
     0,
     5},
    {"daq_read_error", Fault::kDaqReadError, {.fail_read_at = 6}, {}, {}, 0, 5},
    {"daq_write_error", Fault::kDaqWriteError, {.fail_write_at = 6}, {}, {}, 0, 5, true},
    {"daq_timeout",
     Fault::kDaqTimeout,
     {.fail_read_at = 6, .read_failure = hal::IoStatus::kTimeout},
     {},
     {},
     0,
     5},
    {"overrun_burst", Fault::kOverrunBurst, {}, {}, {}, 5, 5 + 4},
    {"non_finite_output", Fault::kNonFiniteOutput, {}, {.nan_at = 6}, {}, 0, 5},
    {"non_finite_input_from_scheme",
     Fault::kNonFiniteInput,
     {},
     {.nonfinite_input_at = 6},
     {},
     0,
     5},
    {"qp_iteration_burst", Fault::kQpIterationBurst, {}, {.iteration_limit_from = 6}, {}, 0, 5 + 3},
};

class FaultKindTest : public ::testing::TestWithParam<FaultCase> {};

TEST_P(FaultKindTest, TripsInTheExpectedSampleWithZeroVoltsInThatSample) {
  const FaultCase& c = GetParam();
  // 0.9 V of V_theta is 130 deg with the default k_theta: beyond the 120 deg limit.
  ScriptedDaq daq(c.daq, c.sensors.theta_noisy ? 1e-3 : 0.0);
  ProportionalScheme scheme(0.5, 40.0, 10.0, c.scheme);
  ControlCycle cycle(daq, scheme, supervisor_params(), 5, c.sensors);
  cycle.request_arm();
  std::uint64_t k = 0;
  while (!cycle.faulted() && k < 200) {
    const CycleRecord& r = cycle.step(at(k, c.overrun_from != 0 && k >= c.overrun_from));
    if (!cycle.faulted()) {
      ASSERT_EQ(r.state, SupervisorState::kArmed) << k;
      ASSERT_NE(r.u_applied[0], 0.0) << k;  // driving until the fault
    }
    ++k;
  }
  ASSERT_TRUE(cycle.faulted());
  EXPECT_EQ(cycle.supervisor().fault(), c.fault);
  EXPECT_EQ(cycle.fault_sample(), c.expected_sample);
  const CycleRecord& last = cycle.last();
  EXPECT_EQ(last.sample, c.expected_sample);
  EXPECT_EQ(last.fault, c.fault);
  EXPECT_EQ(last.u_applied[0], 0.0);
  EXPECT_EQ(last.u_applied[1], 0.0);
  EXPECT_TRUE(zero_from_read(daq, c.expected_sample + 1, !c.write_fault));
  // Later samples keep the outputs at 0 V and the scheme idle.
  const std::uint64_t updates = scheme.updates();
  for (int i = 0; i < 5; ++i) (void)cycle.step(at(k++));
  EXPECT_EQ(scheme.updates(), updates);
  EXPECT_TRUE(zero_from_read(daq, c.expected_sample + 1, !c.write_fault));
  EXPECT_EQ(cycle.supervisor().fault(), c.fault);  // latched, not overwritten
}

INSTANTIATE_TEST_SUITE_P(AllFaults, FaultKindTest, ::testing::ValuesIn(kFaultCases),
                         [](const auto& param_info) { return std::string(param_info.param.name); });

TEST(ControlCycleTest, ExternalTripZeroesTheOutputs) {
  ScriptedDaq daq;
  ProportionalScheme scheme;
  ControlCycle cycle(daq, scheme, supervisor_params(), 5, SensorContext{});
  cycle.request_arm();
  for (std::uint64_t k = 0; k < 4; ++k) (void)cycle.step(at(k));
  ASSERT_NE(daq.log().back().motor_daq_v, 0.0);
  cycle.trip({.fault = Fault::kInternalError}, 4, 0.04);
  EXPECT_EQ(cycle.supervisor().fault(), Fault::kInternalError);
  EXPECT_EQ(cycle.fault_sample(), 4u);
  EXPECT_TRUE(test::last_write_is_zero(daq));
  // The trip is the record of sample 4, the one after the last driven sample: no gap, 0 V.
  const CycleRecord& r = cycle.last();
  EXPECT_EQ(r.sample, 4u);
  EXPECT_EQ(r.t_s, 0.04);
  EXPECT_EQ(r.u_applied[0], 0.0);
  EXPECT_EQ(r.u_applied[1], 0.0);
  EXPECT_TRUE(std::isnan(r.y[0]));
  EXPECT_EQ(r.state, SupervisorState::kFault);
  EXPECT_EQ(r.fault, Fault::kInternalError);
  EXPECT_FALSE(r.controlled);
}

TEST(ControlCycleTest, ComputeTimeNeedsAClock) {
  ScriptedDaq daq;
  ProportionalScheme scheme;
  ControlCycle no_clock(daq, scheme, supervisor_params(), 5, SensorContext{});
  EXPECT_TRUE(std::isnan(no_clock.step(at(0)).compute_us));
  ControlCycle clocked(daq, scheme, supervisor_params(), 5, SensorContext{},
                       CycleOptions{.clock = []() noexcept -> std::int64_t { return 5000; }});
  CycleInput in = at(0);
  in.wake_ns = 2000;
  EXPECT_EQ(clocked.step(in).compute_us, 3.0);  // (5000 - 2000) ns
}

TEST(ControlCycleTest, RecordCarriesTimeAndMeasuredAngle) {
  ScriptedDaq daq(DaqScript{.theta_jump_at = 1, .theta_jump_v = 0.3979});
  ProportionalScheme scheme;
  ControlCycle cycle(daq, scheme, supervisor_params(), 5, SensorContext{});
  CycleInput in = at(7);
  in.wake_late_us = 12.5;
  const CycleRecord& r = cycle.step(in);
  EXPECT_EQ(r.sample, 7u);
  EXPECT_DOUBLE_EQ(r.t_s, 7 * kTs);
  EXPECT_EQ(r.wake_late_us, 12.5);
  EXPECT_NEAR(r.theta_meas_deg, 57.29577951308232, 1e-9);  // 1 rad at k_theta = 0.3979 V/rad
  EXPECT_TRUE(std::isnan(r.truth.theta_deg));              // no sim truth on this DAQ
  EXPECT_TRUE(std::isnan(r.truth.tip_mm));
}

}  // namespace
}  // namespace flexctl::runtime
