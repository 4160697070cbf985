#include "flexctl/hal/beam_model.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

#include "flexctl/hal/mode_shapes.hpp"
#include "text.hpp"

namespace flexctl::hal {

using detail::num;

namespace {

// Composite Gauss-Legendre over the beam: 16 panels of 24 points integrate every product of two
// mode functions of modes 1..10 (at most ~60 rad / L of oscillation, e^(bL) growth absorbed in
// the stable form) to ~1e-15 relative; tests check against the closed forms to 1e-13.
constexpr int kBeamPanels = 16;
constexpr int kPointsPerPanel = 24;
// Patches are short (a fraction of a mode wavelength); panels scale with their length.
constexpr int kMinPatchPanels = 2;
constexpr int kMaxModes = 10;

[[noreturn]] void fail(const std::string& key, double value, const std::string& expected) {
  throw std::invalid_argument(key + " (" + num(value) + ") " + expected);
}

void require_positive(const std::string& key, double v) {
  if (!(v > 0.0) || !std::isfinite(v)) fail(key, v, "must be finite and > 0");
}
void require_non_negative(const std::string& key, double v) {
  if (!(v >= 0.0) || !std::isfinite(v)) fail(key, v, "must be finite and >= 0");
}
void require_finite(const std::string& key, double v) {
  if (!std::isfinite(v)) fail(key, v, "must be finite");
}
void require_polarity(const std::string& key, double v) {
  if (v != 1.0 && v != -1.0) fail(key, v, "must be +1 or -1");
}

void validate(const PlantParams& p) {
  require_positive("plant.beam.density_kg_m3", p.beam.density_kg_m3);
  require_positive("plant.beam.youngs_modulus_pa", p.beam.youngs_modulus_pa);
  require_positive("plant.beam.length_m", p.beam.length_m);
  require_positive("plant.beam.width_m", p.beam.width_m);
  require_positive("plant.beam.thickness_m", p.beam.thickness_m);
  require_positive("plant.hub.inertia_kg_m2", p.hub.inertia_kg_m2);
  require_non_negative("plant.hub.viscous_friction_nm_s_per_rad",
                       p.hub.viscous_friction_nm_s_per_rad);
  require_positive("plant.hub.torque_constant_nm_per_v", p.hub.torque_constant_nm_per_v);
  require_positive("plant.potentiometer.gain_v_per_rad", p.potentiometer.gain_v_per_rad);
  if (p.modes < 1 || p.modes > kMaxModes) {
    fail("plant.modes", p.modes, "must be in 1.." + std::to_string(kMaxModes));
  }
  require_non_negative("plant.modal_damping", p.modal_damping);
  if (p.damping_model != DampingModel::kCantilever &&
      p.damping_model != DampingModel::kCantileverWithFilms &&
      p.damping_model != DampingModel::kCoupled) {
    fail("plant.damping_model", static_cast<double>(p.damping_model), "is not a known model");
  }
  if (p.mode_normalisation != ModeNormalisation::kUnitTip &&
      p.mode_normalisation != ModeNormalisation::kUnitMass) {
    fail("plant.mode_normalisation", static_cast<double>(p.mode_normalisation),
         "is not a known normalisation");
  }
  const double L = p.beam.length_m;
  require_finite("plant.pzt.d31_m_per_v", p.pzt.d31_m_per_v);
  require_positive("plant.pzt.youngs_modulus_pa", p.pzt.youngs_modulus_pa);
  require_positive("plant.pzt.width_m", p.pzt.width_m);
  require_positive("plant.pzt.thickness_m", p.pzt.thickness_m);
  require_positive("plant.pzt.capacitance_f", p.pzt.capacitance_f);
  if (p.pzt.stiffness != PztStiffnessModel::kFull &&
      p.pzt.stiffness != PztStiffnessModel::kDiagonal) {
    fail("plant.pzt.stiffness", static_cast<double>(p.pzt.stiffness), "is not a known model");
  }
  for (std::size_t s = 0; s < p.pzt.sites.size(); ++s) {
    const PztSite& site = p.pzt.sites[s];
    const std::string key = "plant.pzt.sites[" + std::to_string(s) + "].";
    require_non_negative(key + "start_m", site.start_m);
    require_positive(key + "length_m", site.length_m);
    if (site.start_m + site.length_m > L * (1.0 + 1e-12)) {
      fail(key + "start_m + length_m", site.start_m + site.length_m,
           "must be <= plant.beam.length_m (" + num(L) + ")");
    }
    if (site.films < 1 || site.films > 2) fail(key + "films", site.films, "must be 1 or 2");
    require_polarity(key + "polarity", site.polarity);
  }
  require_finite("plant.pvdf.d31_m_per_v", p.pvdf.d31_m_per_v);
  require_positive("plant.pvdf.youngs_modulus_pa", p.pvdf.youngs_modulus_pa);
  require_positive("plant.pvdf.width_m", p.pvdf.width_m);
  require_positive("plant.pvdf.thickness_m", p.pvdf.thickness_m);
  require_positive("plant.pvdf.capacitance_f", p.pvdf.capacitance_f);
  require_non_negative("plant.pvdf.start_m", p.pvdf.start_m);
  if (!(p.pvdf.end_m > p.pvdf.start_m) || p.pvdf.end_m > L * (1.0 + 1e-12)) {
    fail("plant.pvdf.end_m", p.pvdf.end_m,
         "must be in (plant.pvdf.start_m = " + num(p.pvdf.start_m) +
             ", plant.beam.length_m = " + num(L) + "]");
  }
  require_polarity("plant.pvdf.polarity", p.pvdf.polarity);
  require_non_negative("plant.strain_gauge.station_m", p.strain_gauge.station_m);
  if (p.strain_gauge.station_m > L) {
    fail("plant.strain_gauge.station_m", p.strain_gauge.station_m,
         "must be <= plant.beam.length_m (" + num(L) + ")");
  }
  require_positive("plant.strain_gauge.gauge_factor", p.strain_gauge.gauge_factor);
  require_positive("plant.strain_gauge.bridge_excitation_v", p.strain_gauge.bridge_excitation_v);
  require_positive("plant.strain_gauge.bridge_factor", p.strain_gauge.bridge_factor);
  require_positive("plant.strain_gauge.amplifier_gain", p.strain_gauge.amplifier_gain);
  if (p.vibration_sensor != VibrationSensor::kPvdf &&
      p.vibration_sensor != VibrationSensor::kStrainGauge) {
    fail("plant.vibration_sensor", static_cast<double>(p.vibration_sensor),
         "is not a known sensor");
  }
  require_non_negative("plant.gear.backlash_rad", p.gear.backlash_rad);
  require_non_negative("plant.gear.coulomb_friction_nm", p.gear.coulomb_friction_nm);
  require_positive("plant.gear.motor_inertia_kg_m2", p.gear.motor_inertia_kg_m2);
  require_positive("plant.gear.contact_stiffness_nm_per_rad", p.gear.contact_stiffness_nm_per_rad);
  if (p.gear.backlash_rad > 0.0 && !(p.gear.motor_inertia_kg_m2 < p.hub.inertia_kg_m2)) {
    fail("plant.gear.motor_inertia_kg_m2", p.gear.motor_inertia_kg_m2,
         "must be < plant.hub.inertia_kg_m2 (" + num(p.hub.inertia_kg_m2) +
             ") when backlash splits the hub");
  }
}

// Composite Gauss-Legendre nodes and weights on [a, b].
struct Quadrature {
  Eigen::VectorXd r;  // nodes [m]
  Eigen::VectorXd w;  // weights [m]
};

Quadrature composite_rule(const GaussLegendreRule& rule, double a, double b, int panels) {
  const auto np = static_cast<Eigen::Index>(rule.nodes.size());
  Quadrature q;
  q.r.resize(np * panels);
  q.w.resize(np * panels);
  const double h = (b - a) / panels;
  for (int p = 0; p < panels; ++p) {
    const double mid = a + (p + 0.5) * h;
    for (Eigen::Index k = 0; k < np; ++k) {
      const auto uk = static_cast<std::size_t>(k);
      q.r(p * np + k) = mid + 0.5 * h * rule.nodes[uk];
      q.w(p * np + k) = 0.5 * h * rule.weights[uk];
    }
  }
  return q;
}

// values(k, i) = phi_i^(derivative)(r_k).
Eigen::MatrixXd sample(const std::vector<ClampedFreeMode>& modes, const Eigen::VectorXd& r,
                       int derivative) {
  Eigen::MatrixXd v(r.size(), static_cast<Eigen::Index>(modes.size()));
  for (Eigen::Index i = 0; i < v.cols(); ++i) {
    for (Eigen::Index k = 0; k < r.size(); ++k) {
      v(k, i) = modes[static_cast<std::size_t>(i)].value(r(k), derivative);
    }
  }
  return v;
}

// int_a^b phi_i'' phi_j'' dr, N x N.
Eigen::MatrixXd curvature_gram(const std::vector<ClampedFreeMode>& modes,
                               const GaussLegendreRule& rule, double a, double b, double L) {
  const int panels =
      std::max(kMinPatchPanels, static_cast<int>(std::ceil(kBeamPanels * (b - a) / L)));
  const Quadrature q = composite_rule(rule, a, b, panels);
  const Eigen::MatrixXd d2 = sample(modes, q.r, 2);
  return d2.transpose() * q.w.asDiagonal() * d2;
}

}  // namespace

BeamModel::BeamModel(const PlantParams& params) : params_(params) {
  validate(params_);
  const PlantParams& p = params_;
  const int N = p.modes;
  const Eigen::Index n = N + 1;
  const double L = p.beam.length_m;
  const double area = p.beam.width_m * p.beam.thickness_m;
  const double rho_a = p.beam.density_kg_m3 * area;
  const double EI =
      p.beam.youngs_modulus_pa * p.beam.width_m * std::pow(p.beam.thickness_m, 3) / 12.0;
  const double tb = p.beam.thickness_m;

  // Classical shapes have phi(L) = 2 and int_0^L phi^2 = L: unit tip halves them, unit modal
  // mass divides by sqrt(rho A L).
  const double scale =
      p.mode_normalisation == ModeNormalisation::kUnitMass ? 1.0 / std::sqrt(rho_a * L) : 0.5;
  std::vector<ClampedFreeMode> modes;
  modes.reserve(static_cast<std::size_t>(N));
  for (int i = 1; i <= N; ++i) modes.emplace_back(i, L, scale);

  const GaussLegendreRule rule = gauss_legendre(kPointsPerPanel);
  const Quadrature beam = composite_rule(rule, 0.0, L, kBeamPanels);
  const Eigen::MatrixXd phi = sample(modes, beam.r, 0);
  const Eigen::MatrixXd d2 = sample(modes, beam.r, 2);

  // Mass (Eq. 7).
  M_ = Eigen::MatrixXd::Zero(n, n);
  M_(0, 0) = p.hub.inertia_kg_m2 + rho_a * L * L * L / 3.0;
  const Eigen::VectorXd coupling = rho_a * phi.transpose() * beam.w.cwiseProduct(beam.r);
  M_.block(1, 0, N, 1) = coupling;
  M_.block(0, 1, 1, N) = coupling.transpose();
  M_.bottomRightCorner(N, N) = rho_a * phi.transpose() * beam.w.asDiagonal() * phi;

  // Stiffness (Eq. 8) and the PZT films' passive stiffness (Eqs. 12, 16).
  const Eigen::MatrixXd Ks = EI * d2.transpose() * beam.w.asDiagonal() * d2;
  KP_ = Eigen::MatrixXd::Zero(N, N);
  Eigen::VectorXd fP = Eigen::VectorXd::Zero(N);
  const PztParams& pzt = p.pzt;
  const double film_stiffness =
      pzt.youngs_modulus_pa * pzt.width_m * pzt.thickness_m * tb * tb / 4.0;
  const double film_force = pzt.d31_m_per_v * pzt.youngs_modulus_pa * pzt.width_m * tb / 2.0;
  for (const PztSite& site : pzt.sites) {
    const double rs = site.start_m;
    const double re = std::min(site.start_m + site.length_m, L);
    KP_ += (film_stiffness * site.films) * curvature_gram(modes, rule, rs, re, L);
    for (int i = 0; i < N; ++i) {
      const ClampedFreeMode& m = modes[static_cast<std::size_t>(i)];
      // Both films of a site are wired so that their moments add (Eq. 14, N_c = 1 on the patch).
      fP(i) += site.polarity * site.films * film_force * (m.value(re, 1) - m.value(rs, 1));
    }
  }
  if (pzt.stiffness == PztStiffnessModel::kDiagonal) {
    KP_ = Eigen::MatrixXd(KP_.diagonal().asDiagonal());
  }
  K_ = Eigen::MatrixXd::Zero(n, n);
  K_.bottomRightCorner(N, N) = Ks + KP_;
  // The bare cantilever's omega_i^2 = Ks_ii / M_ii (Eq. 8 over Eq. 7, no films): exactly
  // (beta_i L)^4 EI / (rho A L^4) in any normalisation, since both scale with phi^2.
  cantilever_omega_ =
      Ks.diagonal().cwiseQuotient(M_.bottomRightCorner(N, N).diagonal()).cwiseSqrt();

  // Generalised forces (Eq. 17): motor torque on theta, the films on the elastic coordinates.
  F_ = Eigen::MatrixXd::Zero(n, 2);
  F_(0, kMotorInput) = p.hub.torque_constant_nm_per_v;
  F_.block(1, kPztInput, N, 1) = fP;

  // Damping (Eq. 9).
  H_ = Eigen::MatrixXd::Zero(n, n);
  H_(0, 0) = p.hub.viscous_friction_nm_s_per_rad;
  const double zeta = p.modal_damping;
  if (p.damping_model == DampingModel::kCantilever) {
    // Eq. 9 as printed: H_ii = 2 zeta_i m_ii omega_i with omega_i the bare beam's cantilever
    // frequency, the "system's natural frequencies" of the model of Eq. 6, which has no films.
    for (Eigen::Index i = 1; i < n; ++i) {
      H_(i, i) = 2.0 * zeta * M_(i, i) * cantilever_omega_(i - 1);
    }
  } else if (p.damping_model == DampingModel::kCantileverWithFilms) {
    // omega_i = sqrt(K_ii / M_ii) with K the beam's total (beam + films) stiffness of Eq. 16:
    // the diagonal estimate of the cantilever with its patches bonded.
    for (Eigen::Index i = 1; i < n; ++i) H_(i, i) = 2.0 * zeta * std::sqrt(K_(i, i) * M_(i, i));
  } else {
    // Modal damping of the coupled modes: with V the M-orthonormal elastic mode vectors,
    // H_el = M V diag(2 zeta omega_k) V^T M, plus B_m on the hub. The rigid mode e_0 is
    // M-orthogonal to every elastic mode, so H e_0 = B_m e_0: rigid rotation is damped by B_m
    // alone, as in the cantilever model, and the motor-angle slope stays k_u / B_m.
    const Eigen::MatrixXd Mqq = M_.bottomRightCorner(N, N);
    const Eigen::VectorXd Mq0 = M_.block(1, 0, N, 1);
    const Eigen::MatrixXd schur = Mqq - Mq0 * Mq0.transpose() / M_(0, 0);
    Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> es(K_.bottomRightCorner(N, N), schur);
    if (es.info() != Eigen::Success) {
      throw std::runtime_error("BeamModel: coupled eigenproblem failed (plant.damping_model)");
    }
    Eigen::MatrixXd V(n, N);
    V.bottomRows(N) = es.eigenvectors();
    V.row(0) = -(Mq0.transpose() * es.eigenvectors()) / M_(0, 0);
    const Eigen::VectorXd d = 2.0 * zeta * es.eigenvalues().cwiseMax(0.0).cwiseSqrt();
    const Eigen::MatrixXd MV = M_ * V;
    H_ += MV * d.asDiagonal() * MV.transpose();
    H_ = 0.5 * (H_ + H_.transpose()).eval();
  }

  // Sensors (Eqs. 10, 11, 21, 24) and the tip.
  Wv_.resize(N);
  tip_.resize(N);
  for (int i = 0; i < N; ++i) {
    const ClampedFreeMode& m = modes[static_cast<std::size_t>(i)];
    tip_(i) = m.value(L, 0);
    if (p.vibration_sensor == VibrationSensor::kPvdf) {
      const PvdfParams& f = p.pvdf;
      const double c = f.polarity * f.d31_m_per_v * f.youngs_modulus_pa * f.width_m * tb /
                       (2.0 * f.capacitance_f);
      Wv_(i) = c * (m.value(std::min(f.end_m, L), 1) - m.value(f.start_m, 1));
    } else {
      const StrainGaugeParams& g = p.strain_gauge;
      Wv_(i) = 0.5 * tb * m.value(g.station_m, 2) * g.gauge_factor * g.bridge_factor *
               g.bridge_excitation_v * g.amplifier_gain;
    }
  }

  // State space (Eqs. 19-24), x = [q; q'].
  const Eigen::LDLT<Eigen::MatrixXd> mass_ldlt(M_);
  if (mass_ldlt.info() != Eigen::Success || !mass_ldlt.isPositive()) {
    throw std::runtime_error("BeamModel: mass matrix is not positive definite");
  }
  const Eigen::Index ns = 2 * n;
  A_ = Eigen::MatrixXd::Zero(ns, ns);
  A_.topRightCorner(n, n).setIdentity();
  A_.bottomLeftCorner(n, n) = -mass_ldlt.solve(K_);
  A_.bottomRightCorner(n, n) = -mass_ldlt.solve(H_);
  B_ = Eigen::MatrixXd::Zero(ns, 2);
  B_.bottomRows(n) = mass_ldlt.solve(F_);
  C_ = Eigen::MatrixXd::Zero(2, ns);
  C_(kThetaOutput, 0) = p.potentiometer.gain_v_per_rad;
  C_.block(kVibrationOutput, 1, 1, N) = Wv_.transpose();
  tip_row_ = Eigen::RowVectorXd::Zero(ns);
  tip_row_.segment(1, N) = tip_.transpose();
}

std::vector<double> BeamModel::cantilever_frequencies_hz() const {
  std::vector<double> f;
  f.reserve(static_cast<std::size_t>(params_.modes));
  for (const double w : cantilever_omega_) f.push_back(w / (2.0 * std::numbers::pi));
  return f;
}

std::vector<double> BeamModel::coupled_frequencies_hz() const {
  // Eliminating theta exactly (K has a zero row and column for it) leaves the elastic problem
  // K_qq v = w^2 (M_qq - M_q0 M_0q / M_00) v with no zero eigenvalue to misclassify.
  const int N = params_.modes;
  const Eigen::MatrixXd Mqq = M_.bottomRightCorner(N, N);
  const Eigen::VectorXd Mq0 = M_.block(1, 0, N, 1);
  const Eigen::MatrixXd schur = Mqq - Mq0 * Mq0.transpose() / M_(0, 0);
  Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> es(K_.bottomRightCorner(N, N), schur,
                                                               Eigen::EigenvaluesOnly);
  std::vector<double> f;
  f.reserve(static_cast<std::size_t>(N));
  for (Eigen::Index i = 0; i < N; ++i) {
    f.push_back(std::sqrt(std::max(es.eigenvalues()(i), 0.0)) / (2.0 * std::numbers::pi));
  }
  return f;
}

}  // namespace flexctl::hal
