// The Table 4 metrics (README, "Metric definitions") against signals whose metrics are known in
// closed form, and the streaming accumulator against direct whole-trace computations.

#include "flexctl/app/metrics.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>
#include <stdexcept>
#include <vector>

#include "flexctl/runtime/record.hpp"

namespace {

using flexctl::app::compute_metrics;
using flexctl::app::kDampingLowpassHz;
using flexctl::app::kLowpassPadding;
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
  ASSERT_TRUE(m.tip_max_14_15_mm.has_value());
  EXPECT_DOUBLE_EQ(*m.tip_max_14_15_mm, 0.3);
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
  EXPECT_NEAR(mn.theta_final_deg, -20.0 * 2.5, 1e-9);  // mean of a ramp over [2, 3] s
  // Never reaching t98: no rotation time and no window after it.
  const RunMetrics mf = compute_metrics(neg, -100.0);
  EXPECT_FALSE(mf.rotation_time_s.has_value());
  EXPECT_FALSE(mf.tip_max_after_rotation_mm.has_value());
}

// A window the run does not cover is null, not 0: a 3 s run has no [14, 15] s and no [t98, 15] s
// window, even though it reached its setpoint.
TEST(MetricsTest, WindowsThatTheRunDoesNotCoverAreNull) {
  for (const std::size_t n : {3001UL, 14500UL, 14999UL}) {
    const TruthTrace tr = make_trace(
        n, 1e-3, [](double t) { return std::min(30.0 * t, 45.0); },
        [](double t) { return 0.4 * std::sin(10.0 * t); }, [](double) { return 1.0; },
        [](double) { return 0.0; });
    const RunMetrics m = compute_metrics(tr, 45.0);
    EXPECT_FALSE(m.tip_max_14_15_mm.has_value()) << n;
    EXPECT_FALSE(m.tip_max_after_rotation_mm.has_value()) << n;
    ASSERT_TRUE(m.rotation_time_s.has_value()) << n;
    EXPECT_NEAR(*m.rotation_time_s, 1.47, 1e-9) << n;  // 0.98 x 45 deg at 30 deg/s
  }
  // The sample at 15 s completes both windows.
  const TruthTrace full = make_trace(
      15001, 1e-3, [](double t) { return std::min(30.0 * t, 45.0); },
      [](double t) { return t > 14.0 - 1e-6 ? 0.2 : 0.4; }, [](double) { return 1.0; },
      [](double) { return 0.0; });
  const RunMetrics mf = compute_metrics(full, 45.0);
  ASSERT_TRUE(mf.tip_max_14_15_mm.has_value());
  EXPECT_DOUBLE_EQ(*mf.tip_max_14_15_mm, 0.2);
  ASSERT_TRUE(mf.tip_max_after_rotation_mm.has_value());
  EXPECT_DOUBLE_EQ(*mf.tip_max_after_rotation_mm, 0.4);
}

// t98 is where theta reaches 98 % of the setpoint and stays: a run that reaches it and falls
// back (the 28.5 deg of 45) has none; one that dips out and returns has the return.
TEST(MetricsTest, RotationTimeNeedsThetaToStayAtTheTarget) {
  const double dt = 1e-3;
  // Up to 45 deg by 2 s, then back down to 28.5 deg from 3.9 s on.
  const TruthTrace back = make_trace(
      20001, dt,
      [](double t) {
        if (t < 2.0) return 22.5 * t;
        if (t < 3.9) return 45.0;
        return std::max(45.0 - 20.0 * (t - 3.9), 28.5);
      },
      [](double) { return 0.0; }, [](double) { return 0.0; }, [](double) { return 0.0; });
  const RunMetrics mb = compute_metrics(back, 45.0);
  EXPECT_FALSE(mb.rotation_time_s.has_value());
  EXPECT_FALSE(mb.tip_max_after_rotation_mm.has_value());
  EXPECT_NEAR(mb.theta_final_deg, 28.5, 1e-12);
  // Overshoot past the target, a dip below it between 6 and 7 s, and back for good at 7 s.
  const TruthTrace dip = make_trace(
      20001, dt,
      [](double t) {
        if (t < 2.0) return 25.0 * t;
        if (t >= 6.0 && t < 7.0) return 43.0;
        return 45.0;
      },
      [](double) { return 0.0; }, [](double) { return 0.0; }, [](double) { return 0.0; });
  const RunMetrics md = compute_metrics(dip, 45.0);
  ASSERT_TRUE(md.rotation_time_s.has_value());
  EXPECT_NEAR(*md.rotation_time_s, 7.0, 1e-9);
}

// The mean angular velocity is the slope of theta between its first crossings of 10 % and 90 %
// of the setpoint. On a ramp the crossings' linear interpolation is exact, so the metric is the
// ramp's slope up to the round-off of the grid times.
constexpr double kRampRelTol = 1e-12;
// On a first-order rise the chord between two samples misses the curve's crossing by about
// dt^2 / (8 tau) (the curvature over the slope), 1.6e-7 s at dt = 1 ms and tau = 0.8 s: under
// 1e-7 of the 1.76 s window.
constexpr double kFirstOrderRelTol = 1e-6;

TEST(MetricsTest, MeanAngularVelocityIsTheSlopeBetweenTenAndNinetyPercent) {
  const double dt = 1e-3;
  // 37 deg/s to 45 deg: the levels 4.5 and 40.5 deg fall between grid samples.
  const RunMetrics up = compute_metrics(
      make_trace(
          20001, dt, [](double t) { return std::min(37.0 * t, 45.0); }, [](double) { return 0.0; },
          [](double) { return 0.0; }, [](double) { return 0.0; }),
      45.0);
  ASSERT_TRUE(up.mean_angular_velocity_deg_s.has_value());
  EXPECT_NEAR(*up.mean_angular_velocity_deg_s, 37.0, 37.0 * kRampRelTol);
  // Toward a negative setpoint the velocity is negative; a hold before the ramp does not count.
  const RunMetrics down = compute_metrics(
      make_trace(
          8001, dt, [](double t) { return t < 2.0 ? 0.0 : std::max(-23.0 * (t - 2.0), -40.0); },
          [](double) { return 0.0; }, [](double) { return 0.0; }, [](double) { return 0.0; }),
      -40.0);
  ASSERT_TRUE(down.mean_angular_velocity_deg_s.has_value());
  EXPECT_NEAR(*down.mean_angular_velocity_deg_s, -23.0, 23.0 * kRampRelTol);
  // theta = sp (1 - e^{-t / tau}) crosses 10 % at tau ln(10 / 9) and 90 % at tau ln 10.
  const double tau = 0.8;
  const RunMetrics rise = compute_metrics(
      make_trace(
          10001, dt, [tau](double t) { return 45.0 * (1.0 - std::exp(-t / tau)); },
          [](double) { return 0.0; }, [](double) { return 0.0; }, [](double) { return 0.0; }),
      45.0);
  const double expected = 0.8 * 45.0 / (tau * std::log(9.0));
  ASSERT_TRUE(rise.mean_angular_velocity_deg_s.has_value());
  EXPECT_NEAR(*rise.mean_angular_velocity_deg_s, expected, expected * kFirstOrderRelTol);
  // The first crossings count: an overshoot and a fall back below 90 % change nothing.
  const RunMetrics back = compute_metrics(
      make_trace(
          20001, dt, [](double t) { return t < 3.0 ? std::min(20.0 * t, 50.0) : 30.0; },
          [](double) { return 0.0; }, [](double) { return 0.0; }, [](double) { return 0.0; }),
      45.0);
  ASSERT_TRUE(back.mean_angular_velocity_deg_s.has_value());
  EXPECT_NEAR(*back.mean_angular_velocity_deg_s, 20.0, 20.0 * kRampRelTol);
}

TEST(MetricsTest, MeanAngularVelocityIsNullWithoutARise) {
  const double dt = 1e-3;
  // Never at 90 % of the setpoint.
  const TruthTrace short_of = make_trace(
      20001, dt, [](double t) { return std::min(10.0 * t, 40.0); }, [](double) { return 0.0; },
      [](double) { return 0.0; }, [](double) { return 0.0; });
  EXPECT_FALSE(compute_metrics(short_of, 45.0).mean_angular_velocity_deg_s.has_value());
  // A zero setpoint has no rise, and a run that starts beyond 90 % of its setpoint none to time.
  const TruthTrace still = make_trace(
      2001, dt, [](double) { return 0.0; }, [](double) { return 0.0; }, [](double) { return 0.0; },
      [](double) { return 0.0; });
  EXPECT_FALSE(compute_metrics(still, 0.0).mean_angular_velocity_deg_s.has_value());
  const TruthTrace there = make_trace(
      2001, dt, [](double) { return 45.0; }, [](double) { return 0.0; }, [](double) { return 0.0; },
      [](double) { return 0.0; });
  EXPECT_FALSE(compute_metrics(there, 45.0).mean_angular_velocity_deg_s.has_value());
}

// Every metric has one name, the one its JSON key and the sweep's columns use, and a value that
// reads back through the same table.
TEST(MetricsTest, MetricFieldsNameEveryMetricOnceAndRoundTrip) {
  RunMetrics m;
  m.tip_max_14_15_mm = 1.0;
  m.damping_ratio_pct = 3.0;
  m.theta_final_deg = 4.0;
  m.rotation_time_s = 5.0;
  m.motor_v_peak = 6.0;
  m.pzt_v_peak = 7.0;
  m.mean_angular_velocity_deg_s = 8.0;
  RunMetrics copy;
  for (const flexctl::app::MetricField& f : flexctl::app::kMetricFields) {
    EXPECT_EQ(flexctl::app::find_metric(f.name), &f);
    f.set(copy, f.get(m));
    EXPECT_EQ(f.get(copy), f.get(m)) << f.name;
  }
  EXPECT_FALSE(copy.tip_max_after_rotation_mm.has_value());
  EXPECT_EQ(flexctl::app::find_metric("tip"), nullptr);
  // A plain metric set empty is NaN, which reads back as empty.
  flexctl::app::find_metric("motor_v_peak")->set(copy, std::nullopt);
  EXPECT_TRUE(std::isnan(copy.motor_v_peak));
  EXPECT_FALSE(flexctl::app::find_metric("motor_v_peak")->get(copy).has_value());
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
      const auto damping =
          log_decrement_damping_pct(lowpass_zero_phase(tr.tip_mm, 1.0 / dt, kDampingLowpassHz), 0,
                                    std::min(i15, n), 1.0 / dt);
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
// Forward-backward filtering squares the magnitude of the bilinear Butterworth low-pass of
// order 8, |H|^2 = 1 / (1 + (tan(pi f / fs) / tan(pi fc / fs))^16), and has no phase: an 8 Hz
// sine at fc = 5 Hz keeps its zero crossings and 5.4e-4 of its amplitude, the 10 Hz second mode
// 1.5e-5, the 2 Hz first mode all but 4e-7; a constant stays constant.
TEST(MetricsTest, ZeroPhaseLowPassHasTheSquaredButterworthGainAndNoPhase) {
  const double fs = 1000.0, fc = kDampingLowpassHz;
  for (const double f : {2.0, 8.0, 10.0}) {
    std::vector<double> x(10001);
    for (std::size_t i = 0; i < x.size(); ++i) {
      x[i] = std::sin(2.0 * kPi * f * static_cast<double>(i) / fs);
    }
    const std::vector<double> y = lowpass_zero_phase(x, fs, fc);
    ASSERT_EQ(y.size(), x.size());
    const double r = std::tan(kPi * f / fs) / std::tan(kPi * fc / fs);
    const double gain = 1.0 / (1.0 + std::pow(r, 16));
    // Away from the ends (the padding's transient decays as e^(-6 t) with the slowest pole),
    // sample by sample, to 1e-4 of the gain or 1e-9 of the input (round-off of the cascade).
    for (std::size_t i = 3000; i < 7000; ++i) {
      ASSERT_NEAR(y[i], gain * x[i], std::max(1e-4 * gain, 1e-9)) << f << " Hz, sample " << i;
    }
  }
  std::vector<double> c(500, 2.5);
  c.reserve(c.size() + 2 * kLowpassPadding);
  const double* before = c.data();
  lowpass_zero_phase_in_place(c, fs, fc);
  EXPECT_EQ(c.data(), before);  // the padding fitted the spare capacity: no reallocation
  ASSERT_EQ(c.size(), 500u);
  // Round-off of 2 x 4 sections whose poles sit within 0.03 of z = 1: ~2000 ulps.
  for (double v : c) ASSERT_NEAR(v, 2.5, 1e-11);
}

/// A tip trace [mm] at 1 ms over 20 s: mode 1 (f1, zeta1, unit amplitude) plus a 10 Hz mode at
/// `ratio` of its amplitude with damping zeta2, phases phi and 1.3 phi.
TruthTrace two_mode_trace(double f1, double zeta1, double ratio, double zeta2, double phi) {
  const double w1 = 2.0 * kPi * f1;
  const double w2 = 2.0 * kPi * 10.0;
  return make_trace(
      20001, 1e-3, [](double) { return 45.0; },
      [=](double t) {
        return std::exp(-zeta1 * w1 * t) * std::cos(w1 * std::sqrt(1.0 - zeta1 * zeta1) * t + phi) +
               ratio * std::exp(-zeta2 * w2 * t) *
                   std::cos(w2 * std::sqrt(1.0 - zeta2 * zeta2) * t + 1.3 * phi);
      },
      [](double) { return 0.0; }, [](double) { return 0.0; });
}

// The metric measures the first mode, whatever the second does: mode 1 at the beam's first
// frequencies (1.5 and 2 Hz) from 1.5 to 40 % damping, with a 10 Hz mode of up to 30 % of its
// amplitude and 0.5 to 5 % damping, at several phases.
TEST(MetricsTest, DampingIsTheFirstModesWithASecondModePresent) {
  // The bound the metric is specified to: 0.3 points of damping. Measured worst: 0.21 (2 Hz at
  // 40 %, where a cycle decays by 16x and the filter's roll-off shapes the few cycles left).
  constexpr double kDampingPointsTol = 0.3;
  double worst = 0.0;
  for (const double f1 : {1.5, 2.0}) {
    for (const double zeta1 : {0.015, 0.03, 0.05, 0.1, 0.2, 0.3, 0.4}) {
      for (const double ratio : {0.0, 0.1, 0.3}) {
        for (const double zeta2 : {0.005, 0.01, 0.05}) {
          for (const double phi : {0.0, 0.7, 1.6, 2.5}) {
            const RunMetrics m =
                compute_metrics(two_mode_trace(f1, zeta1, ratio, zeta2, phi), 45.0);
            ASSERT_TRUE(m.damping_ratio_pct.has_value())
                << f1 << " Hz at " << zeta1 << ", ratio " << ratio << ", zeta2 " << zeta2;
            const double err = std::abs(*m.damping_ratio_pct - 100.0 * zeta1);
            worst = std::max(worst, err);
            EXPECT_LE(err, kDampingPointsTol)
                << f1 << " Hz at " << zeta1 << ", ratio " << ratio << ", zeta2 " << zeta2
                << ", phase " << phi << ": " << *m.damping_ratio_pct;
          }
        }
      }
    }
  }
  RecordProperty("worst_damping_error_points", std::to_string(worst));
  std::printf("worst |damping - 100 zeta1| = %.3f points\n", worst);
}

// A mode that is still ringing at the end of the window, or does not decay at all, is the
// signal there, not a noise floor: its damping is measured (0 % for a steady oscillation), with
// the 10 Hz mode beside it.
TEST(MetricsTest, LightlyDampedAndSteadyOscillationsAreMeasured) {
  // Measured within 4e-4 points: all cycles of a clean decay count, the 10 Hz mode is filtered
  // out; 0.01 points still tells 0 from 0.2 %.
  constexpr double kDampingPointsTol = 0.01;
  for (const double zeta1 : {0.0, 0.002, 0.005}) {
    for (const double ratio : {0.0, 0.3}) {
      const RunMetrics m = compute_metrics(two_mode_trace(1.67, zeta1, ratio, 0.01, 0.7), 45.0);
      ASSERT_TRUE(m.damping_ratio_pct.has_value()) << zeta1 << ", ratio " << ratio;
      EXPECT_NEAR(*m.damping_ratio_pct, 100.0 * zeta1, kDampingPointsTol) << zeta1;
    }
  }
}

// An overdamped first mode has no cycles to measure: null, also when a lightly damped 10 Hz
// mode rings on top of it (which the filter leaves at 1.5e-5 and the half-cycle length rule
// refuses).
TEST(MetricsTest, OverdampedFirstModeGivesNull) {
  const double w = 2.0 * kPi * 2.0;
  for (const double zeta : {1.0, 1.5, 3.0}) {
    for (const double ratio : {0.0, 0.1, 0.3}) {
      const TruthTrace tr = make_trace(
          20001, 1e-3, [](double) { return 45.0; },
          [=](double t) {
            // Free response from a unit deflection at rest.
            double x = 0.0;
            if (zeta == 1.0) {
              x = (1.0 + w * t) * std::exp(-w * t);
            } else {
              const double s1 = -zeta * w + w * std::sqrt(zeta * zeta - 1.0);
              const double s2 = -zeta * w - w * std::sqrt(zeta * zeta - 1.0);
              x = (s2 * std::exp(s1 * t) - s1 * std::exp(s2 * t)) / (s2 - s1);
            }
            return x + ratio * std::exp(-0.01 * 62.8 * t) * std::cos(62.8 * t);
          },
          [](double) { return 0.0; }, [](double) { return 0.0; });
      EXPECT_FALSE(compute_metrics(tr, 45.0).damping_ratio_pct.has_value())
          << "zeta " << zeta << ", ratio " << ratio;
    }
  }
}

// A decay into a noise floor: mode 1 at 5 % from 1 mm, plus seeded random vibration at the same
// mode (white noise through a 2 Hz, 5 % resonator) of 0.5 % rms of that start. The half cycles
// in the noise are left out, so the regression sees the decay: within the bound above. Without
// the floor the noise flattens the tail (the regression on all half cycles reads 2.6 %).
TEST(MetricsTest, HalfCyclesBelowTheNoiseFloorAreLeftOut) {
  constexpr double kDampingPointsTol = 0.3;
  const double w = 2.0 * kPi * 2.0, zeta = 0.05, dt = 1e-3;
  std::mt19937 rng{42};
  std::normal_distribution<double> white(0.0, 1.0);
  std::vector<double> noise(20001, 0.0);
  double x = 0.0, v = 0.0;
  for (double& n : noise) {  // semi-implicit Euler of x'' + 2 zeta w x' + w^2 x = white
    v += dt * (white(rng) / std::sqrt(dt) - 2.0 * zeta * w * v - w * w * x);
    x += dt * v;
    n = x;
  }
  double rms = 0.0;
  for (const double n : noise) rms += n * n;
  rms = std::sqrt(rms / static_cast<double>(noise.size()));
  const TruthTrace tr = make_trace(
      20001, dt, [](double) { return 45.0; },
      [&](double t) {
        const auto i = static_cast<std::size_t>(std::lround(t / dt));
        return std::exp(-zeta * w * t) * std::cos(w * std::sqrt(1.0 - zeta * zeta) * t) +
               0.005 * noise[i] / rms;
      },
      [](double) { return 0.0; }, [](double) { return 0.0; });
  const RunMetrics m = compute_metrics(tr, 45.0);
  ASSERT_TRUE(m.damping_ratio_pct.has_value());
  std::printf("decay into the noise: %.3f %% for %.1f %%\n", *m.damping_ratio_pct, 100.0 * zeta);
  EXPECT_NEAR(*m.damping_ratio_pct, 100.0 * zeta, kDampingPointsTol);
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
