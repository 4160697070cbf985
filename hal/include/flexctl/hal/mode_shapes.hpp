#pragma once

/// @file
/// Clamped-free Euler-Bernoulli mode shapes and the Gauss-Legendre rule used to integrate them
/// (the building blocks of BeamModel, public so that tests can check them on their own).

#include <vector>

namespace flexctl::hal {

/// The i-th positive root (i >= 1) of the clamped-free frequency equation 1 + cos(x) cosh(x) = 0,
/// x = beta_i L, to full double precision (safeguarded Newton on cos(x) + 1/cosh(x), which has the
/// same roots and does not overflow). @throws std::invalid_argument on i < 1. Not real-time safe
/// only in that it may throw.
[[nodiscard]] double clamped_free_root(int i);

/// One clamped-free mode phi_i(r) on [0, L] in the classical form
/// `scale * s_i * (cosh br - cos br - sigma (sinh br - sin br))`, sigma = (cosh bL + cos bL) /
/// (sinh bL + sin bL), with s_i = (-1)^(i+1) so that phi_i(L) = 2 * scale for every i.
///
/// The hyperbolic part is evaluated as `c1 e^(br) + c2 e^(-br)` with c1 = (1 - sigma) / 2 formed
/// without cancellation, so high modes keep their boundary conditions (the textbook form loses
/// about e^(bL) * eps, i.e. all digits, by mode 10).
class ClampedFreeMode {
 public:
  /// @param index mode number i >= 1; @param length_m L > 0 [m]; @param scale multiplies phi.
  /// @throws std::invalid_argument on a bad index, length or scale.
  ClampedFreeMode(int index, double length_m, double scale = 1.0);

  /// beta_i = (beta_i L) / L [1 / m].
  [[nodiscard]] double beta() const noexcept { return beta_; }
  /// beta_i L [-].
  [[nodiscard]] double root() const noexcept { return root_; }
  /// sigma_i [-].
  [[nodiscard]] double sigma() const noexcept { return sigma_; }
  /// The derivative of order `derivative` (0..3) of phi_i at r [m] (r in [0, L]):
  /// phi [-] * scale, phi' [1 / m], phi'' [1 / m^2], phi''' [1 / m^3]. Outside 0..3 returns NaN.
  /// @note Real-time safe.
  [[nodiscard]] double value(double r_m, int derivative = 0) const noexcept;

 private:
  double length_m_;
  double root_;
  double beta_;
  double sigma_;
  double half_one_minus_sigma_num_;  // (sin bL - cos bL - e^-bL) / 2, the numerator of c1
  double c1_den_;                    // (sinh bL + sin bL) e^-bL, so c1 e^x = num e^(x-bL) / den
  double c2_;                        // (1 + sigma) / 2
  double scale_;                     // scale * (-1)^(i+1)
};

/// Gauss-Legendre nodes and weights on [-1, 1].
struct GaussLegendreRule {
  std::vector<double> nodes;    ///< n abscissae, ascending
  std::vector<double> weights;  ///< n weights, sum 2
};

/// The n-point Gauss-Legendre rule (exact for polynomials of degree 2n - 1), nodes by Newton on
/// P_n to machine precision. @throws std::invalid_argument on n < 1 or n > 200.
[[nodiscard]] GaussLegendreRule gauss_legendre(int n);

}  // namespace flexctl::hal
