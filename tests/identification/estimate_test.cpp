// Estimation on synthetic data from known step models: a 2 x 2 plant of discrete difference
// equations (integrating, first order, second order) with white measurement noise.

#include "flexctl/identification/estimate.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <numbers>
#include <random>
#include <sstream>
#include <string>
#include <vector>

namespace flexctl::identification {
namespace {

constexpr double kTs = 0.01;
constexpr int kModelLength = 1000;  // 10 s
constexpr double kNoiseV = 1e-3;    // measurement noise on both CVs [V]

/// y(t) = -sum a_i y(t-i) + sum b_i u(t-i): a discrete SISO system and its exact step response.
class Difference {
 public:
  Difference(std::vector<double> a, std::vector<double> b)
      : a_(std::move(a)), b_(std::move(b)), y_(a_.size(), 0.0), u_(b_.size(), 0.0) {}

  /// Output at this sample from the past; then `u` is applied from this sample on.
  double step(double u) {
    double y = 0.0;
    for (std::size_t i = 0; i < a_.size(); ++i) y -= a_[i] * y_[i];
    for (std::size_t i = 0; i < b_.size(); ++i) y += b_[i] * u_[i];
    shift(y_, y);
    shift(u_, u);
    return y;
  }

  [[nodiscard]] Eigen::VectorXd step_response(int n) const {
    Difference d(a_, b_);
    (void)d.step(1.0);
    Eigen::VectorXd s(n);
    for (int k = 0; k < n; ++k) s(k) = d.step(1.0);
    return s;
  }

 private:
  static void shift(std::vector<double>& v, double x) {
    if (v.empty()) return;
    for (std::size_t i = v.size() - 1; i > 0; --i) v[i] = v[i - 1];
    v[0] = x;
  }
  std::vector<double> a_, b_;
  std::vector<double> y_, u_;
};

Difference first_order(double gain, double tau_s) {
  const double alpha = std::exp(-kTs / tau_s);
  return Difference({-alpha}, {gain * (1.0 - alpha)});
}

Difference second_order(double gain, double freq_hz, double zeta) {
  const double w = 2.0 * std::numbers::pi * freq_hz;
  const double r = std::exp(-zeta * w * kTs);
  const double c = 2.0 * r * std::cos(w * std::sqrt(1.0 - zeta * zeta) * kTs);
  const double g = 0.5 * gain * (1.0 - c + r * r);
  return Difference({-c, r * r}, {g, g});
}

/// Slope [per sample per input unit] after a first-order lag: (1 - z^-1)(1 - alpha z^-1).
Difference integrating(double slope, double lag_s) {
  const double alpha = std::exp(-kTs / lag_s);
  return Difference({-(1.0 + alpha), alpha}, {slope * (1.0 - alpha)});
}

/// The synthetic rig: [cv][mv] pairs, noise on both CVs.
struct SyntheticPlant {
  std::array<std::array<Difference, 2>, 2> pair{
      {{integrating(1e-3, 0.2), first_order(1e-3, 0.5)},
       {second_order(0.05, 2.0, 0.05), second_order(2e-3, 5.0, 0.1)}}};

  [[nodiscard]] Eigen::VectorXd exact(int cv, int mv) const {
    return pair[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)].step_response(
        kModelLength);
  }
};

/// Plays the plan on a fresh synthetic plant. `disturb(t, y_vib)` may change the measurement.
template <class Disturb>
Recording play(const StepTestPlan& plan, double noise_v, std::uint64_t seed, Disturb disturb) {
  SyntheticPlant plant;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  Recording rec(plan.length());
  for (std::int64_t t = 0; t < plan.length(); ++t) {
    const PlanOutputs u = plan.at(t);
    double y[2];
    for (int cv = 0; cv < 2; ++cv) {
      auto& row = plant.pair[static_cast<std::size_t>(cv)];
      y[cv] = row[0].step(u.v_m_v) + row[1].step(u.v_p_v) + noise_v * noise(rng);
    }
    y[1] = disturb(t, y[1]);
    EXPECT_TRUE(rec.push(y[0], y[1], u.v_m_v, u.v_p_v));
  }
  return rec;
}

Recording play(const StepTestPlan& plan, double noise_v, std::uint64_t seed = 42) {
  return play(plan, noise_v, seed, [](std::int64_t, double y) { return y; });
}

PlanParams synthetic_plan() {
  PlanParams p;
  p.motor_amplitude_v = 2.0;
  p.pzt_amplitude_v = 100.0;
  p.motor_pulse_s = 0.5;
  p.hold_s = 10.0;
  p.rest_s = 2.0;
  p.repeats = 3;
  return p;
}

EstimateOptions options() {
  EstimateOptions o;
  o.model_length = kModelLength;
  return o;
}

/// max_k |a_k - exact_k| / max_k |exact_k|.
double relative_error(const mpc::StepModel& m, const Eigen::VectorXd& exact) {
  return (m.coefficients() - exact).cwiseAbs().maxCoeff() / exact.cwiseAbs().maxCoeff();
}

// Tolerances. The averaged repeats leave a coefficient noise of sigma / (A sqrt(2 repeats)),
// about 0.2 % of max |a| here for the steps; deconvolving the 0.5 s motor pulses multiplies
// it by up to sqrt(n / pulse) = 4.5. 3 % of max |a| (the rig test's bound) is then met with a
// margin of about 3, and the slope (pinned by the settled displacement) to well under 1 %.
constexpr double kCoefficientTolerance = 0.03;
constexpr double kSlopeTolerance = 0.01;

class EstimateTest : public ::testing::Test {
 protected:
  EstimateTest() : plan_(synthetic_plan(), kTs) {}
  StepTestPlan plan_;
  SyntheticPlant truth_;
};

TEST_F(EstimateTest, StepPlanRecoversIntegratingFirstAndSecondOrderPairs) {
  const Identification id = estimate(plan_, play(plan_, kNoiseV), options());
  const IdentificationReport& r = id.report;
  std::ostringstream table;
  for (int cv = 0; cv < 2; ++cv) {
    for (int mv = 0; mv < 2; ++mv) {
      const auto& m = id.models.pair[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)];
      const double err = relative_error(m, truth_.exact(cv, mv));
      table << " [" << cv << "][" << mv << "] " << 100 * err << " %";
      EXPECT_LT(err, kCoefficientTolerance) << "pair [" << cv << "][" << mv << "]";
      EXPECT_EQ(m.length(), kModelLength);
      EXPECT_EQ(m.integrating(), cv == 0 && mv == 0);
      EXPECT_TRUE(r.pair[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)].significant);
    }
  }
  RecordProperty("coefficient_errors", table.str());
  const Eigen::VectorXd exact = truth_.exact(0, 0);
  const double slope = exact(kModelLength - 1) - exact(kModelLength - 2);
  EXPECT_NEAR(id.models.pair[0][0].slope(), slope, kSlopeTolerance * slope);
  EXPECT_NEAR(r.pair[0][0].slope, id.models.pair[0][0].slope(), 0.0);
  EXPECT_EQ(id.models.pair[1][0].slope(), 0.0);
  // Noise within 10 %: the median of 6 rest segments of 200 samples scatters by about 5 %.
  EXPECT_NEAR(r.noise_v[0], kNoiseV, 0.1 * kNoiseV);
  EXPECT_NEAR(r.noise_v[1], kNoiseV, 0.1 * kNoiseV);
  EXPECT_EQ(r.block[0].repeats_used, 3);
  EXPECT_EQ(r.block[1].repeats_used, 3);
  EXPECT_EQ(r.samples, plan_.length());
  EXPECT_DOUBLE_EQ(id.models.ts_s, kTs);
  // The residual is the noise and nothing else (the noise estimate itself scatters by ~5 %).
  for (const auto& row : r.pair) {
    for (const PairReport& p : row) {
      EXPECT_GT(p.residual_to_noise, 0.85);
      EXPECT_LT(p.residual_to_noise, 1.15);
    }
  }
}

TEST_F(EstimateTest, SettlingTimesAndHorizonsFollowTheDynamics) {
  const Identification id = estimate(plan_, play(plan_, kNoiseV), options());
  // First order, tau = 0.5 s: 95 % at tau ln 20 = 1.50 s (150 samples) + the one-sample delay.
  const PairReport& first = id.report.pair[0][1];
  EXPECT_NEAR(first.settling_samples, 151, 8);
  EXPECT_EQ(first.suggested_horizon, first.settling_samples);
  EXPECT_NEAR(first.settling_time_s, first.settling_samples * kTs, 1e-12);
  EXPECT_TRUE(first.settled);
  // Second order 2 Hz, zeta = 0.05: the envelope reaches 5 % after ln(20) / (zeta w) = 4.8 s;
  // the last excursion out of the band comes within one period (0.5 s) before that.
  const PairReport& ringing = id.report.pair[1][0];
  EXPECT_GT(ringing.settling_time_s, 4.0);
  EXPECT_LT(ringing.settling_time_s, 5.0);
  // Integrating with a 0.2 s lag: the ramp's offset settles in about 3 tau = 0.6 s.
  const PairReport& ramp = id.report.pair[0][0];
  EXPECT_GT(ramp.settling_time_s, 0.4);
  EXPECT_LT(ramp.settling_time_s, 0.9);
}

TEST_F(EstimateTest, PrbsPlanRecoversTheSameModels) {
  PlanParams p = synthetic_plan();
  p.prbs = true;
  const StepTestPlan plan(p, kTs);
  const Identification id = estimate(plan, play(plan, kNoiseV), options());
  for (int cv = 0; cv < 2; ++cv) {
    for (int mv = 0; mv < 2; ++mv) {
      const auto& m = id.models.pair[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)];
      EXPECT_LT(relative_error(m, truth_.exact(cv, mv)), kCoefficientTolerance)
          << "pair [" << cv << "][" << mv << "]";
      EXPECT_EQ(m.integrating(), cv == 0 && mv == 0);
    }
  }
  EXPECT_EQ(id.report.block[0].repeats_total, 1);
}

TEST_F(EstimateTest, NoiseFreeDataGivesTheExactModelsUpToTheFirTruncation) {
  const Identification id = estimate(plan_, play(plan_, 0.0), options());
  for (int cv = 0; cv < 2; ++cv) {
    for (int mv = 0; mv < 2; ++mv) {
      // The 2 Hz, zeta 0.05 pair rings past the FIR length's 3 x settling by e^-9 of its peak.
      EXPECT_LT(
          relative_error(id.models.pair[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)],
                         truth_.exact(cv, mv)),
          2e-3)
          << "pair [" << cv << "][" << mv << "]";
    }
  }
}

TEST_F(EstimateTest, UnsettledRepeatsAreLeftOut) {
  // Ring the vibration channel through the rest segment of the second motor repeat (someone
  // touched the beam): that repeat's baseline is not at rest and must not be averaged.
  const PlanSegment* rest = nullptr;
  for (const PlanSegment& s : plan_.segments()) {
    if (s.mv == Mv::kMotor && s.kind == SegmentKind::kRest && s.repeat == 1) rest = &s;
  }
  ASSERT_NE(rest, nullptr);
  const auto disturb = [&](std::int64_t t, double y) {
    if (t < rest->begin || t >= rest->end) return y;
    return y + 0.05 * std::sin(2.0 * std::numbers::pi * 3.0 * kTs * static_cast<double>(t));
  };
  const Identification id = estimate(plan_, play(plan_, kNoiseV, 42, disturb), options());
  EXPECT_EQ(id.report.block[0].repeats_total, 3);
  EXPECT_EQ(id.report.block[0].repeats_used, 2);
  EXPECT_EQ(id.report.block[1].repeats_used, 3);
  EXPECT_LT(relative_error(id.models.pair[1][0], truth_.exact(1, 0)), kCoefficientTolerance);
}

TEST_F(EstimateTest, IntegratingRuleOverridesTheTest) {
  EstimateOptions o = options();
  o.integrating[0][0] = IntegratingRule::kNo;
  o.integrating[1][1] = IntegratingRule::kYes;
  const Identification id = estimate(plan_, play(plan_, kNoiseV), o);
  EXPECT_FALSE(id.models.pair[0][0].integrating());
  EXPECT_EQ(id.models.pair[0][0].slope(), 0.0);
  EXPECT_TRUE(id.models.pair[1][1].integrating());
  // Forced onto a self-regulating pair the fitted slope is only noise.
  EXPECT_LT(std::abs(id.models.pair[1][1].slope()),
            5.0 * id.report.pair[1][1].tested_slope_standard_error + 1e-15);
}

std::string error_of(const StepTestPlan& plan, const Recording& rec, const EstimateOptions& o) {
  try {
    (void)estimate(plan, rec, o);
  } catch (const EstimationError& e) {
    return e.what();
  }
  return "";
}

TEST_F(EstimateTest, RefusesWhatCannotGiveAModel) {
  const Recording full = play(plan_, kNoiseV);
  // Aborted test: fewer samples than the plan.
  Recording part(plan_.length());
  for (std::int64_t t = 0; t < plan_.length() / 2; ++t) {
    (void)part.push(full.theta_v()[static_cast<std::size_t>(t)],
                    full.vibration_v()[static_cast<std::size_t>(t)],
                    full.motor_v()[static_cast<std::size_t>(t)],
                    full.pzt_v()[static_cast<std::size_t>(t)]);
  }
  EXPECT_NE(error_of(plan_, part, options()).find("aborted"), std::string::npos);

  // A non-finite reading names the column and the sample.
  Recording nan_rec(plan_.length());
  for (std::int64_t t = 0; t < plan_.length(); ++t) {
    const auto i = static_cast<std::size_t>(t);
    (void)nan_rec.push(full.theta_v()[i], t == 777 ? std::nan("") : full.vibration_v()[i],
                       full.motor_v()[i], full.pzt_v()[i]);
  }
  const std::string nan_message = error_of(plan_, nan_rec, options());
  EXPECT_NE(nan_message.find("vibration"), std::string::npos) << nan_message;
  EXPECT_NE(nan_message.find("777"), std::string::npos) << nan_message;

  // A model longer than the observation.
  EstimateOptions longer = options();
  longer.model_length = 1200;
  EXPECT_NE(error_of(plan_, full, longer).find("hold"), std::string::npos);

  // The other MV moving during a block.
  Recording crossed(plan_.length());
  for (std::int64_t t = 0; t < plan_.length(); ++t) {
    const auto i = static_cast<std::size_t>(t);
    (void)crossed.push(full.theta_v()[i], full.vibration_v()[i], full.motor_v()[i],
                       t == 300 ? 5.0 : full.pzt_v()[i]);
  }
  const std::string crossed_message = error_of(plan_, crossed, options());
  EXPECT_NE(crossed_message.find("pzt moved"), std::string::npos) << crossed_message;

  // Every motor repeat still ringing at its end (the rests, and so the noise estimate, are
  // clean): no model rather than a wrong one.
  std::vector<std::int64_t> repeat_ends;
  for (const PlanSegment& s : plan_.segments()) {
    if (s.mv != Mv::kMotor) continue;
    if (s.kind == SegmentKind::kRest && s.begin > 0) repeat_ends.push_back(s.begin);
  }
  repeat_ends.push_back(plan_.segments()[5 * 3 - 1].end);
  ASSERT_EQ(repeat_ends.size(), 3u);
  const auto ring = [&](std::int64_t t, double y) {
    for (const std::int64_t end : repeat_ends) {
      if (t >= end - plan_.rest_samples() && t < end) {
        return y + 0.05 * std::sin(2.0 * std::numbers::pi * 3.0 * kTs * static_cast<double>(t));
      }
    }
    return y;
  };
  const std::string ring_message = error_of(plan_, play(plan_, kNoiseV, 42, ring), options());
  EXPECT_NE(ring_message.find("none of the 3"), std::string::npos) << ring_message;
}

}  // namespace
}  // namespace flexctl::identification
