// Independent checks of the assumed-modes plant (Hassan et al. 2007, Eqs. 1-24).

#include "flexctl/hal/beam_model.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <array>
#include <cmath>
#include <cstdio>
#include <functional>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>

#include "flexctl/hal/mode_shapes.hpp"
#include "hal/test_helpers.hpp"

namespace flexctl::hal {
namespace {

using testing::bare_beam;
using testing::lab_rig_plant;
using testing::near_relative;
using testing::paper_plant;

// 1 + cos x cosh x = 0, roots to 25 digits (mpmath, 40-digit arithmetic).
constexpr std::array<double, 10> kClampedFreeRoots = {
    1.875104068711961166445308, 4.694091132974174576436392, 7.854757438237612564861009,
    10.99554073487546699066735, 14.13716839104647058091705, 17.27875953208823633354393,
    20.42035225104125099441581, 23.56194490180644350152025, 26.70353755551829880544548,
    29.84513020910281726378873};
// tan u = tanh u (pinned-free), first three non-zero roots (mpmath).
constexpr std::array<double, 3> kPinnedFreeRoots = {3.9266023120479187782, 7.0685827456287320886,
                                                    10.210176122813030545};
// A double root is found to a few ulps of a magnitude-30 number: 1e-12 absolute is the brief.
constexpr double kRootTol = 1e-12;
// Boundary conditions: relative to the size beta^d * 2 of the d-th derivative; the stable form
// reaches ~1e-14 (the textbook cosh - sigma sinh form is off by e^(bL) eps ~ 1e-3 at mode 10).
constexpr double kBcTol = 1e-13;
// Quadrature against closed forms: the brief asks for convergence to ~1e-13.
constexpr double kQuadratureTol = 1e-13;
// Normalisation independence: same physics in different coordinates, round-off only.
constexpr double kNormalisationTol = 1e-10;

struct ScalarRoot {
  double x;
  bool converged;
};

// Brent's method (Numerical Recipes form): an independent solver for the frequency equations.
ScalarRoot brent(const std::function<double(double)>& f, double a, double b) {
  double fa = f(a);
  double fb = f(b);
  if ((fa > 0.0) == (fb > 0.0)) return {0.0, false};
  double c = b;
  double fc = fb;
  double d = b - a;
  double e = d;
  for (int it = 0; it < 200; ++it) {
    if ((fb > 0.0) == (fc > 0.0)) {
      c = a;
      fc = fa;
      d = b - a;
      e = d;
    }
    if (std::abs(fc) < std::abs(fb)) {
      a = b;
      b = c;
      c = a;
      fa = fb;
      fb = fc;
      fc = fa;
    }
    const double tol = 2.0 * 1.1e-16 * std::abs(b);
    const double m = 0.5 * (c - b);
    if (std::abs(m) <= tol || fb == 0.0) return {b, true};
    if (std::abs(e) >= tol && std::abs(fa) > std::abs(fb)) {
      double p = 0.0;
      double q = 0.0;
      const double s = fb / fa;
      if (a == c) {
        p = 2.0 * m * s;
        q = 1.0 - s;
      } else {
        const double qq = fa / fc;
        const double r = fb / fc;
        p = s * (2.0 * m * qq * (qq - r) - (b - a) * (r - 1.0));
        q = (qq - 1.0) * (r - 1.0) * (s - 1.0);
      }
      if (p > 0.0) q = -q;
      p = std::abs(p);
      if (2.0 * p < std::min(3.0 * m * q - std::abs(tol * q), std::abs(e * q))) {
        e = d;
        d = p / q;
      } else {
        d = m;
        e = d;
      }
    } else {
      d = m;
      e = d;
    }
    a = b;
    fa = fb;
    b += std::abs(d) > tol ? d : (m > 0.0 ? tol : -tol);
    fb = f(b);
  }
  return {b, false};
}

// The hub-beam frequency equation sin u cosh u - cos u sinh u + mu u^3 (1 + cos u cosh u) = 0,
// divided by cosh(u) (1 + mu u^3) so that it neither overflows nor depends on mu's size.
double hub_beam_function(double u, double mu) {
  const double t = std::tanh(u);
  const double sech = 1.0 / std::cosh(u);
  const double mu3 = mu * u * u * u;
  return (std::sin(u) - std::cos(u) * t + mu3 * (sech + std::cos(u))) / (1.0 + mu3);
}

// First `count` positive roots u_k by a scan for sign changes, then Brent.
std::vector<double> hub_beam_roots(double mu, int count) {
  std::vector<double> roots;
  const double du = 0.01;
  double a = 0.05;
  double fa = hub_beam_function(a, mu);
  while (static_cast<int>(roots.size()) < count && a < 200.0) {
    const double b = a + du;
    const double fb = hub_beam_function(b, mu);
    if ((fa > 0.0) != (fb > 0.0)) {
      const ScalarRoot r = brent([mu](double u) { return hub_beam_function(u, mu); }, a, b);
      EXPECT_TRUE(r.converged);
      roots.push_back(r.x);
    }
    a = b;
    fa = fb;
  }
  return roots;
}

// omega = (u / L)^2 sqrt(EI / (rho A)) [Hz].
std::vector<double> hub_beam_frequencies_hz(const PlantParams& p, int count) {
  const BeamParams& b = p.beam;
  const double rho_a = b.density_kg_m3 * b.width_m * b.thickness_m;
  const double ei = b.youngs_modulus_pa * b.width_m * std::pow(b.thickness_m, 3) / 12.0;
  const double mu = p.hub.inertia_kg_m2 / (rho_a * std::pow(b.length_m, 3));
  std::vector<double> f;
  for (double u : hub_beam_roots(mu, count)) {
    f.push_back(u * u / (b.length_m * b.length_m) * std::sqrt(ei / rho_a) /
                (2.0 * std::numbers::pi));
  }
  return f;
}

TEST(ClampedFreeRoots, MatchReferenceValues) {
  for (int i = 1; i <= 10; ++i) {
    EXPECT_NEAR(clamped_free_root(i), kClampedFreeRoots[static_cast<std::size_t>(i - 1)], kRootTol)
        << "mode " << i;
  }
  // Far modes still solve (guards the bracket), and approach (2i - 1) pi / 2.
  EXPECT_NEAR(clamped_free_root(40), 39.5 * std::numbers::pi, kRootTol);
  EXPECT_THROW((void)clamped_free_root(0), std::invalid_argument);
}

TEST(ModeShapes, SatisfyBoundaryConditionsForModesOneToTen) {
  const double L = 0.73;  // not 1, so that beta and bL differ
  for (int i = 1; i <= 10; ++i) {
    const ClampedFreeMode m(i, L);
    const double b = m.beta();
    EXPECT_NEAR(m.value(0.0, 0), 0.0, kBcTol * 2.0) << "phi(0), mode " << i;
    EXPECT_NEAR(m.value(0.0, 1), 0.0, kBcTol * 2.0 * b) << "phi'(0), mode " << i;
    EXPECT_NEAR(m.value(L, 2), 0.0, kBcTol * 2.0 * b * b) << "phi''(L), mode " << i;
    EXPECT_NEAR(m.value(L, 3), 0.0, kBcTol * 2.0 * b * b * b) << "phi'''(L), mode " << i;
    EXPECT_NEAR(m.value(L, 0), 2.0, kBcTol * 2.0) << "phi(L) = 2, mode " << i;
    // The shape really is a mode: phi'''' = beta^4 phi, checked by a central difference of
    // phi''' (step chosen for the difference's accuracy, ~1e-7 relative).
    const double r = 0.37 * L;
    const double h = 1e-5 * L;
    const double d4 = (m.value(r + h, 3) - m.value(r - h, 3)) / (2.0 * h);
    EXPECT_NEAR(d4, std::pow(b, 4) * m.value(r, 0), 1e-6 * std::pow(b, 4) * 2.0) << "mode " << i;
  }
}

TEST(GaussLegendre, IsExactToDegreeTwoNMinusOne) {
  for (int n : {1, 2, 5, 24, 60}) {
    const GaussLegendreRule rule = gauss_legendre(n);
    double sum_w = 0.0;
    double top = 0.0;  // int_-1^1 x^(2n-2) = 2 / (2n - 1)
    for (std::size_t k = 0; k < rule.nodes.size(); ++k) {
      sum_w += rule.weights[k];
      top += rule.weights[k] * std::pow(rule.nodes[k], 2 * n - 2);
    }
    EXPECT_NEAR(sum_w, 2.0, 1e-14) << n;
    EXPECT_NEAR(top, 2.0 / (2.0 * n - 1.0), 1e-14) << n;
  }
  EXPECT_THROW((void)gauss_legendre(0), std::invalid_argument);
}

// Unit tip: phi_i = c x (the classical form), c = 1/2, so that phi_i(L) = 1.
constexpr double kUnitTipScale = 0.5;

// Quadrature converged: the model's integrals over [0, L] against the closed forms of the
// classical shapes scaled by c: int phi_i phi_j = c^2 L d_ij, int phi_i'' phi_j'' = c^2 beta^4 L
// d_ij, int r phi_i = c 2 (-1)^(i+1) / beta^2.
TEST(BeamModel, BeamIntegralsMatchClosedFormsForTenModes) {
  const PlantParams p = bare_beam(10);
  const BeamModel model(p);
  const double c = kUnitTipScale;
  const double L = p.beam.length_m;
  const double rho_a = p.beam.density_kg_m3 * p.beam.width_m * p.beam.thickness_m;
  const double ei =
      p.beam.youngs_modulus_pa * p.beam.width_m * std::pow(p.beam.thickness_m, 3) / 12.0;
  Eigen::MatrixXd m_ref = Eigen::MatrixXd::Zero(11, 11);
  Eigen::MatrixXd k_ref = Eigen::MatrixXd::Zero(11, 11);
  m_ref(0, 0) = p.hub.inertia_kg_m2 + rho_a * L * L * L / 3.0;
  for (int i = 1; i <= 10; ++i) {
    const double beta = clamped_free_root(i) / L;
    const double sign = (i % 2 == 1) ? 1.0 : -1.0;
    m_ref(i, i) = c * c * rho_a * L;
    m_ref(0, i) = m_ref(i, 0) = c * rho_a * sign * 2.0 / (beta * beta);
    k_ref(i, i) = c * c * ei * std::pow(beta, 4) * L;
  }
  EXPECT_TRUE(near_relative(model.mass(), m_ref, kQuadratureTol));
  // Relative to each diagonal: the stiffness diagonal spans five decades.
  for (Eigen::Index i = 1; i <= 10; ++i) {
    for (Eigen::Index j = 1; j <= 10; ++j) {
      const double scale = std::sqrt(k_ref(i, i) * k_ref(j, j));
      EXPECT_NEAR(model.stiffness()(i, j), k_ref(i, j), kQuadratureTol * scale) << i << "," << j;
    }
  }
}

// Patch integrals against an independent, much finer quadrature (60 points on each of 4 panels).
TEST(BeamModel, PztPatchIntegralsAreConverged) {
  PlantParams p = paper_plant();
  p.modes = 10;
  const BeamModel model(p);
  const double tb = p.beam.thickness_m;
  const double c = p.pzt.youngs_modulus_pa * p.pzt.width_m * p.pzt.thickness_m * tb * tb / 4.0;
  const GaussLegendreRule rule = gauss_legendre(60);
  std::vector<ClampedFreeMode> modes;
  for (int i = 1; i <= 10; ++i) modes.emplace_back(i, p.beam.length_m, kUnitTipScale);
  Eigen::MatrixXd kp = Eigen::MatrixXd::Zero(10, 10);
  for (const PztSite& s : p.pzt.sites) {
    const int panels = 4;
    const double h = s.length_m / panels;
    for (int pn = 0; pn < panels; ++pn) {
      for (std::size_t k = 0; k < rule.nodes.size(); ++k) {
        const double r = s.start_m + (pn + 0.5) * h + 0.5 * h * rule.nodes[k];
        const double w = 0.5 * h * rule.weights[k] * c * s.films;
        for (int i = 0; i < 10; ++i) {
          for (int j = 0; j < 10; ++j) {
            kp(i, j) += w * modes[static_cast<std::size_t>(i)].value(r, 2) *
                        modes[static_cast<std::size_t>(j)].value(r, 2);
          }
        }
      }
    }
  }
  EXPECT_TRUE(near_relative(model.pzt_stiffness(), kp, kQuadratureTol));
}

// The paper's claim (K_P diagonal by orthogonality) is false: modes are orthogonal over [0, L],
// not over a 25 mm patch.
TEST(BeamModel, PztStiffnessIsNotDiagonalAndTheDiagonalOptionDiffers) {
  PlantParams p = paper_plant();
  const BeamModel full(p);
  p.pzt.stiffness = PztStiffnessModel::kDiagonal;
  const BeamModel diag(p);
  const Eigen::MatrixXd& kp = full.pzt_stiffness();
  // Off-diagonal terms of the same order as the diagonal (here |K_P,12| ~ 3 K_P,11).
  EXPECT_GT(std::abs(kp(0, 1)), 0.5 * kp(0, 0));
  EXPECT_GT(std::abs(kp(2, 3)), 0.5 * kp(2, 2));
  EXPECT_TRUE(near_relative(Eigen::MatrixXd(diag.pzt_stiffness().diagonal()),
                            Eigen::MatrixXd(kp.diagonal()), 1e-15));
  Eigen::MatrixXd off = diag.pzt_stiffness();
  off.diagonal().setZero();
  EXPECT_EQ(off.cwiseAbs().maxCoeff(), 0.0);
  // And it matters: the first coupled frequency moves by more than 0.1 %.
  const double f_full = full.coupled_frequencies_hz()[0];
  const double f_diag = diag.coupled_frequencies_hz()[0];
  EXPECT_GT(std::abs(f_full - f_diag) / f_full, 1e-3) << f_full << " vs " << f_diag;
}

// Exact solution of the bare hub-beam (Table values) against the assumed-modes model.
TEST(HubBeamFrequencyEquation, ModelConvergesMonotonicallyToTheExactFrequencies) {
  const std::vector<double> exact = hub_beam_frequencies_hz(bare_beam(4), 3);
  ASSERT_EQ(exact.size(), 3u);
  // Rayleigh-Ritz: each added mode lowers every frequency (upper bounds, monotone).
  std::vector<double> previous;
  std::printf("hub-beam exact [Hz]: %.12f %.12f %.12f\n", exact[0], exact[1], exact[2]);
  for (int n = 3; n <= 10; ++n) {
    const std::vector<double> f = BeamModel(bare_beam(n)).coupled_frequencies_hz();
    std::printf("N=%2d relative error: %.3e %.3e %.3e\n", n, f[0] / exact[0] - 1.0,
                f[1] / exact[1] - 1.0, f[2] / exact[2] - 1.0);
    for (std::size_t i = 0; i < 3; ++i) {
      // Above the exact value up to the round-off of the eigen-solve (1e-12 relative).
      EXPECT_GT(f[i], exact[i] * (1.0 - 1e-12)) << "N=" << n << " mode " << i + 1;
      if (!previous.empty()) {
        EXPECT_LE(f[i], previous[i] * (1.0 + 1e-12)) << "N=" << n << " mode " << i + 1;
      }
    }
    previous = f;
  }
  // The brief's bound at N = 4 holds (the truncation error is ~1e-8 there).
  const std::vector<double> f4 = BeamModel(bare_beam(4)).coupled_frequencies_hz();
  for (std::size_t i = 0; i < 3; ++i) EXPECT_NEAR(f4[i] / exact[i], 1.0, 1e-6) << i + 1;
  const std::vector<double> f10 = BeamModel(bare_beam(10)).coupled_frequencies_hz();
  for (std::size_t i = 0; i < 3; ++i) EXPECT_NEAR(f10[i] / exact[i], 1.0, 1e-9) << i + 1;
}

TEST(HubBeamFrequencyEquation, LimitsArePinnedFreeAndClampedFree) {
  // The equation on its own: mu = 0 is tan u = tanh u, mu -> inf is 1 + cos u cosh u = 0.
  const std::vector<double> pinned = hub_beam_roots(0.0, 3);
  const std::vector<double> clamped = hub_beam_roots(1e12, 3);
  ASSERT_EQ(pinned.size(), 3u);
  ASSERT_EQ(clamped.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_NEAR(pinned[i], kPinnedFreeRoots[i], kRootTol);
    // mu u^3 ~ 1e12: the limit is reached to ~1e-12 / u^3 in u.
    EXPECT_NEAR(clamped[i], kClampedFreeRoots[i], 1e-11);
  }
  // The model follows both limits (N = 10; a vanishing hub converges more slowly because the
  // clamped-free basis must then build the pinned root's slope from many modes).
  PlantParams tiny = bare_beam(10);
  tiny.hub.inertia_kg_m2 = 1e-9;
  PlantParams huge = bare_beam(10);
  huge.hub.inertia_kg_m2 = 1e9;
  const std::vector<double> f_tiny = BeamModel(tiny).coupled_frequencies_hz();
  const std::vector<double> f_huge = BeamModel(huge).coupled_frequencies_hz();
  const std::vector<double> e_tiny = hub_beam_frequencies_hz(tiny, 3);
  const std::vector<double> e_huge = hub_beam_frequencies_hz(huge, 3);
  const BeamParams& bp = tiny.beam;
  const double scale =
      std::sqrt(bp.youngs_modulus_pa * std::pow(bp.thickness_m, 2) / 12.0 / bp.density_kg_m3) /
      (2.0 * std::numbers::pi * bp.length_m * bp.length_m);
  for (std::size_t i = 0; i < 3; ++i) {
    // Measured at N = 10: 1e-6 .. 6.7e-6 for modes 1..3 (algebraic convergence, ~N^-5).
    EXPECT_NEAR(f_tiny[i] / e_tiny[i], 1.0, 2e-5) << "pinned-free mode " << i + 1;
    EXPECT_NEAR(e_tiny[i] / (kPinnedFreeRoots[i] * kPinnedFreeRoots[i] * scale), 1.0, 1e-6);
    EXPECT_NEAR(f_huge[i] / e_huge[i], 1.0, 1e-9) << "clamped-free mode " << i + 1;
  }
}

// Same physics in both normalisations: frequencies, step responses, static gains.
TEST(BeamModel, ResultsDoNotDependOnTheModeNormalisation) {
  for (const DampingModel dm :
       {DampingModel::kCantilever, DampingModel::kCantileverWithFilms, DampingModel::kCoupled}) {
    for (const VibrationSensor sensor : {VibrationSensor::kPvdf, VibrationSensor::kStrainGauge}) {
      PlantParams p = paper_plant();
      p.damping_model = dm;
      p.vibration_sensor = sensor;
      p.mode_normalisation = ModeNormalisation::kUnitTip;
      const BeamModel a(p);
      p.mode_normalisation = ModeNormalisation::kUnitMass;
      const BeamModel b(p);
      const auto fa = a.coupled_frequencies_hz();
      const auto fb = b.coupled_frequencies_hz();
      const auto ca = a.cantilever_frequencies_hz();
      const auto cb = b.cantilever_frequencies_hz();
      for (std::size_t i = 0; i < fa.size(); ++i) {
        EXPECT_NEAR(fa[i] / fb[i], 1.0, kNormalisationTol);
        EXPECT_NEAR(ca[i] / cb[i], 1.0, kNormalisationTol);
      }
      // The two models really use different coordinates.
      EXPECT_GT(std::abs(a.mass()(1, 1) - b.mass()(1, 1)), 0.1);
      for (const PlantInput in : {kMotorInput, kPztInput}) {
        const Eigen::MatrixXd ya = step_responses(a, in, 0.01, 500);
        const Eigen::MatrixXd yb = step_responses(b, in, 0.01, 500);
        for (int c = 0; c < 2; ++c) {
          EXPECT_TRUE(near_relative(ya.col(c), yb.col(c), kNormalisationTol))
              << "input " << in << " output " << c;
        }
      }
      // Tip response to the PZT (through tip_row), both normalisations.
      const ZohPlant za = discretise_zoh(a.A(), a.B(), 0.01);
      const ZohPlant zb = discretise_zoh(b.A(), b.B(), 0.01);
      Eigen::VectorXd xa = Eigen::VectorXd::Zero(a.n_states());
      Eigen::VectorXd xb = Eigen::VectorXd::Zero(b.n_states());
      Eigen::MatrixXd ta(300, 1);
      Eigen::MatrixXd tb(300, 1);
      for (int k = 0; k < 300; ++k) {
        xa = za.Ad * xa + za.Bd.col(kPztInput);
        xb = zb.Ad * xb + zb.Bd.col(kPztInput);
        ta(k, 0) = a.tip_row().dot(xa);
        tb(k, 0) = b.tip_row().dot(xb);
      }
      EXPECT_TRUE(near_relative(ta, tb, kNormalisationTol));
    }
  }
}

// theta = (k_u / B_m)(t - M_00 / B_m) once the beam transients have died out.
TEST(BeamModel, MotorStepRampsAtKthetaKuOverBmAfterTheLagM00OverBm) {
  for (const DampingModel dm :
       {DampingModel::kCantilever, DampingModel::kCantileverWithFilms, DampingModel::kCoupled}) {
    PlantParams p = paper_plant();
    p.damping_model = dm;
    const BeamModel model(p);
    const double ts = 0.01;
    // 200 s: the slowest mode (zeta omega ~ 0.12 / s) has decayed by e^-23 ~ 1e-10.
    const int n = 20000;
    const Eigen::MatrixXd y = step_responses(model, kMotorInput, ts, n);
    // Least-squares line through the last 50 s.
    const int first = n - 5000;
    double st = 0.0, sy = 0.0, stt = 0.0, sty = 0.0;
    const int m = n - first;
    for (int k = first; k < n; ++k) {
      const double t = (k + 1) * ts;
      st += t;
      sy += y(k, kThetaOutput);
      stt += t * t;
      sty += t * y(k, kThetaOutput);
    }
    const double slope = (m * sty - st * sy) / (m * stt - st * st);
    const double intercept = (sy - slope * st) / m;
    const double expected_slope = p.potentiometer.gain_v_per_rad * p.hub.torque_constant_nm_per_v /
                                  p.hub.viscous_friction_nm_s_per_rad;
    const double expected_lag = model.mass()(0, 0) / p.hub.viscous_friction_nm_s_per_rad;
    // Residual transients ~1e-10 of the ramp; the regression keeps ~1e-9.
    EXPECT_NEAR(slope / expected_slope, 1.0, 1e-8);
    EXPECT_NEAR(-intercept / slope, expected_lag, 1e-6);
    // The vibration sensor sees no steady strain under steady rotation.
    EXPECT_NEAR(y(n - 1, kVibrationOutput), 0.0,
                1e-8 * y.col(kVibrationOutput).cwiseAbs().maxCoeff());
  }
}

// v_p -> V_vib and v_p -> tip settle at C K_qq^-1 f_P; v_p -> V_theta returns to 0.
TEST(BeamModel, StaticPztGainsEqualDirectSolve) {
  for (const PlantParams& p : {paper_plant(), lab_rig_plant()}) {
    const BeamModel model(p);
    const int N = model.n_modes();
    const Eigen::MatrixXd Kqq = model.stiffness().bottomRightCorner(N, N);
    const Eigen::VectorXd q = Kqq.fullPivLu().solve(model.pzt_force());
    const double vib = model.vibration_coefficients().dot(q);
    const double tip = model.tip_mode_values().dot(q);
    const int n = 20000;  // 200 s at 10 ms: see the motor test
    const Eigen::MatrixXd y = step_responses(model, kPztInput, 0.01, n);
    EXPECT_NEAR(y(n - 1, kVibrationOutput) / vib, 1.0, 1e-8);
    const ZohPlant z = discretise_zoh(model.A(), model.B(), 0.01);
    Eigen::VectorXd x = Eigen::VectorXd::Zero(model.n_states());
    for (int k = 0; k < n; ++k) x = z.Ad * x + z.Bd.col(kPztInput);
    EXPECT_NEAR(model.tip_row().dot(x) / tip, 1.0, 1e-8);
    // theta moved during the transient (the coupling M_0i is not zero) and came back.
    const double theta_peak = y.col(kThetaOutput).cwiseAbs().maxCoeff();
    EXPECT_GT(theta_peak, 0.0);
    EXPECT_LT(std::abs(y(n - 1, kThetaOutput)), 1e-8 * theta_peak);
  }
}

TEST(BeamModel, SensorRowsFollowTheirDefinitions) {
  const PlantParams pv = paper_plant();
  const PlantParams sg = lab_rig_plant();
  const BeamModel a(pv);
  const BeamModel b(sg);
  const double tb = pv.beam.thickness_m;
  for (int i = 1; i <= 4; ++i) {
    const ClampedFreeMode m(i, pv.beam.length_m, kUnitTipScale);
    const double wv = pv.pvdf.d31_m_per_v * pv.pvdf.youngs_modulus_pa * pv.pvdf.width_m * tb /
                      (2.0 * pv.pvdf.capacitance_f) *
                      (m.value(pv.pvdf.end_m, 1) - m.value(pv.pvdf.start_m, 1));
    EXPECT_NEAR(a.vibration_coefficients()(i - 1), wv, 1e-14 * std::abs(wv));
    const StrainGaugeParams& g = sg.strain_gauge;
    const double gauge = 0.5 * tb * m.value(g.station_m, 2) * g.gauge_factor * g.bridge_factor *
                         g.bridge_excitation_v * g.amplifier_gain;
    EXPECT_NEAR(b.vibration_coefficients()(i - 1), gauge, 1e-14 * std::abs(gauge));
    EXPECT_DOUBLE_EQ(a.tip_mode_values()(i - 1), m.value(pv.beam.length_m, 0));
    // unit_tip means what it says.
    EXPECT_NEAR(a.tip_mode_values()(i - 1), 1.0, kBcTol) << "phi_" << i << "(L)";
  }
  EXPECT_EQ(a.C()(kThetaOutput, 0), pv.potentiometer.gain_v_per_rad);
  EXPECT_EQ(a.force_matrix()(0, kMotorInput), pv.hub.torque_constant_nm_per_v);
}

// Coupled modal damping: every elastic pole has damping zeta when B_m = 0; the rigid mode keeps
// B_m otherwise.
TEST(BeamModel, CoupledDampingModelGivesZetaOnEveryCoupledMode) {
  PlantParams p = paper_plant();
  p.damping_model = DampingModel::kCoupled;
  p.modal_damping = 0.02;
  p.hub.viscous_friction_nm_s_per_rad = 0.0;
  const BeamModel model(p);
  const Eigen::EigenSolver<Eigen::MatrixXd> es(model.A(), false);
  int oscillatory = 0;
  for (Eigen::Index i = 0; i < es.eigenvalues().size(); ++i) {
    const std::complex<double> l = es.eigenvalues()(i);
    if (std::abs(l.imag()) < 1e-6) continue;
    ++oscillatory;
    EXPECT_NEAR(-l.real() / std::abs(l), 0.02, 1e-10);
  }
  EXPECT_EQ(oscillatory, 2 * p.modes);
  // H e_0 = B_m e_0: rigid rotation is damped by the motor friction only.
  p.hub.viscous_friction_nm_s_per_rad = 0.95;
  const BeamModel with_bm(p);
  EXPECT_NEAR(with_bm.damping()(0, 0), 0.95, 1e-12);
  for (Eigen::Index j = 1; j <= p.modes; ++j) EXPECT_NEAR(with_bm.damping()(0, j), 0.0, 1e-12);
  EXPECT_GT(std::abs(with_bm.damping()(1, 2)), 1e-6);
}

// Eq. 9 as printed: H_ii = 2 zeta m_ii omega_i with the bare cantilever's omega_i. In closed
// form, from the reference roots above (not the model's root finder or quadrature): with
// phi_i = c x the classical shape, m_ii = c^2 rho A L and omega_i = (beta_i L)^2 / L^2
// sqrt(EI / (rho A)), so H_ii = 2 zeta c^2 rho A L (beta_i L)^2 / L^2 sqrt(EI / (rho A)), in
// either normalisation (c = 1/2 for unit tip, 1 / sqrt(rho A L) for unit mass). The films add
// stiffness but no mass, so they must not change it.
TEST(BeamModel, CantileverDampingUsesTheBareBeamOmegaInClosedForm) {
  for (const ModeNormalisation norm : {ModeNormalisation::kUnitTip, ModeNormalisation::kUnitMass}) {
    PlantParams p = paper_plant();
    p.mode_normalisation = norm;
    p.modes = 6;
    ASSERT_EQ(p.damping_model, DampingModel::kCantilever);  // the default is Eq. 9 as printed
    const BeamModel model(p);
    const BeamParams& b = p.beam;
    const double L = b.length_m;
    const double rho_a = b.density_kg_m3 * b.width_m * b.thickness_m;
    const double ei = b.youngs_modulus_pa * b.width_m * std::pow(b.thickness_m, 3) / 12.0;
    const double c2 =
        norm == ModeNormalisation::kUnitTip ? kUnitTipScale * kUnitTipScale : 1.0 / (rho_a * L);
    EXPECT_EQ(model.damping()(0, 0), p.hub.viscous_friction_nm_s_per_rad);
    const auto f = model.cantilever_frequencies_hz();
    for (int i = 1; i <= p.modes; ++i) {
      const double bl = kClampedFreeRoots[static_cast<std::size_t>(i - 1)];
      const double omega = bl * bl / (L * L) * std::sqrt(ei / rho_a);
      const double expected = 2.0 * p.modal_damping * c2 * rho_a * L * omega;
      // The quadrature of m_ii and Ks_ii is converged to kQuadratureTol (test above).
      EXPECT_NEAR(model.damping()(i, i), expected, kQuadratureTol * expected) << "mode " << i;
      EXPECT_NEAR(2.0 * std::numbers::pi * f[static_cast<std::size_t>(i - 1)], omega,
                  kQuadratureTol * omega)
          << "mode " << i;
      for (int j = 0; j <= p.modes; ++j) {
        if (j != i) {
          EXPECT_EQ(model.damping()(i, j), 0.0) << i << "," << j;
        }
      }
    }
    PlantParams bare = p;
    bare.pzt.sites.clear();
    EXPECT_TRUE(near_relative(model.damping(), BeamModel(bare).damping(), 1e-15));
  }
}

// cantilever_with_films: the film-stiffened diagonal estimate sqrt((Ks + K_P)_ii / M_ii), which
// is stiffer than the bare beam on every mode the films bend (all of them here).
TEST(BeamModel, CantileverWithFilmsUsesTheTotalStiffnessDiagonal) {
  PlantParams p = paper_plant();
  p.damping_model = DampingModel::kCantileverWithFilms;
  const BeamModel films(p);
  p.damping_model = DampingModel::kCantilever;
  const BeamModel bare(p);
  for (int i = 1; i <= p.modes; ++i) {
    const double expected =
        2.0 * p.modal_damping * std::sqrt(films.stiffness()(i, i) * films.mass()(i, i));
    EXPECT_NEAR(films.damping()(i, i), expected, 1e-14 * expected) << "mode " << i;
    EXPECT_GT(films.damping()(i, i), bare.damping()(i, i) * (1.0 + 1e-3)) << "mode " << i;
  }
  // Only H differs: the mass, stiffness and force are the same plant.
  EXPECT_EQ(films.mass(), bare.mass());
  EXPECT_EQ(films.stiffness(), bare.stiffness());
  EXPECT_EQ(films.force_matrix(), bare.force_matrix());
}

void expect_invalid(const PlantParams& p, const std::string& key, const std::string& value) {
  try {
    const BeamModel model(p);
    ADD_FAILURE() << "no exception for " << key;
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find(key), std::string::npos) << what;
    EXPECT_NE(what.find(value), std::string::npos) << what;
  }
}

TEST(BeamModel, RejectsBadParametersNamingThem) {
  PlantParams p = paper_plant();
  p.beam.length_m = -1.0;
  expect_invalid(p, "plant.beam.length_m", "-1");
  p = paper_plant();
  p.modes = 11;
  expect_invalid(p, "plant.modes", "11");
  p = paper_plant();
  p.modes = 0;
  expect_invalid(p, "plant.modes", "0");
  p = paper_plant();
  p.modal_damping = -0.01;
  expect_invalid(p, "plant.modal_damping", "-0.01");
  p = paper_plant();
  p.pzt.sites[1].start_m = 0.99;
  expect_invalid(p, "plant.pzt.sites[1].start_m + length_m", "1.015");
  p = paper_plant();
  p.pzt.sites[0].films = 3;
  expect_invalid(p, "plant.pzt.sites[0].films", "3");
  p = paper_plant();
  p.pzt.sites[0].polarity = 0.5;
  expect_invalid(p, "plant.pzt.sites[0].polarity", "0.5");
  p = paper_plant();
  p.pvdf.end_m = 1.5;
  expect_invalid(p, "plant.pvdf.end_m", "1.5");
  p = paper_plant();
  p.strain_gauge.station_m = 2.0;
  expect_invalid(p, "plant.strain_gauge.station_m", "2");
  p = paper_plant();
  p.hub.inertia_kg_m2 = 0.0;
  expect_invalid(p, "plant.hub.inertia_kg_m2", "0");
  p = paper_plant();
  p.beam.youngs_modulus_pa = std::nan("");
  expect_invalid(p, "plant.beam.youngs_modulus_pa", "nan");
  p = paper_plant();
  p.gear.backlash_rad = 0.01;
  p.gear.motor_inertia_kg_m2 = 0.2;
  expect_invalid(p, "plant.gear.motor_inertia_kg_m2", "0.2");
}

TEST(BeamModel, ShapesOfTheStateSpace) {
  const BeamModel model(paper_plant());
  EXPECT_EQ(model.n_states(), 10);
  EXPECT_EQ(model.B().cols(), 2);
  EXPECT_EQ(model.C().rows(), 2);
  EXPECT_EQ(model.tip_row().size(), 10);
  // A is singular (rigid mode): its first column is zero.
  EXPECT_EQ(model.A().col(0).cwiseAbs().maxCoeff(), 0.0);
}

}  // namespace
}  // namespace flexctl::hal
