// Step-test plan tables and the per-sample player.

#include "flexctl/identification/plan.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <string>
#include <vector>

#include "flexctl/identification/estimate.hpp"
#include "support/alloc_counter.hpp"

namespace flexctl::identification {
namespace {

constexpr double kTs = 0.01;

/// Small plan for table checks: 0.05 s pulses, 1 s holds, 0.2 s rests, 2 repeats.
PlanParams small_params() {
  PlanParams p;
  p.motor_amplitude_v = 2.0;
  p.pzt_amplitude_v = 100.0;
  p.motor_pulse_s = 0.05;
  p.hold_s = 1.0;
  p.rest_s = 0.2;
  p.repeats = 2;
  p.travel_limit_rad = 1.0;
  return p;
}

std::vector<PlanSegment> segments_of(const StepTestPlan& plan, Mv mv) {
  std::vector<PlanSegment> out;
  for (const PlanSegment& s : plan.segments()) {
    if (s.mv == mv) out.push_back(s);
  }
  return out;
}

TEST(StepTestPlan, SegmentsTileThePlanInOrder) {
  const StepTestPlan plan(small_params(), kTs);
  ASSERT_FALSE(plan.segments().empty());
  std::int64_t at = 0;
  for (const PlanSegment& s : plan.segments()) {
    EXPECT_EQ(s.begin, at);
    EXPECT_GT(s.end, s.begin);
    at = s.end;
  }
  EXPECT_EQ(at, plan.length());
  EXPECT_EQ(plan.pulse_samples(), 5);
  EXPECT_EQ(plan.hold_samples(), 100);
  EXPECT_EQ(plan.rest_samples(), 20);
  // Per repeat: motor rest + 2 (pulse + hold), PZT rest + 2 hold.
  EXPECT_EQ(plan.length(), 2 * (20 + 2 * (5 + 100)) + 2 * (20 + 2 * 100));
  EXPECT_DOUBLE_EQ(plan.duration_s(), static_cast<double>(plan.length()) * kTs);
}

TEST(StepTestPlan, MotorBlockIsRestPulseHoldReturnHoldPerRepeat) {
  const PlanParams p = small_params();
  const StepTestPlan plan(p, kTs);
  const std::vector<PlanSegment> motor = segments_of(plan, Mv::kMotor);
  ASSERT_EQ(motor.size(), 10u);
  const SegmentKind kinds[5] = {SegmentKind::kRest, SegmentKind::kStep, SegmentKind::kHold,
                                SegmentKind::kReturn, SegmentKind::kHold};
  const double levels[5] = {0.0, p.motor_amplitude_v, 0.0, -p.motor_amplitude_v, 0.0};
  const std::int64_t lengths[5] = {20, 5, 100, 5, 100};
  for (std::size_t i = 0; i < motor.size(); ++i) {
    SCOPED_TRACE("segment " + std::to_string(i));
    EXPECT_EQ(motor[i].kind, kinds[i % 5]);
    EXPECT_EQ(motor[i].repeat, static_cast<int>(i / 5));
    EXPECT_EQ(motor[i].end - motor[i].begin, lengths[i % 5]);
    EXPECT_EQ(motor[i].level_v, levels[i % 5]);
    for (std::int64_t t = motor[i].begin; t < motor[i].end; ++t) {
      ASSERT_EQ(plan.at(t).v_m_v, levels[i % 5]) << "sample " << t;
      ASSERT_EQ(plan.at(t).v_p_v, 0.0) << "the PZT must be at 0 V in the motor block";
    }
  }
}

TEST(StepTestPlan, MotorPulsesAlternateSoTheArmReturns) {
  const StepTestPlan plan(small_params(), kTs);
  // The angle integrates v_m: the running sum of v_m is the excursion (in V samples).
  double area = 0.0;
  double max_area = 0.0;
  double last_pulse = -1.0;  // the first pulse is positive
  for (const PlanSegment& s : segments_of(plan, Mv::kMotor)) {
    if (s.level_v != 0.0) {
      EXPECT_EQ(s.level_v, -std::copysign(2.0, last_pulse)) << "pulses must alternate in sign";
      last_pulse = s.level_v;
    }
    for (std::int64_t t = s.begin; t < s.end; ++t) {
      area += plan.at(t).v_m_v;
      max_area = std::max(max_area, std::abs(area));
    }
  }
  EXPECT_EQ(area, 0.0) << "the motor block must bring the arm back";
  // Never more than one pulse of travel away from the start.
  EXPECT_DOUBLE_EQ(max_area, 2.0 * 5);
}

TEST(StepTestPlan, PztBlockStepsAndReturnsWithTheMotorAtZero) {
  const PlanParams p = small_params();
  const StepTestPlan plan(p, kTs);
  const std::vector<PlanSegment> pzt = segments_of(plan, Mv::kPzt);
  ASSERT_EQ(pzt.size(), 6u);
  const SegmentKind kinds[3] = {SegmentKind::kRest, SegmentKind::kStep, SegmentKind::kReturn};
  const double levels[3] = {0.0, p.pzt_amplitude_v, 0.0};
  const std::int64_t lengths[3] = {20, 100, 100};
  for (std::size_t i = 0; i < pzt.size(); ++i) {
    SCOPED_TRACE("segment " + std::to_string(i));
    EXPECT_EQ(pzt[i].kind, kinds[i % 3]);
    EXPECT_EQ(pzt[i].repeat, static_cast<int>(i / 3));
    EXPECT_EQ(pzt[i].end - pzt[i].begin, lengths[i % 3]);
    for (std::int64_t t = pzt[i].begin; t < pzt[i].end; ++t) {
      ASSERT_EQ(plan.at(t).v_p_v, levels[i % 3]) << "sample " << t;
      ASSERT_EQ(plan.at(t).v_m_v, 0.0) << "the motor must be at 0 V in the PZT block";
    }
  }
  EXPECT_EQ(plan.at(plan.length() - 1).v_p_v, 0.0) << "the plan ends at rest";
}

TEST(StepTestPlan, OutsideTheTableIsZero) {
  const StepTestPlan plan(small_params(), kTs);
  EXPECT_EQ(plan.at(-1).v_m_v, 0.0);
  EXPECT_EQ(plan.at(plan.length()).v_p_v, 0.0);
}

TEST(StepTestPlan, PrbsIsSeededBoundedAlternatingAndEndsAtRest) {
  PlanParams p = small_params();
  p.prbs = true;
  p.prbs_bit_s = 0.02;
  p.hold_s = 2.0;
  p.repeats = 4;
  const StepTestPlan a(p, kTs);
  const StepTestPlan b(p, kTs);
  ASSERT_EQ(a.length(), b.length());
  EXPECT_TRUE(std::equal(a.motor_v().begin(), a.motor_v().end(), b.motor_v().begin()));
  EXPECT_TRUE(std::equal(a.pzt_v().begin(), a.pzt_v().end(), b.pzt_v().begin()));
  p.prbs_seed = 2;
  const StepTestPlan c(p, kTs);
  EXPECT_FALSE(std::equal(a.pzt_v().begin(), a.pzt_v().end(), c.pzt_v().begin()))
      << "another seed must give another sequence";

  // As long as the step plan it replaces.
  PlanParams steps = p;
  steps.prbs = false;
  EXPECT_EQ(a.length(), StepTestPlan(steps, kTs).length());

  // Bounded by A, motor pulses in +/- pairs of equal width, angle within one pulse of travel.
  double area = 0.0;
  double max_area = 0.0;
  std::vector<std::int64_t> widths;
  std::vector<double> signs;
  std::int64_t run = 0;
  double run_level = 0.0;
  for (std::int64_t t = 0; t < a.length(); ++t) {
    const double vm = a.at(t).v_m_v;
    const double vp = a.at(t).v_p_v;
    ASSERT_LE(std::abs(vm), p.motor_amplitude_v);
    ASSERT_LE(std::abs(vp), p.pzt_amplitude_v);
    ASSERT_TRUE(vm == 0.0 || vp == 0.0) << "one MV at a time";
    ASSERT_TRUE(vp == 0.0 || std::abs(vp) == p.pzt_amplitude_v) << "binary PZT levels";
    area += vm;
    max_area = std::max(max_area, std::abs(area));
    if (vm != run_level) {
      if (run_level != 0.0) {
        widths.push_back(run);
        signs.push_back(run_level);
      }
      run = 0;
      run_level = vm;
    }
    ++run;
  }
  ASSERT_GE(widths.size(), 4u);
  ASSERT_EQ(widths.size() % 2, 0u);
  for (std::size_t i = 0; i + 1 < widths.size(); i += 2) {
    EXPECT_GT(signs[i], 0.0);
    EXPECT_LT(signs[i + 1], 0.0);
    EXPECT_EQ(widths[i], widths[i + 1]) << "a pulse pair must return the arm";
    EXPECT_GE(widths[i], (a.pulse_samples() + 1) / 2);
    EXPECT_LE(widths[i], a.pulse_samples());
  }
  EXPECT_EQ(area, 0.0);
  EXPECT_LE(max_area, p.motor_amplitude_v * static_cast<double>(a.pulse_samples()));

  // Each block: rest, PRBS, hold at 0 V.
  for (const Mv mv : {Mv::kMotor, Mv::kPzt}) {
    const std::vector<PlanSegment> s = segments_of(a, mv);
    ASSERT_EQ(s.size(), 3u);
    EXPECT_EQ(s[0].kind, SegmentKind::kRest);
    EXPECT_EQ(s[1].kind, SegmentKind::kPrbs);
    EXPECT_EQ(s[2].kind, SegmentKind::kHold);
    EXPECT_EQ(s[2].end - s[2].begin, a.hold_samples());
    for (std::int64_t t = s[2].begin; t < s[2].end; ++t) {
      ASSERT_EQ(a.at(t).v_m_v, 0.0);
      ASSERT_EQ(a.at(t).v_p_v, 0.0);
    }
  }
}

TEST(StepTestPlan, RejectsBadSettingsWithTheirNames) {
  const auto message = [](PlanParams p, double ts = kTs) -> std::string {
    try {
      const StepTestPlan plan(p, ts);
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "";
  };
  PlanParams p = small_params();
  p.motor_amplitude_v = 0.0;
  EXPECT_NE(message(p).find("motor_amplitude_v"), std::string::npos);
  p = small_params();
  p.pzt_amplitude_v = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(message(p).find("pzt_amplitude_v"), std::string::npos);
  p = small_params();
  p.motor_pulse_s = 0.004;  // under one sample
  EXPECT_NE(message(p).find("motor_pulse_s"), std::string::npos);
  p = small_params();
  p.rest_s = 0.05;  // 5 samples: too few for a baseline
  EXPECT_NE(message(p).find("rest_s"), std::string::npos);
  p = small_params();
  p.repeats = 0;
  EXPECT_NE(message(p).find("repeats"), std::string::npos);
  p = small_params();
  p.travel_limit_rad = -1.0;
  EXPECT_NE(message(p).find("travel_limit_rad"), std::string::npos);
  p = small_params();
  p.pzt_limit_v = 50.0;
  EXPECT_NE(message(p).find("PZT amplifier limit"), std::string::npos);
  p = small_params();
  p.hold_s = 1e9;
  EXPECT_NE(message(p).find("hold_s"), std::string::npos);
  EXPECT_NE(message(small_params(), 0.0).find("period_s"), std::string::npos);
}

class PlanPlayerTest : public ::testing::Test {
 protected:
  PlanPlayerTest() : plan_(small_params(), kTs), player_(plan_) {}
  StepTestPlan plan_;
  PlanPlayer player_;
};

TEST_F(PlanPlayerTest, PlaysTheTableThenReportsDoneWithZeroOutputs) {
  PlanOutputs out;
  for (std::int64_t i = 0; i < plan_.length(); ++i) {
    ASSERT_EQ(player_.step(0.0, out), PlayerStatus::kRunning);
    ASSERT_EQ(out.v_m_v, plan_.at(i).v_m_v);
    ASSERT_EQ(out.v_p_v, plan_.at(i).v_p_v);
  }
  EXPECT_EQ(player_.sample(), plan_.length());
  out = PlanOutputs{1.0, 1.0};
  EXPECT_EQ(player_.step(0.0, out), PlayerStatus::kDone);
  EXPECT_EQ(out.v_m_v, 0.0);
  EXPECT_EQ(out.v_p_v, 0.0);
  EXPECT_EQ(player_.step(0.0, out), PlayerStatus::kDone);
}

TEST_F(PlanPlayerTest, TravelLimitAbortsAndLeavesOutputsAtZero) {
  PlanOutputs out;
  // Advance into the first motor pulse, then report an angle past the limit.
  const std::int64_t pulse = plan_.segments()[1].begin;
  for (std::int64_t i = 0; i <= pulse; ++i)
    ASSERT_EQ(player_.step(0.1, out), PlayerStatus::kRunning);
  ASSERT_NE(out.v_m_v, 0.0);
  EXPECT_EQ(player_.step(-1.01, out), PlayerStatus::kAbort);
  EXPECT_EQ(out.v_m_v, 0.0);
  EXPECT_EQ(out.v_p_v, 0.0);
  EXPECT_EQ(player_.abort_reason(), AbortReason::kTravelLimit);
  EXPECT_EQ(player_.abort_theta_rad(), -1.01);
  // Final: back within the limit the outputs stay at 0 V.
  for (int i = 0; i < 100; ++i) {
    out = PlanOutputs{3.0, 3.0};
    ASSERT_EQ(player_.step(0.0, out), PlayerStatus::kAbort);
    ASSERT_EQ(out.v_m_v, 0.0);
    ASSERT_EQ(out.v_p_v, 0.0);
  }
  player_.reset();
  EXPECT_EQ(player_.status(), PlayerStatus::kRunning);
  EXPECT_EQ(player_.sample(), 0);
}

TEST_F(PlanPlayerTest, AngleAtTheLimitIsAllowedAndNonFiniteAborts) {
  PlanOutputs out;
  EXPECT_EQ(player_.step(1.0, out), PlayerStatus::kRunning) << "|theta| == limit is inside";
  EXPECT_EQ(player_.step(std::numeric_limits<double>::quiet_NaN(), out), PlayerStatus::kAbort);
  EXPECT_EQ(player_.abort_reason(), AbortReason::kNonFiniteAngle);
  EXPECT_EQ(out.v_m_v, 0.0);
}

TEST_F(PlanPlayerTest, AbortIsFinalAndKeepsTheFirstReason) {
  PlanOutputs out;
  ASSERT_EQ(player_.step(0.0, out), PlayerStatus::kRunning);
  player_.abort();
  EXPECT_EQ(player_.status(), PlayerStatus::kAbort);
  EXPECT_EQ(player_.abort_reason(), AbortReason::kRequested);
  EXPECT_EQ(player_.step(0.0, out), PlayerStatus::kAbort);
  EXPECT_EQ(out.v_m_v, 0.0);
  EXPECT_EQ(out.v_p_v, 0.0);
  EXPECT_EQ(player_.step(5.0, out), PlayerStatus::kAbort);
  EXPECT_EQ(player_.abort_reason(), AbortReason::kRequested);
}

TEST_F(PlanPlayerTest, PlayerAndRecordingDoNotAllocate) {
  ASSERT_TRUE(test::allocation_counter_works());
  Recording rec(plan_.length());
  PlanOutputs out;
  test::AllocationCounter counter;
  for (std::int64_t i = 0; i < 3 * plan_.length(); ++i) {
    if (player_.step(0.0, out) == PlayerStatus::kDone) player_.reset();
    (void)rec.push(0.0, 0.0, out.v_m_v, out.v_p_v);
  }
  player_.abort();
  (void)player_.step(0.0, out);
  EXPECT_EQ(counter.count(), 0u);
  EXPECT_EQ(rec.size(), plan_.length());
  EXPECT_FALSE(rec.push(0.0, 0.0, 0.0, 0.0)) << "a full recording refuses samples";
}

}  // namespace
}  // namespace flexctl::identification
