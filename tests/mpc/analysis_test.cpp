// Closed-loop analysis against simulations of the real schemes (`make_scheme`) on the exact ZOH
// beam of the paper simulation: the linear closed loop reproduces the FIR controllers'
// trajectories, its spectrum splits into plant and nominal poles for exact models, unstable
// tunings near the defaults are flagged and really diverge at the predicted rate, and the
// dominant vibration pole matches the log decrement of the simulated tip.

#include "flexctl/mpc/analysis.hpp"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <complex>
#include <map>
#include <memory>
#include <numbers>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "flexctl/hal/beam_model.hpp"
#include "flexctl/mpc/scheme.hpp"

namespace flexctl::mpc {
namespace {

constexpr double kTs = 0.01;
constexpr int kNm = 3000;
constexpr SchemeKind kAllSchemes[] = {SchemeKind::kNC, SchemeKind::kMC, SchemeKind::kPC,
                                      SchemeKind::kMP, SchemeKind::kMIMO};

DiscretePlant discrete(const hal::BeamModel& m) {
  const hal::ZohPlant z = hal::discretise_zoh(m.A(), m.B(), kTs);
  return DiscretePlant{z.Ad, z.Bd, m.C(), m.tip_row()};
}

/// The plant the models do not describe: a 20 % heavier hub and twice the modal damping.
hal::BeamModel mismatched_beam() {
  hal::PlantParams pp;
  pp.hub.inertia_kg_m2 *= 1.2;
  pp.modal_damping = 0.02;
  return hal::BeamModel(pp);
}

PlantStepModels exact_models(const hal::BeamModel& m) {
  PlantStepModels s;
  s.ts_s = kTs;
  for (const hal::PlantInput in : {hal::kMotorInput, hal::kPztInput}) {
    const Eigen::MatrixXd y = hal::step_responses(m, in, kTs, kNm);
    for (const hal::PlantOutput out : {hal::kThetaOutput, hal::kVibrationOutput}) {
      s.pair[static_cast<std::size_t>(out)][static_cast<std::size_t>(in)] =
          StepModel(y.col(out), in == hal::kMotorInput && out == hal::kThetaOutput);
    }
  }
  return s;
}

ControllerParams params_for(SchemeKind kind) {
  ControllerParams p;
  p.scheme = kind;
  return p;
}

/// Trajectory of a closed-loop run from rest toward the 45 deg setpoint.
struct Trajectory {
  std::vector<Eigen::Vector2d> y, u;
  std::vector<double> tip;  // elastic tip deflection [m]
};

/// The real scheme (`make_scheme`, FIR profiles) on the linear plant, stepped at Ts.
Trajectory simulate_scheme(const ControllerParams& params, const PlantStepModels& models,
                           const DiscretePlant& plant, double theta_sp_v, int samples,
                           const Eigen::RowVectorXd& tip_row) {
  const std::unique_ptr<Scheme> scheme = make_scheme(params, models, kTs, theta_sp_v);
  scheme->reset({0.0, 0.0}, {0.0, 0.0});
  Eigen::VectorXd x = Eigen::VectorXd::Zero(plant.A.rows());
  Trajectory run;
  for (int t = 0; t < samples; ++t) {
    const Eigen::Vector2d y = plant.C * x;
    Vec2 u{};
    (void)scheme->update({y(0), y(1)}, u);
    scheme->commit(u);
    run.y.push_back(y);
    run.u.emplace_back(u[0], u[1]);
    run.tip.push_back(tip_row.dot(x));
    x = plant.A * x + plant.B * Eigen::Vector2d(u[0], u[1]);
  }
  return run;
}

/// The linear closed loop X+ = A X + B y_sp from X = 0.
Trajectory simulate_loop(const ClosedLoop& L, double theta_sp_v, int samples) {
  const Eigen::Vector2d ysp(theta_sp_v, 0.0);
  Eigen::VectorXd X = Eigen::VectorXd::Zero(L.A.rows());
  Trajectory run;
  for (int t = 0; t < samples; ++t) {
    run.y.emplace_back(L.Cy * X);
    run.u.emplace_back(L.Cu * X + L.Du * ysp);
    X = L.A * X + L.B * ysp;
  }
  return run;
}

double max_abs(const std::vector<Eigen::Vector2d>& v, std::size_t from, std::size_t to) {
  double m = 0.0;
  for (std::size_t t = from; t < to; ++t) m = std::max(m, v[t].cwiseAbs().maxCoeff());
  return m;
}

class AnalysisTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    beam_ = new hal::BeamModel(hal::PlantParams{});
    plant_ = new DiscretePlant(discrete(*beam_));
    models_ = new PlantStepModels(exact_models(*beam_));
    analyses_ = new std::map<SchemeKind, AnalysisResult>;
  }
  static void TearDownTestSuite() {
    delete beam_;
    delete plant_;
    delete models_;
    delete analyses_;
  }
  /// Analysis of a scheme's default tuning, computed once (its realisations are reused).
  static const AnalysisResult& defaults(SchemeKind kind) {
    auto it = analyses_->find(kind);
    if (it == analyses_->end()) {
      it = analyses_->emplace(kind, analyze(params_for(kind), *models_, kTs, *plant_)).first;
    }
    return it->second;
  }
  static double theta_sp_v() {
    return hal::PlantParams{}.potentiometer.gain_v_per_rad * 45.0 * std::numbers::pi / 180.0;
  }
  static hal::BeamModel* beam_;
  static DiscretePlant* plant_;
  static PlantStepModels* models_;
  static std::map<SchemeKind, AnalysisResult>* analyses_;
};
hal::BeamModel* AnalysisTest::beam_ = nullptr;
DiscretePlant* AnalysisTest::plant_ = nullptr;
PlantStepModels* AnalysisTest::models_ = nullptr;
std::map<SchemeKind, AnalysisResult>* AnalysisTest::analyses_ = nullptr;

/// Step models of every controller's pairs from its own realisation, so that the FIR scheme and
/// the state-space loop are the same controller.
PlantStepModels models_from(const std::vector<Realization>& rs, SchemeKind kind,
                            const PlantStepModels& base) {
  PlantStepModels m = base;
  const std::vector<SchemeController> ctrls = scheme_controllers(kind);
  for (std::size_t c = 0; c < ctrls.size(); ++c) {
    for (std::size_t i = 0; i < ctrls[c].cvs.size(); ++i) {
      for (std::size_t j = 0; j < ctrls[c].mvs.size(); ++j) {
        const int cv = ctrls[c].cvs[i];
        const int mv = ctrls[c].mvs[j];
        m.pair[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)] =
            to_step_model(rs[c], static_cast<int>(i), static_cast<int>(j), kNm, cv == 0 && mv == 0);
      }
    }
  }
  return m;
}

// The brief's acceptance level for the equivalence; observed ~3e-13 relative (rounding of
// 3000-sample FIR sums against state recursions).
constexpr double kEquivalenceTolerance = 1e-9;
// 6 s: the whole rotation transient, and t + P stays below Nm so the FIR tail rule is unused.
constexpr int kEquivalenceSamples = 600;

/// The FIR scheme's and the linear loop's outputs and inputs agree at every sample to
/// kEquivalenceTolerance of their peaks, and a real transient ran (the arm turned).
void expect_equal_runs(const Trajectory& fir, const Trajectory& lin, double theta_sp_v,
                       std::string_view what) {
  const double ys = max_abs(fir.y, 0, fir.y.size());
  const double us = max_abs(fir.u, 0, fir.u.size());
  for (std::size_t t = 0; t < fir.y.size(); ++t) {
    ASSERT_LT((fir.y[t] - lin.y[t]).cwiseAbs().maxCoeff(), kEquivalenceTolerance * ys)
        << what << " y at sample " << t;
    ASSERT_LT((fir.u[t] - lin.u[t]).cwiseAbs().maxCoeff(), kEquivalenceTolerance * us)
        << what << " u at sample " << t;
  }
  EXPECT_GT(fir.y.back()(0), 0.5 * theta_sp_v) << what;
}

TEST_F(AnalysisTest, ClosedLoopEqualsTheFirSchemeForEveryScheme) {
  for (const SchemeKind kind : kAllSchemes) {
    const std::vector<Realization>& rs = defaults(kind).realizations;
    const PlantStepModels rm = models_from(rs, kind, *models_);
    const ControllerParams p = params_for(kind);
    const AnalysisResult a = analyze(p, rm, kTs, *plant_, rs);
    const Trajectory fir =
        simulate_scheme(p, rm, *plant_, theta_sp_v(), kEquivalenceSamples, beam_->tip_row());
    const Trajectory lin = simulate_loop(a.loop, theta_sp_v(), kEquivalenceSamples);
    expect_equal_runs(fir, lin, theta_sp_v(), to_string(kind));
  }
}

TEST_F(AnalysisTest, ClosedLoopEqualsTheFirSchemeOnAMismatchedPlant) {
  // The derivation holds for any plant: a heavier hub and twice the damping.
  const hal::BeamModel other = mismatched_beam();
  const DiscretePlant plant = discrete(other);
  const SchemeKind kind = SchemeKind::kMP;
  const std::vector<Realization>& rs = defaults(kind).realizations;
  const PlantStepModels rm = models_from(rs, kind, *models_);
  const AnalysisResult a = analyze(params_for(kind), rm, kTs, plant, rs);
  EXPECT_FALSE(a.exact_models);
  const Trajectory fir = simulate_scheme(params_for(kind), rm, plant, theta_sp_v(),
                                         kEquivalenceSamples, other.tip_row());
  const Trajectory lin = simulate_loop(a.loop, theta_sp_v(), kEquivalenceSamples);
  expect_equal_runs(fir, lin, theta_sp_v(), "MP on the mismatched plant");
}

/// Same count, and each pole of `got` within tol of a distinct pole of `want` (greedy nearest).
void expect_same_spectrum(const std::vector<std::complex<double>>& got,
                          const std::vector<std::complex<double>>& want, double tol,
                          std::string_view what) {
  ASSERT_EQ(want.size(), got.size()) << what;
  std::vector<bool> used(want.size(), false);
  for (const std::complex<double>& p : got) {
    double best = 1e300;
    std::size_t at = 0;
    for (std::size_t j = 0; j < want.size(); ++j) {
      if (!used[j] && std::abs(p - want[j]) < best) {
        best = std::abs(p - want[j]);
        at = j;
      }
    }
    used[at] = true;
    EXPECT_LT(best, tol) << what << " pole " << p;
  }
}

ControllerParams observer_params(SchemeKind kind) {
  ControllerParams p = params_for(kind);
  p.correction = Correction::kObserver;
  return p;
}

TEST_F(AnalysisTest, ClosedLoopWithTheObserverEqualsTheFirSchemeOnExactAndMismatchedPlants) {
  // On the exact plant the observer's input r = y - p0 stays 0 and the loop is the bias loop; on
  // a heavier, better damped plant r carries the mismatch, and the filter, its gain and its
  // corrections over the horizon are all in the loop.
  const hal::BeamModel other = mismatched_beam();
  const DiscretePlant mismatched = discrete(other);
  for (const SchemeKind kind : kAllSchemes) {
    const std::vector<Realization>& rs = defaults(kind).realizations;
    const PlantStepModels rm = models_from(rs, kind, *models_);
    const ControllerParams p = observer_params(kind);
    for (const DiscretePlant* plant : {static_cast<const DiscretePlant*>(plant_), &mismatched}) {
      const AnalysisResult a = analyze(p, rm, kTs, *plant, rs);
      // Every motor-driving controller has an observer: one per scheme.
      EXPECT_EQ(a.observers, 1) << to_string(kind);
      const Trajectory fir = simulate_scheme(p, rm, *plant, theta_sp_v(), kEquivalenceSamples,
                                             plant == plant_ ? beam_->tip_row() : other.tip_row());
      const Trajectory lin = simulate_loop(a.loop, theta_sp_v(), kEquivalenceSamples);
      expect_equal_runs(fir, lin, theta_sp_v(), to_string(kind));
      const double us = max_abs(fir.u, 0, fir.u.size());
      if (plant == &mismatched) {
        // The observer changes the moves there (otherwise this would test the bias loop again).
        const Trajectory bias = simulate_scheme(params_for(kind), rm, *plant, theta_sp_v(),
                                                kEquivalenceSamples, other.tip_row());
        double diff = 0.0;
        for (std::size_t t = 0; t < fir.u.size(); ++t) {
          diff = std::max(diff, (fir.u[t] - bias.u[t]).cwiseAbs().maxCoeff());
        }
        EXPECT_GT(diff, 1e-6 * us) << to_string(kind);
        // The rigid-body offset (model and observer integrators together) is left out.
        EXPECT_NEAR(std::abs(a.poles.front() - 1.0), 0.0, kStabilityMargin) << to_string(kind);
        EXPECT_TRUE(a.stable) << to_string(kind) << " radius " << a.spectral_radius;
      }
    }
  }
}

// Eigenvalues of the full loop against eig(Ap) united with the nominal spectrum. The beam modes
// no controller moves (27 and 46 Hz) appear once in the plant and once in every model (three
// times under PC and MP): such clusters of nearly equal eigenvalues move like the square root
// of the realisation error (1e-9 -> 3e-5; observed 1.6e-5), isolated poles agree to 1e-8.
constexpr double kSpectrumTolerance = 1e-4;

TEST_F(AnalysisTest, ExactModelsSplitTheSpectrumIntoPlantPolesAndNominalPoles) {
  const Eigen::VectorXcd plant_poles =
      Eigen::EigenSolver<Eigen::MatrixXd>(plant_->A, false).eigenvalues();
  for (const SchemeKind kind : kAllSchemes) {
    const AnalysisResult& a = defaults(kind);
    ASSERT_TRUE(a.exact_models) << to_string(kind) << " residual " << a.embedding_residual;
    std::vector<std::complex<double>> want(a.nominal_poles);
    for (Eigen::Index i = 0; i < plant_poles.size(); ++i) want.push_back(plant_poles(i));
    expect_same_spectrum(a.poles, want, kSpectrumTolerance, to_string(kind));
    // The rigid angle: the full loop keeps an eigenvalue at 1 (the model's absolute angle),
    // which does not count against stability.
    EXPECT_NEAR(std::abs(a.poles.front() - 1.0), 0.0, kStabilityMargin) << to_string(kind);
  }
}

// The estimator has the beam modes no controller moves, which the nominal loop has too: those
// double poles split like the square root of the embedding residual (~1e-8): observed 1.3e-4.
constexpr double kDoublePoleTolerance = 1e-3;

TEST_F(AnalysisTest, ObserverAddsOnlyItsEstimatorPolesToTheNominalSpectrumOfExactModels) {
  for (const SchemeKind kind : kAllSchemes) {
    const AnalysisResult& bias = defaults(kind);
    const AnalysisResult obs =
        analyze(observer_params(kind), *models_, kTs, *plant_, bias.realizations);
    ASSERT_TRUE(obs.exact_models) << to_string(kind);
    // An independent construction of the estimator: the same observer as make_scheme builds.
    const std::vector<SchemeController> ctrls = scheme_controllers(kind);
    const std::vector<DmcModel> dms = build_scheme_models(observer_params(kind), *models_, kTs);
    std::vector<std::complex<double>> want(bias.nominal_poles);
    for (std::size_t c = 0; c < ctrls.size(); ++c) {
      const ControllerObserver co =
          make_controller_observer(observer_params(kind), ctrls[c], dms[c], kTs, {});
      if (!co.observer) continue;
      const DisturbanceObserver& o = *co.observer;
      const Eigen::MatrixXd est =
          o.augmented_a() - o.augmented_a() * o.gain() * o.augmented_c();  // A - L C, L = A M
      const Eigen::VectorXcd ev = Eigen::EigenSolver<Eigen::MatrixXd>(est, false).eigenvalues();
      for (Eigen::Index i = 0; i < ev.size(); ++i) want.push_back(ev(i));
      EXPECT_NEAR(o.estimator_spectral_radius(), obs.estimator_spectral_radius, 1e-12);
    }
    expect_same_spectrum(obs.nominal_poles, want, kDoublePoleTolerance, to_string(kind));
    EXPECT_NEAR(obs.spectral_radius, std::max(bias.spectral_radius, obs.estimator_spectral_radius),
                kSpectrumTolerance)
        << to_string(kind);
  }
}

TEST_F(AnalysisTest, PaperSimulationDefaultsAreStable) {
  // Spectral radii of the nominal loops (paper-simulation defaults): NC 0.99890, MC 0.99504,
  // PC 0.99929, MP 0.99676, MIMO 0.99600.
  for (const SchemeKind kind : kAllSchemes) {
    const AnalysisResult& a = defaults(kind);
    EXPECT_TRUE(a.stable) << to_string(kind) << " radius " << a.spectral_radius;
    EXPECT_LT(a.spectral_radius, 0.9995) << to_string(kind);
    EXPECT_GT(a.spectral_radius, 0.99) << to_string(kind);  // slow PDT (tau 2.5 s) and beam modes
    ASSERT_TRUE(a.vibration.has_value()) << to_string(kind);
    ASSERT_TRUE(a.dominant_vibration.has_value()) << to_string(kind);
    EXPECT_LE(a.vibration->damping_pct, a.dominant_vibration->damping_pct);
  }
  // PC adds no damping to the first beam mode: the PZT loop sees the motor's action as a step
  // output disturbance, and the 1.67 Hz pole ends up less damped (0.68 %) than under NC (1.04 %).
  EXPECT_LT(defaults(SchemeKind::kPC).dominant_vibration->damping_pct,
            defaults(SchemeKind::kNC).dominant_vibration->damping_pct);
}

/// A tuning near the defaults and the radius the analysis finds for it.
struct UnstableCase {
  const char* name;
  ControllerParams params;
  double radius;  // spectral radius found by analyze (documented in the report)
  int samples;    // simulated samples
};

std::vector<UnstableCase> unstable_cases() {
  std::vector<UnstableCase> v;
  ControllerParams p = params_for(SchemeKind::kMP);
  p.move_horizon.motor = 1;
  v.push_back({"MP motor move horizon 1", p, 1.005537, 3000});
  p = params_for(SchemeKind::kMP);
  p.move_suppression.motor = 1.0;
  v.push_back({"MP rho_m 1", p, 1.002086, 3000});
  p = params_for(SchemeKind::kMP);
  p.move_suppression.pzt = 0.001;
  v.push_back({"MP rho_p 0.001", p, 1.004078, 3000});
  p = params_for(SchemeKind::kMP);
  p.prediction_horizon.vibration = 4;
  v.push_back({"MP vibration horizon 4", p, 1.386042, 200});
  p = params_for(SchemeKind::kPC);
  p.pdt.theta_tau_s = 0.0;
  v.push_back({"PC without PDT (tau 0)", p, 1.010502, 3000});
  return v;
}

// Growth of the simulated envelope between the two halves of the run against radius^samples:
// the unstable mode dominates after the first half; 10 % of the logarithm covers the remaining
// transient and the envelope's sampling of an oscillation (observed within 3 %).
constexpr double kGrowthLogTolerance = 0.10;

TEST_F(AnalysisTest, UnstableTuningsNearTheDefaultsAreFlaggedAndDivergeInSimulation) {
  for (const UnstableCase& c : unstable_cases()) {
    const std::vector<Realization>& rs = defaults(c.params.scheme).realizations;
    const AnalysisResult a = analyze(c.params, *models_, kTs, *plant_, rs);
    EXPECT_TRUE(a.exact_models) << c.name;
    EXPECT_FALSE(a.stable) << c.name;
    EXPECT_NEAR(a.spectral_radius, c.radius, 1e-5) << c.name;

    const Trajectory run =
        simulate_scheme(c.params, *models_, *plant_, theta_sp_v(), c.samples, beam_->tip_row());
    const auto n = static_cast<std::size_t>(c.samples);
    const std::size_t w = n / 10;
    // The vibration signal: zero at rest, so its envelope is the growing mode alone.
    std::vector<Eigen::Vector2d> vib;
    for (const Eigen::Vector2d& y : run.y) vib.emplace_back(0.0, y(1));
    const double first = max_abs(vib, n / 2 - w, n / 2);
    const double last = max_abs(vib, n - w, n);
    const double growth = std::log(last / first);
    const double predicted = static_cast<double>(n / 2) * std::log(a.spectral_radius);
    EXPECT_GT(last / first, 10.0) << c.name;
    EXPECT_NEAR(growth, predicted, kGrowthLogTolerance * predicted) << c.name;
  }
  // The default tuning of the same scheme settles over the same window.
  const Trajectory ok = simulate_scheme(params_for(SchemeKind::kMP), *models_, *plant_,
                                        theta_sp_v(), 3000, beam_->tip_row());
  std::vector<Eigen::Vector2d> vib;
  for (const Eigen::Vector2d& y : ok.y) vib.emplace_back(0.0, y(1));
  EXPECT_LT(max_abs(vib, 2700, 3000), 0.1 * max_abs(vib, 1200, 1500));
  EXPECT_NEAR(ok.y.back()(0), theta_sp_v(), 1e-3 * theta_sp_v());
}

/// Frequency [Hz] and damping ratio of the tip oscillation from `from` on: successive
/// peak-to-trough amplitudes (insensitive to the slow rotation trend), ln amplitude regressed on
/// the half-cycle count.
struct LogDecrement {
  double damped_freq_hz = 0.0;
  double zeta = 0.0;
};
LogDecrement log_decrement(const std::vector<double>& s, std::size_t from) {
  std::vector<std::size_t> ext;
  for (std::size_t k = from + 1; k + 1 < s.size(); ++k) {
    if ((s[k] - s[k - 1]) * (s[k + 1] - s[k]) < 0.0) ext.push_back(k);
  }
  std::vector<double> amp;
  for (std::size_t i = 1; i < ext.size(); ++i) amp.push_back(std::abs(s[ext[i]] - s[ext[i - 1]]));
  double sx = 0.0, sy = 0.0, sxx = 0.0, sxy = 0.0;
  const auto n = static_cast<double>(amp.size());
  for (std::size_t i = 0; i < amp.size(); ++i) {
    const auto x = static_cast<double>(i);
    const double y = std::log(amp[i]);
    sx += x;
    sy += y;
    sxx += x * x;
    sxy += x * y;
  }
  const double slope = (n * sxy - sx * sy) / (n * sxx - sx * sx);  // ln ratio per half cycle
  const double delta = -2.0 * slope;                               // per full cycle
  LogDecrement out;
  out.zeta = delta / std::sqrt(4.0 * std::numbers::pi * std::numbers::pi + delta * delta);
  const double half_periods = static_cast<double>(ext.size() - 1);
  out.damped_freq_hz = half_periods / (2.0 * static_cast<double>(ext.back() - ext.front()) * kTs);
  return out;
}

// From 10 s to 30 s the response is one slowly decaying pole pair plus modes that have decayed
// by >100x more; extrema are sampled at 100 Hz (a few % of a period of <= 1.7 Hz). Observed
// agreement: 2e-4 relative on zeta, 3e-4 on the frequency.
constexpr double kZetaRelTolerance = 0.01;
constexpr double kFreqRelTolerance = 0.003;

TEST_F(AnalysisTest, DominantVibrationPoleMatchesTheLogDecrementOfTheSimulatedTip) {
  for (const SchemeKind kind : {SchemeKind::kNC, SchemeKind::kPC, SchemeKind::kMP}) {
    const AnalysisResult& a = defaults(kind);
    ASSERT_TRUE(a.dominant_vibration.has_value());
    const VibrationMode& v = *a.dominant_vibration;
    const Trajectory run =
        simulate_scheme(params_for(kind), *models_, *plant_, theta_sp_v(), kNm, beam_->tip_row());
    const LogDecrement m = log_decrement(run.tip, 1000);
    const double zeta = v.damping_pct / 100.0;
    EXPECT_NEAR(m.zeta, zeta, kZetaRelTolerance * zeta) << to_string(kind);
    EXPECT_NEAR(m.damped_freq_hz, v.damped_freq_hz, kFreqRelTolerance * v.damped_freq_hz)
        << to_string(kind);
    EXPECT_NEAR(v.damped_freq_hz, v.natural_freq_hz * std::sqrt(1.0 - zeta * zeta),
                1e-9 * v.natural_freq_hz)
        << to_string(kind);
  }
  // Under PC the dominant pole is also the least damped one: the first beam mode at 1.67 Hz.
  const AnalysisResult& pc = defaults(SchemeKind::kPC);
  EXPECT_EQ(pc.vibration->pole, pc.dominant_vibration->pole);
  EXPECT_NEAR(pc.vibration->natural_freq_hz, 1.668, 0.01);
}

TEST_F(AnalysisTest, MismatchedModelsAreJudgedWithoutTheRigidBodyOffset) {
  const DiscretePlant plant = discrete(mismatched_beam());
  const AnalysisResult a = analyze(params_for(SchemeKind::kNC), *models_, kTs, plant,
                                   defaults(SchemeKind::kNC).realizations);
  EXPECT_FALSE(a.exact_models);
  EXPECT_GT(a.embedding_residual, kEmbeddingTolerance);
  EXPECT_EQ(a.nominal_poles, a.poles);
  // The model's integrator gives an eigenvalue at 1 whatever the plant; it is listed apart,
  // with its cause, and left out of the radius.
  EXPECT_NEAR(std::abs(a.poles.front() - 1.0), 0.0, kStabilityMargin);
  ASSERT_EQ(a.marginal_poles.size(), 1u);
  EXPECT_NE(a.marginal_poles[0].cause.find("integrator of controller 1"), std::string::npos);
  EXPECT_EQ(a.counted_poles.size() + 1, a.poles.size());
  EXPECT_LT(a.spectral_radius, 1.0 - kStabilityMargin);
  EXPECT_TRUE(a.stable);
}

// The radius and the lists agree: every closed-loop pole is counted in the radius or listed as
// marginal (|p| = 1, with a cause), the radius is the largest counted |p|, and the counted
// poles are the spectrum without the marginal ones (checked against the full eigenvalues).
TEST_F(AnalysisTest, SpectralRadiusCoversEveryPoleButTheListedMarginalOnes) {
  for (const SchemeKind kind : kAllSchemes) {
    const AnalysisResult& a = defaults(kind);
    ASSERT_EQ(a.counted_poles.size() + a.marginal_poles.size(), a.poles.size()) << to_string(kind);
    ASSERT_FALSE(a.counted_poles.empty());
    EXPECT_EQ(a.spectral_radius, std::abs(a.counted_poles.front())) << to_string(kind);
    for (const MarginalPole& m : a.marginal_poles) {
      EXPECT_NEAR(std::abs(m.pole), 1.0, kStabilityMargin) << to_string(kind);
      EXPECT_FALSE(m.cause.empty());
    }
    // Removing one eigenvalue 1 per marginal pole from the full spectrum leaves the counted ones.
    std::vector<std::complex<double>> rest = a.poles;
    for (std::size_t k = 0; k < a.marginal_poles.size(); ++k) {
      const auto one = std::min_element(rest.begin(), rest.end(), [](auto x, auto y) {
        return std::abs(x - 1.0) < std::abs(y - 1.0);
      });
      rest.erase(one);
    }
    expect_same_spectrum(a.counted_poles, rest, kDoublePoleTolerance, to_string(kind));
    // With exact models the radius is the nominal loop's here: the plant's own poles that the
    // mismatch follows decay faster (the 10 Hz beam mode at |p| 0.9933).
    ASSERT_TRUE(a.exact_models);
    EXPECT_NEAR(a.spectral_radius, std::abs(a.nominal_poles.front()), kSpectrumTolerance)
        << to_string(kind);
  }
}

/// A 2 x 2 rotation block r [cos w, -sin w; sin w, cos w]: the pole pair r e^(+-j w).
Eigen::Matrix2d pole_pair(double r, double f_hz) {
  const double w = 2.0 * std::numbers::pi * f_hz * kTs;
  Eigen::Matrix2d m;
  m << std::cos(w), -std::sin(w), std::sin(w), std::cos(w);
  return r * m;
}

// The dominant pole is the one the tip carries, not the slowest: a slow pair (|p| 0.9995) that
// the output does not see next to a faster one (|p| 0.99) that it does. Its energy equals that
// of the simulated transient, the only oscillation in the output.
TEST(DominantVibrationTest, IsThePoleTheOutputCarriesNotTheSlowestOne) {
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(5, 5);
  A.block(0, 0, 2, 2) = pole_pair(0.9995, 2.5);  // slowest: excited, not seen
  A.block(2, 2, 2, 2) = pole_pair(0.99, 1.6);    // seen
  A(4, 4) = 0.995;                               // a slow real pole, not vibration
  Eigen::VectorXd b(5);
  b << 1.0, 0.3, 0.7, -0.2, 1.0;
  Eigen::RowVectorXd c(5);
  c << 0.0, 0.0, 1.0, 0.5, 2.0;
  const std::optional<VibrationMode> m = dominant_vibration(A, b, c, kTs);
  ASSERT_TRUE(m.has_value());
  EXPECT_NEAR(std::abs(m->pole), 0.99, 1e-12);
  EXPECT_NEAR(m->damped_freq_hz, 1.6, 1e-9);
  EXPECT_NEAR(m->tip_energy_share, 1.0, 1e-12);  // the unseen pair carries nothing
  // Seen instead: the slow pair is chosen.
  c << 1.0, 0.0, 0.0, 0.0, 2.0;
  EXPECT_NEAR(std::abs(dominant_vibration(A, b, c, kTs)->pole), 0.9995, 1e-12);

  // Both seen, the slow pair weakly: the choice follows the tip energy over the window that a
  // simulation of each pair's own transient gives (its output minus the final value, squared
  // and summed over 15 s), and so does the share, to within the cross term of the conjugate
  // pair that the share leaves out (|sum p^2k| / sum |p|^2k, 0.1 at 1.6 Hz and |p| 0.99).
  c << 0.05, 0.0, 1.0, 0.5, 2.0;
  const int K = static_cast<int>(std::ceil(kTipEnergyWindowS / kTs));
  double simulated[2] = {0.0, 0.0};
  for (int pair = 0; pair < 2; ++pair) {
    const Eigen::Matrix2d Ap = A.block(2 * pair, 2 * pair, 2, 2);
    const Eigen::Vector2d bp = b.segment(2 * pair, 2);
    const Eigen::RowVector2d cp = c.segment(2 * pair, 2);
    const Eigen::Vector2d x_end = (Eigen::Matrix2d::Identity() - Ap).inverse() * bp;
    Eigen::Vector2d x = Eigen::Vector2d::Zero();
    for (int k = 0; k < K; ++k) {
      const double e = cp.dot(x - x_end);
      simulated[pair] += e * e;
      x = Ap * x + bp;
    }
  }
  ASSERT_GT(simulated[1], 2.0 * simulated[0]);  // the case is not a near tie
  const std::optional<VibrationMode> both = dominant_vibration(A, b, c, kTs);
  ASSERT_TRUE(both.has_value());
  EXPECT_NEAR(std::abs(both->pole), 0.99, 1e-12);
  EXPECT_NEAR(both->tip_energy_share, simulated[1] / (simulated[0] + simulated[1]), 0.1);
  // Shapes are checked.
  EXPECT_THROW((void)dominant_vibration(A, b.head(4), c, kTs), std::invalid_argument);
}

// A pair damped beyond 1 / sqrt(2) is not vibration, however much of the output it carries
// (the quasi-static bending of a rotation): 2 Hz at 90 % beside 1.6 Hz at 5 %.
TEST(DominantVibrationTest, HeavilyDampedPairsAreNotVibration) {
  auto pair_of = [](double f_hz, double zeta) {
    const double wn = 2.0 * std::numbers::pi * f_hz;
    const std::complex<double> p =
        std::exp(std::complex<double>(-zeta * wn, wn * std::sqrt(1.0 - zeta * zeta)) * kTs);
    return pole_pair(std::abs(p), std::arg(p) / (2.0 * std::numbers::pi * kTs));
  };
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(4, 4);
  A.block(0, 0, 2, 2) = pair_of(2.0, 0.9);
  A.block(2, 2, 2, 2) = pair_of(1.6, 0.05);
  const Eigen::VectorXd b = Eigen::VectorXd::Ones(4);
  Eigen::RowVectorXd c(4);
  c << 100.0, 0.0, 1.0, 0.0;
  const std::optional<VibrationMode> m = dominant_vibration(A, b, c, kTs);
  ASSERT_TRUE(m.has_value());
  EXPECT_NEAR(m->damping_pct, 5.0, 1e-9);
  EXPECT_NEAR(m->natural_freq_hz, 1.6, 1e-9);
}

// analyze on a plant whose slowest oscillatory pole has no tip residue: a 3 Hz mode at
// |p| 0.9998 that no input moves and no output or the tip sees, beside the beam (with models that
// do not match it, so the full loop is judged). The radius counts it; the dominant vibration is
// the beam's first mode under NC, as the tip shows it (1.6-1.7 Hz).
TEST_F(AnalysisTest, DominantPoleIgnoresASlowerPoleWithoutTipResidue) {
  const hal::BeamModel beam = mismatched_beam();
  const DiscretePlant base = discrete(beam);
  const Eigen::Index n = base.A.rows();
  DiscretePlant p;
  p.A = Eigen::MatrixXd::Zero(n + 2, n + 2);
  p.A.topLeftCorner(n, n) = base.A;
  p.A.bottomRightCorner(2, 2) = pole_pair(0.9998, 3.0);
  p.B = Eigen::MatrixXd::Zero(n + 2, 2);
  p.B.topRows(n) = base.B;
  p.C = Eigen::MatrixXd::Zero(2, n + 2);
  p.C.leftCols(n) = base.C;
  p.tip = Eigen::RowVectorXd::Zero(n + 2);
  p.tip.head(n) = beam.tip_row();
  const AnalysisResult a = analyze(params_for(SchemeKind::kNC), *models_, kTs, p,
                                   defaults(SchemeKind::kNC).realizations);
  ASSERT_FALSE(a.exact_models);
  EXPECT_NEAR(a.spectral_radius, 0.9998, 1e-9);  // counted, and the slowest
  // The slowest oscillatory pole is the extra one: the old choice by |p| would report it.
  std::complex<double> slowest{0.0, 0.0};
  for (const auto& q : a.counted_poles) {
    if (q.imag() > 0.0 && std::abs(q) > std::abs(slowest)) slowest = q;
  }
  EXPECT_NEAR(pole_mode(slowest, kTs).damped_freq_hz, 3.0, 1e-9);
  ASSERT_TRUE(a.dominant_vibration.has_value());
  EXPECT_GT(a.dominant_vibration->damped_freq_hz, 1.55);
  EXPECT_LT(a.dominant_vibration->damped_freq_hz, 1.75);
  EXPECT_GT(a.dominant_vibration->tip_energy_share, 0.5);
}

TEST(PoleModeTest, RecoversFrequencyAndDampingOfAContinuousPole) {
  const double f = 3.0;
  const double zeta = 0.05;
  const double wn = 2.0 * std::numbers::pi * f;
  const std::complex<double> s(-zeta * wn, wn * std::sqrt(1.0 - zeta * zeta));
  const VibrationMode m = pole_mode(std::exp(s * kTs), kTs);
  EXPECT_NEAR(m.natural_freq_hz, f, 1e-12);
  EXPECT_NEAR(m.damped_freq_hz, f * std::sqrt(1.0 - zeta * zeta), 1e-12);
  EXPECT_NEAR(m.damping_pct, 100.0 * zeta, 1e-10);
}

TEST_F(AnalysisTest, RejectsBadInputs) {
  const ControllerParams p = params_for(SchemeKind::kPC);
  const std::vector<Realization>& rs = defaults(SchemeKind::kPC).realizations;
  DiscretePlant bad = *plant_;
  bad.B = bad.B.leftCols(1).eval();
  EXPECT_THROW((void)analyze(p, *models_, kTs, bad, rs), std::invalid_argument);
  EXPECT_THROW((void)analyze(p, *models_, kTs, *plant_, std::vector<Realization>{rs[0]}),
               std::invalid_argument);
  // A two-CV realisation (the MC motor controller's) for PC's one-CV motor controller.
  const Realization& two_cv = defaults(SchemeKind::kMC).realizations[0];
  EXPECT_THROW((void)analyze(p, *models_, kTs, *plant_, std::vector<Realization>{two_cv, rs[1]}),
               std::invalid_argument);
  EXPECT_THROW((void)analyze(p, *models_, 0.02, *plant_, rs), std::invalid_argument);
  EXPECT_EQ(scheme_controllers(SchemeKind::kMP).size(), 2u);
  EXPECT_EQ(scheme_controllers(SchemeKind::kMIMO).front().mvs.size(), 2u);
}

}  // namespace
}  // namespace flexctl::mpc
