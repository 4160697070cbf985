#pragma once

/// @file
/// Closed-loop pole check of a scheme before arming: the unconstrained DMC of every controller of
/// the scheme, with the paper's `bias` correction, written as a linear system together with the
/// plant, and its spectrum.
///
/// Derivation. Controller c sees plant CVs I_c and drives plant MVs J_c. Let (Ah, Bh, Ch), n_c
/// states, realise its own step models (CVs I_c from MVs J_c) and let xh be that model driven by
/// the controller's applied MVs from the arming instant (xh = 0 and u_prev = 0 at reset). The
/// FIR profile from past moves is then p_t(k) = Ch (Ah^k xh + Gamma_k Bh u_prev) with
/// Gamma_k = sum_{j<k} Ah^j and u_prev = u(t-1): the moves committed so far, held. The bias
/// correction makes p_t(0) equal y(t), so the corrected free response over the horizon is
///   f_k = Ch (Ah^k xh + Gamma_k Bh u_prev) + (y_c - Ch xh),      k = 1..P_i per CV i,
/// the PDT s_k = phi_k y_c + (1 - phi_k) y_sp with phi_k = alpha^k (or the critically damped
/// shape), and du = K1 (s - f), u = u_prev + du. Stacking the rows k of every CV:
///   du_c = K1 [(Phi - E) y_c - (Psi - E Ch) xh - Gb u_prev + (1 - Phi) y_sp],
/// Psi rows Ch_i Ah^k, Gb rows Ch_i Gamma_k Bh, E and Phi the CV selection (times phi_k). With
/// the plant x+ = Ap x + Bp u, y = Cp x, the closed-loop state is
///   X = [x; xh_1; ...; xh_C; u_prev]     (u_prev: the driven plant MVs only)
/// and X+ = Acl X + Bcl y_sp exactly. This equals `make_scheme`'s FIR controller as long as the
/// step models are the realisation's step responses (t + P <= Nm, before the tail rule is
/// used); for other step models it is the realised controller, as close as the realisation fit.
///
/// Exact models. If every model embeds in the plant (a map M_c with Ap M_c = M_c Ah_c and
/// M_c Bh_c = Bp T_c, and Cp M_c = Ch_c on the controller's CVs), the mismatch e = x - sum_c M_c
/// xh_c obeys e+ = Ap e whatever the controllers do: the closed-loop spectrum is the open-loop
/// plant poles (DMC's known slow output-disturbance response, z = 1 of the rigid angle
/// included) plus the nominal poles of the loop restricted to e = 0, computed in the reduced
/// coordinates [xh_1; ...; u_prev] with x = sum_c M_c xh_c.
///
/// Observer correction. A controller with a DisturbanceObserver (`make_controller_observer`)
/// adds its prior estimate x_o (n_a states) to X. Its input is the deviation of the observed CV
/// from the move-only profile, r = y_i - Ch_i xh; x(t|t) = (I - M Ca) x_o + M r; the observed
/// CV's free response gains (F_k - F_0) x(t|t) (F the observer's prediction matrix); and
/// x_o+ = Aa x(t|t). With exact models r = 0 on e = 0, so the observer only adds its estimator
/// poles eig(Aa (I - M Ca)) to the nominal spectrum; with mismatched models it is part of the
/// loop.
///
/// Rigid-body offset. An exact integrator state q of a model (Ah e_q = e_q, see Realization)
/// never reaches the moves: f - y depends on xh only through Ch (Ah^k - I) xh. So e_q is an
/// eigenvector of Acl with eigenvalue 1 for any plant: the model's absolute angle, which the
/// bias correction removes. With an observer the offset also enters r, and the observer's own
/// integrator takes it up: e_q minus the observer integrator state with the same output is the
/// eigenvector. These marginal eigenvalues (|p| = 1, no controller acts on them) are reported
/// apart, each with its cause; the spectral radius is that of every other closed-loop pole, by
/// an orthogonal deflation of the verified eigenvectors (for a unit column e_q, deleting row and
/// column q). With exact models it therefore covers the nominal poles and the plant's open-loop
/// poles that the mismatch e follows, less the rigid z = 1 that the offset is.
///
/// Dominant vibration. Of the oscillatory pole pairs, the one whose term carries the most energy
/// of the tip deflection in the response to a setpoint step over Table 4's 15 s: with
/// X(k) = sum_i v_i (u_i^T b) (1 - p_i^k) / (1 - p_i), the pair's term is rho_i p_i^k with
/// rho_i = (c v_i)(u_i^T b) / (p_i - 1), c the tip row. The slowest-decaying pair can be a mode
/// that no input moves or the tip does not see; its rho is then 0.

#include <Eigen/Core>
#include <complex>
#include <numbers>
#include <optional>
#include <string>
#include <vector>

#include "flexctl/mpc/dmc_model.hpp"
#include "flexctl/mpc/params.hpp"
#include "flexctl/mpc/realization.hpp"
#include "flexctl/mpc/scheme.hpp"
#include "flexctl/mpc/step_model.hpp"

namespace flexctl::mpc {

/// Discrete plant x(t+1) = A x(t) + B u(t), y(t) = C x(t), u = [v_m; v_p] [V], y = [V_theta;
/// V_vib] [V] (e.g. the exact ZOH of the beam at the loop period).
struct DiscretePlant {
  Eigen::MatrixXd A;  ///< n x n
  Eigen::MatrixXd B;  ///< n x 2
  Eigen::MatrixXd C;  ///< 2 x n
  /// 1 x n: the tip deflection w(L) [m] from x, by which the dominant vibration is chosen;
  /// empty: the vibration output C.row(1) stands in.
  Eigen::RowVectorXd tip;
};

/// The closed loop X+ = A X + B y_sp, X = [x_plant; xh_1; ...; xh_C; xo_c...; u_prev] (xo: the
/// prior estimates of the controllers with an observer).
struct ClosedLoop {
  Eigen::MatrixXd A;                       ///< N x N
  Eigen::MatrixXd B;                       ///< N x 2, per setpoint [V_theta_sp, V_vib_sp] [V]
  Eigen::MatrixXd Cy;                      ///< 2 x N: plant outputs y(t) = Cy X(t) [V]
  Eigen::MatrixXd Cu;                      ///< 2 x N: plant inputs u(t) = Cu X(t) + Du y_sp [V]
  Eigen::MatrixXd Du;                      ///< 2 x 2
  Eigen::Index plant_states = 0;           ///< n of the plant (first block)
  std::vector<Eigen::Index> model_offset;  ///< first state of each controller's model
  /// First state of each controller's observer estimate, -1 for a controller without one.
  std::vector<Eigen::Index> observer_offset;
  std::vector<int> driven_mvs;  ///< plant inputs held in u_prev, in order
  Eigen::Index u_offset = 0;    ///< first state of u_prev
};

/// Builds the closed loop of `params.scheme` on `plant` from one realisation per controller (in
/// `scheme_controllers` order; each realises that controller's own step models) and, when not
/// empty, one ControllerObserver per controller (a null observer: the bias).
/// @throws std::invalid_argument on shape mismatches, naming the controller and the sizes.
[[nodiscard]] ClosedLoop build_closed_loop(const ControllerParams& params,
                                           const PlantStepModels& models, double ts_s,
                                           const DiscretePlant& plant,
                                           const std::vector<Realization>& realizations,
                                           const std::vector<ControllerObserver>& observers = {});

/// An oscillatory closed-loop pole pair, with s = ln p / Ts.
struct VibrationMode {
  double damped_freq_hz = 0.0;   ///< damped frequency Im(s) / (2 pi) [Hz], what a trace shows
  double natural_freq_hz = 0.0;  ///< natural frequency |s| / (2 pi) [Hz]
  double damping_pct = 0.0;      ///< 100 * zeta, zeta = -Re(s) / |s| [%]
  std::complex<double> pole;     ///< the pole with positive imaginary part (z-plane)
  /// Share of the tip's oscillatory energy in a setpoint step that this pair carries, in [0, 1]
  /// (cross terms between pairs left out); 0 where not computed (pole_mode).
  double tip_energy_share = 0.0;
};

/// Frequencies and damping of a z-plane pole sampled at ts_s (s = ln p / Ts).
[[nodiscard]] VibrationMode pole_mode(std::complex<double> p, double ts_s) noexcept;

/// Response window over which dominant_vibration weighs a pole pair's tip energy: Table 4's
/// 15 s [s].
inline constexpr double kTipEnergyWindowS = 15.0;
/// Poles closer than this in the z-plane are weighed as one term: their eigenvectors are nearly
/// parallel, so their residues are large and opposite while their sum is not.
inline constexpr double kPoleClusterTolerance = 1e-3;

/// The oscillatory pole pair (above kVibrationMinFreqHz, damped less than
/// kVibrationMaxDampingPct) that carries the most energy of c X(k)
/// in the step response of X(k+1) = A X(k) + b from rest over kTipEnergyWindowS (see the file
/// comment), its tip_energy_share set; empty if A has no such pair. A is n x n, b n, c 1 x n.
/// @throws std::invalid_argument on mismatched shapes or a failed eigen-decomposition.
[[nodiscard]] std::optional<VibrationMode> dominant_vibration(const Eigen::MatrixXd& A,
                                                              const Eigen::VectorXd& b,
                                                              const Eigen::RowVectorXd& c,
                                                              double ts_s);

/// A closed-loop pole on the unit circle that no controller acts on, and why it is there.
struct MarginalPole {
  std::complex<double> pole;
  std::string cause;  ///< which integrator of which controller's model, in words
};

/// Minimum natural frequency of a pole pair counted as vibration [Hz]: below the first beam
/// mode (~2 Hz) and above the slow motion of the rotation (PDT tau 2.5 s = 0.06 Hz).
inline constexpr double kVibrationMinFreqHz = 0.3;
/// Maximum damping of a pole pair counted as vibration [%]: above 1 / sqrt(2) a pair has no
/// resonance and overshoots by under 5 %; such pairs carry the tip's quasi-static bending during
/// the rotation, not a vibration (lab-rig MP has one at 94 % with a third of the tip's energy).
inline constexpr double kVibrationMaxDampingPct = 100.0 / std::numbers::sqrt2;
/// A loop is stable when its spectral radius is below 1 - kStabilityMargin.
inline constexpr double kStabilityMargin = 1e-9;
/// Relative residual below which a controller's model counts as embedded in the plant. ERA
/// realisations of the exact beam models embed to 1e-8 (one MV) and 1e-6 (the 2 x 2, whose weak
/// v_p -> theta pair fits to 2e-8 of its peak); identified models miss by 1e-3 and more.
inline constexpr double kEmbeddingTolerance = 1e-5;

/// Result of `analyze`.
struct AnalysisResult {
  std::vector<std::complex<double>> poles;  ///< every closed-loop pole, |p| descending
  /// The poles of `poles` on the unit circle that come from model integrators no controller acts
  /// on (the rigid-body offset, see the file comment), each with its cause.
  std::vector<MarginalPole> marginal_poles;
  /// `poles` without `marginal_poles`, |p| descending: what spectral_radius is the radius of.
  std::vector<std::complex<double>> counted_poles;
  /// Spectrum of the loop on the invariant e = 0 subspace when `exact_models`, |p| descending;
  /// otherwise equal to `poles`. (With exact models, `poles` is these and the plant's open-loop
  /// poles, which the mismatch e follows.)
  std::vector<std::complex<double>> nominal_poles;
  /// Every controller's model embeds in the plant (worst residual below kEmbeddingTolerance).
  bool exact_models = false;
  double embedding_residual = 0.0;  ///< worst relative residual of the embeddings M_c
  double spectral_radius = 0.0;     ///< max |p| over counted_poles
  bool stable = false;              ///< spectral_radius < 1 - kStabilityMargin
  /// Least-damped pole pair (smallest zeta) counted as vibration among the nominal poles
  /// (or, for mismatched models, counted_poles); empty if none. Often a high beam mode no scheme
  /// touches (27 Hz at ~1 % on the paper plant).
  std::optional<VibrationMode> vibration;
  /// The pole pair that dominates the tip in a setpoint step (dominant_vibration on the nominal
  /// loop, or on the full loop for mismatched models): what a log decrement of the tip measures.
  std::optional<VibrationMode> dominant_vibration;
  std::vector<Realization> realizations;  ///< one per controller, scheme_controllers order
  /// Controllers whose observer correction is in the loop (params.correction = observer).
  int observers = 0;
  /// Largest spectral radius of those observers' estimators A - L C; 0 without observers.
  double estimator_spectral_radius = 0.0;
  ClosedLoop loop;
};

/// Closed-loop analysis of `params.scheme`, realising every controller's own step models with
/// `options`. The loop is the unconstrained law (`params.constraints` are not modelled) with the
/// bias correction, or with `Correction::kObserver` the observers `make_scheme` builds from
/// `observer`; the slope correction is analysed as the bias. Not real-time safe (eigenvalues
/// of a few dozen states). @throws std::invalid_argument on bad inputs.
[[nodiscard]] AnalysisResult analyze(const ControllerParams& params, const PlantStepModels& models,
                                     double ts_s, const DiscretePlant& plant,
                                     const RealizationOptions& options = {},
                                     const ObserverSetup& observer = {});

/// The same with given realisations (one per controller, `scheme_controllers` order).
[[nodiscard]] AnalysisResult analyze(const ControllerParams& params, const PlantStepModels& models,
                                     double ts_s, const DiscretePlant& plant,
                                     std::vector<Realization> realizations,
                                     const ObserverSetup& observer = {});

}  // namespace flexctl::mpc
