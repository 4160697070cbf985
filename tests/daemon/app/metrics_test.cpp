// The Table 4 metrics (DESIGN.md section 7) against signals whose metrics are known in closed
// form, and the streaming accumulator against direct whole-trace computations.

#include "flexctl/app/metrics.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <stdexcept>
#include <vector>

#include "flexctl/runtime/record.hpp"

namespace {

using flexctl::app::compute_metrics;
using flexctl::app::log_decrement_damping_pct;
using flexctl::app::lowpass_zero_phase;
using flexctl::app::lowpass_zero_phase_in_place;
using flexctl::app::MetricsAccumulator;
using flexctl::app::RunMetrics;
using flexctl::app::TruthTrace;

constexpr double kPi = std::numbers::pi;

/// n samples at dt from t = 0 of the given signals.
template <class Theta, class Tip, class Vm, class Vp>
TruthTrace make_trace(std::size_t n, double dt, Theta theta, Tip tip, Vm vm, Vp vp) {
  TruthTrace tr;
  tr.dt_s = dt;
  for (std::size_t i = 0; i < n; ++i) {
    const double t = static_cast<double>(i) * dt;
    tr.push(t, theta(t), tip(t), vm(t), vp(t));
  }
  return tr;
}

// x(t) = e^{-zeta w t} cos(w_d t) has the log decrement 2 pi zeta / sqrt(1 - zeta^2) per
// cycle, from which the metric's formula gives back exactly 100 zeta [%].
TEST(MetricsTest, DampingOfADecayingSineIsItsDampingRatio) {
  for (const double zeta : {0.01, 0.03, 0.08}) {
    const double w = 2.0 * kPi * 2.0;  // 2 Hz, well inside the 5 Hz low-pass
    const double wd = w * std::sqrt(1.0 - zeta * zeta);
    const TruthTrace tr = make_trace(
        20001, 1e-3, [](double) { return 45.0; },
        [&](double t) { return std::exp(-zeta * w * t) * std::cos(wd * t); },
        [](double) { return 0.0; }, [](double) { return 0.0; });
    const RunMetrics m = compute_metrics(tr, 45.0);
    ASSERT_TRUE(m.damping_ratio_pct.has_value()) << zeta;
    // Extrema fall on the 1 ms grid: the amplitude of each is off by up to 1 - cos(w dt / 2)
    // (5e-5) relative, which biases the regression slope by far less than 0.1 % of the ratio;
    // the zero-phase filter's gain varies by under 1e-3 across the signal's bandwidth.
    EXPECT_NEAR(*m.damping_ratio_pct, 100.0 * zeta, 2e-3 * 100.0 * zeta) << zeta;
  }
}

TEST(MetricsTest, WindowsTimesAndPeaksOnKnownSignals) {
  // theta ramps at 10 deg/s to 50 deg and holds (t98 = 4.9 s); the tip is 0.3 mm inside
  // [14, 15] s and 0.1 mm elsewhere, with spikes just outside [14, 15] s (0.7 mm at 13.998 s,
  // inside [t98, 15] s; 0.9 mm at 15.002 s, outside both) and of 0.5 mm before t98.
  const double dt = 1e-3;
  const TruthTrace tr = make_trace(
      20001, dt, [](double t) { return std::min(10.0 * t, 50.0); },
      [](double t) {
        if (std::abs(t - 13.998) < 1e-6) return -0.7;
        if (std::abs(t - 15.002) < 1e-6) return 0.9;
        if (std::abs(t - 3.0) < 1e-6) return 0.5;
        return (t > 14.0 - 1e-6 && t < 15.0 + 1e-6) ? -0.3 : 0.1;
      },
      [](double t) { return t < 1.0 ? -24.0 : 3.0; },
      [](double t) { return std::abs(t - 7.0) < 1e-6 ? 150.0 : -2.0; });
  const RunMetrics m = compute_metrics(tr, 50.0);
  EXPECT_DOUBLE_EQ(m.tip_max_14_15_mm, 0.3);
  ASSERT_TRUE(m.rotation_time_s.has_value());
  EXPECT_NEAR(*m.rotation_time_s, 4.9, 1e-9);  // first sample at 0.98 x 50 deg
  ASSERT_TRUE(m.tip_max_after_rotation_mm.has_value());
  EXPECT_DOUBLE_EQ(*m.tip_max_after_rotation_mm, 0.7);
  EXPECT_DOUBLE_EQ(m.theta_final_deg, 50.0);
  EXPECT_DOUBLE_EQ(m.motor_v_peak, 24.0);
  EXPECT_DOUBLE_EQ(m.pzt_v_peak, 150.0);

  // Toward a negative setpoint, t98 is the first sample at or below 0.98 of it.
  const TruthTrace neg = make_trace(
      3001, dt, [](double t) { return -20.0 * t; }, [](double) { return 0.0; },
      [](double) { return 0.0; }, [](double) { return 0.0; });
  const RunMetrics mn = compute_metrics(neg, -40.0);
  ASSERT_TRUE(mn.rotation_time_s.has_value());
  EXPECT_NEAR(*mn.rotation_time_s, 1.96, 1e-9);
  // Shorter than 14 s: the window is empty, the mean is over the last second.
  EXPECT_EQ(mn.tip_max_14_15_mm, 0.0);
  EXPECT_NEAR(mn.theta_final_deg, -20.0 * 2.5, 1e-9);  // mean of a ramp over [2, 3] s
  // Never reaching t98: no rotation time and no window after it.
  const RunMetrics mf = compute_metrics(neg, -100.0);
  EXPECT_FALSE(mf.rotation_time_s.has_value());
  EXPECT_FALSE(mf.tip_max_after_rotation_mm.has_value());
}

// The accumulator keeps a ring of the last second instead of theta and the running window
// indices instead of the times: each metric must be what a pass over the whole trace gives,
// bit for bit, whatever the run length (a fault ends a run early).
TEST(MetricsTest, StreamingEqualsTheWholeTraceComputation) {
  for (const std::size_t n : {1UL, 2UL, 700UL, 1001UL, 1002UL, 9000UL, 14500UL, 20001UL}) {
    for (const double dt : {1e-3, 1e-2}) {
      const TruthTrace tr = make_trace(
          n, dt, [](double t) { return 45.0 * (1.0 - std::exp(-t)) + 0.3 * std::sin(17.0 * t); },
          [](double t) {
            return std::exp(-0.2 * t) * std::sin(12.0 * t) + 0.01 * std::cos(90 * t);
          },
          [](double t) { return 5.0 * std::sin(3.0 * t); },
          [](double t) { return 80.0 * std::cos(5.0 * t); });
      const RunMetrics m = compute_metrics(tr, 45.0);

      // Direct: the mean over every sample within 1 s (1 ns slack) of the last one, in order.
      const double t_last = tr.t_s.back();
      double sum = 0.0;
      std::size_t count = 0;
      std::size_t i15 = n;
      for (std::size_t i = 0; i < n; ++i) {
        if (!(tr.t_s[i] < t_last - 1.0 - 1e-9)) {
          sum += tr.theta_deg[i];
          ++count;
        }
        if (i15 == n && !(tr.t_s[i] < 15.0 - 1e-9)) i15 = i + 1;
      }
      EXPECT_EQ(m.theta_final_deg, sum / static_cast<double>(count)) << n << " " << dt;
      const auto damping = log_decrement_damping_pct(lowpass_zero_phase(tr.tip_mm, 1.0 / dt, 5.0),
                                                     0, std::min(i15, n));
      ASSERT_EQ(m.damping_ratio_pct.has_value(), damping.has_value()) << n << " " << dt;
      if (damping) {
        EXPECT_EQ(*m.damping_ratio_pct, *damping) << n << " " << dt;
      }
      double vm = 0.0;
      for (double v : tr.v_m_v) vm = std::max(vm, std::abs(v));
      EXPECT_EQ(m.motor_v_peak, vm);
    }
  }
}

// As a record sink the accumulator reads each record's truth and applied outputs: the metrics
// of records are those of the same values pushed as samples, bit for bit, and a record without
// truth (hardware, the trip of an internal error) is no sample at all.
TEST(MetricsTest, RecordsAreSamplesOfTheirTruthAndRecordsWithoutTruthAreSkipped) {
  constexpr std::size_t kN = 2001;
  constexpr double kTs = 0.01;
  MetricsAccumulator from_values(kTs, 45.0, kN);
  MetricsAccumulator from_records(kTs, 45.0, kN);
  for (std::size_t k = 0; k < kN; ++k) {
    flexctl::runtime::CycleRecord rec;
    rec.sample = k;
    rec.t_s = static_cast<double>(k) * kTs;
    rec.truth = {.theta_deg = 45.0 * (1.0 - std::exp(-rec.t_s)),
                 .tip_mm = std::exp(-0.3 * rec.t_s) * std::sin(12.0 * rec.t_s)};
    rec.u_applied = {3.0 * std::sin(rec.t_s), 50.0 * std::cos(rec.t_s)};
    from_values.push(rec.t_s, rec.truth.theta_deg, rec.truth.tip_mm, rec.u_applied[0],
                     rec.u_applied[1]);
    flexctl::runtime::RecordSink& sink = from_records;
    sink.push(rec);
    if (k == kN / 2) {
      flexctl::runtime::CycleRecord no_truth = rec;  // NaN truth, as on hardware
      no_truth.truth = {};
      no_truth.u_applied = {1e6, 1e6};  // would set the peaks if it counted
      sink.push(no_truth);
    }
  }
  const RunMetrics a = from_values.finish();
  const RunMetrics b = from_records.finish();
  EXPECT_EQ(a.tip_max_14_15_mm, b.tip_max_14_15_mm);
  EXPECT_EQ(a.theta_final_deg, b.theta_final_deg);
  EXPECT_EQ(a.motor_v_peak, b.motor_v_peak);
  EXPECT_EQ(a.pzt_v_peak, b.pzt_v_peak);
  EXPECT_EQ(a.damping_ratio_pct, b.damping_ratio_pct);
  EXPECT_EQ(a.rotation_time_s, b.rotation_time_s);
  EXPECT_LT(b.motor_v_peak, 10.0);
}

// Forward-backward filtering squares the magnitude of the bilinear Butterworth low-pass,
// |H|^2 = 1 / (1 + (tan(pi f / fs) / tan(pi fc / fs))^4), and has no phase: an 8 Hz sine at
// fc = 5 Hz keeps its zero crossings and 0.1324 of its amplitude; a constant stays constant.
TEST(MetricsTest, ZeroPhaseLowPassHasTheSquaredButterworthGainAndNoPhase) {
  const double fs = 1000.0, fc = 5.0, f = 8.0;
  std::vector<double> x(10001);
  for (std::size_t i = 0; i < x.size(); ++i)
    x[i] = std::sin(2.0 * kPi * f * static_cast<double>(i) / fs);
  const std::vector<double> y = lowpass_zero_phase(x, fs, fc);
  ASSERT_EQ(y.size(), x.size());
  const double r = std::tan(kPi * f / fs) / std::tan(kPi * fc / fs);
  const double gain = 1.0 / (1.0 + r * r * r * r);
  // Away from the ends (the padding's transient decays as 0.978^k), sample by sample.
  for (std::size_t i = 3000; i < 7000; ++i) {
    ASSERT_NEAR(y[i], gain * x[i], 1e-4 * gain) << i;
  }
  std::vector<double> c(500, 2.5);
  c.reserve(c.size() + 18);
  const double* before = c.data();
  lowpass_zero_phase_in_place(c, fs, fc);
  EXPECT_EQ(c.data(), before);  // the padding fitted the spare capacity: no reallocation
  ASSERT_EQ(c.size(), 500u);
  for (double v : c) ASSERT_NEAR(v, 2.5, 1e-12);
}

TEST(MetricsTest, MisuseIsAnError) {
  EXPECT_THROW(MetricsAccumulator(0.0, 45.0, 10), std::invalid_argument);
  EXPECT_THROW(MetricsAccumulator(std::nan(""), 45.0, 10), std::invalid_argument);
  MetricsAccumulator twice(1e-3, 45.0, 10);
  twice.push(0.0, 0.0, 0.0, 0.0, 0.0);
  (void)twice.finish();
  EXPECT_THROW((void)twice.finish(), std::logic_error);
  // Samples at half the declared spacing overflow the last-second ring: refused, not a mean
  // over part of the second.
  MetricsAccumulator dense(1e-2, 45.0, 1000);
  for (int i = 0; i < 1000; ++i) dense.push(i * 5e-3, 1.0, 0.0, 0.0, 0.0);
  EXPECT_THROW((void)dense.finish(), std::logic_error);
  // So is a run far longer than announced when it was announced shorter than a second.
  MetricsAccumulator longer(1e-3, 45.0, 10);
  for (int i = 0; i < 2000; ++i) longer.push(i * 1e-3, 1.0, 0.0, 0.0, 0.0);
  EXPECT_THROW((void)longer.finish(), std::logic_error);
  // Announced short and pushed as announced: exact.
  MetricsAccumulator exact(1e-3, 45.0, 10);
  for (int i = 0; i < 10; ++i) exact.push(i * 1e-3, static_cast<double>(i), 0.0, 0.0, 0.0);
  EXPECT_EQ(exact.finish().theta_final_deg, 4.5);
}

}  // namespace
