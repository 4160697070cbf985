#include "flexctl/hal/mode_shapes.hpp"

#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>

#include "text.hpp"

namespace flexctl::hal {

using detail::num;

namespace {

// cos(x) + sech(x): the clamped-free frequency function divided by cosh(x), same roots, bounded.
double frequency_function(double x) noexcept { return std::cos(x) + 1.0 / std::cosh(x); }
double frequency_function_slope(double x) noexcept {
  return -std::sin(x) - std::tanh(x) / std::cosh(x);
}

}  // namespace

double clamped_free_root(int i) {
  if (i < 1) {
    throw std::invalid_argument("clamped_free_root: mode index (" + std::to_string(i) +
                                ") must be >= 1");
  }
  // The i-th root lies within 0.5 of the asymptote (2i - 1) pi / 2 (the first, 1.875, is the
  // furthest from it at 0.304), and the function changes sign across that bracket.
  const double guess = (2.0 * i - 1.0) * std::numbers::pi / 2.0;
  double lo = guess - 0.5;
  double hi = guess + 0.5;
  double f_lo = frequency_function(lo);
  double x = guess;
  // Safeguarded Newton: a Newton step that leaves the bracket is replaced by bisection; the
  // bracket shrinks every iteration, so this ends in at most ~60 + a few steps.
  for (int it = 0; it < 200; ++it) {
    const double f = frequency_function(x);
    if (f == 0.0) return x;
    if ((f < 0.0) == (f_lo < 0.0)) {
      lo = x;
      f_lo = f;
    } else {
      hi = x;
    }
    const double step = f / frequency_function_slope(x);
    double next = x - step;
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    if (next == x || hi - lo <= 2.0 * std::numeric_limits<double>::epsilon() * std::abs(x)) {
      return next;
    }
    if (std::abs(next - x) <= 0.5 * std::numeric_limits<double>::epsilon() * std::abs(x)) {
      return next;
    }
    x = next;
  }
  return x;
}

ClampedFreeMode::ClampedFreeMode(int index, double length_m, double scale)
    : length_m_(length_m), root_(clamped_free_root(index)), scale_(scale) {
  if (!(length_m > 0.0) || !std::isfinite(length_m)) {
    throw std::invalid_argument("ClampedFreeMode: length_m (" + num(length_m) + ") must be > 0");
  }
  if (!std::isfinite(scale) || scale == 0.0) {
    throw std::invalid_argument("ClampedFreeMode: scale (" + num(scale) +
                                ") must be finite and non-zero");
  }
  const double b = root_;
  beta_ = b / length_m;
  sigma_ = (std::cosh(b) + std::cos(b)) / (std::sinh(b) + std::sin(b));
  const double emb = std::exp(-b);
  // 1 - sigma = (sin b - cos b - e^-b) / (sinh b + sin b): no difference of nearly equal terms.
  half_one_minus_sigma_num_ = 0.5 * (std::sin(b) - std::cos(b) - emb);
  c1_den_ = 0.5 * (1.0 - emb * emb) + std::sin(b) * emb;
  c2_ = 0.5 * (1.0 + sigma_);
  if (index % 2 == 0) scale_ = -scale_;
}

double ClampedFreeMode::value(double r_m, int derivative) const noexcept {
  const double x = beta_ * r_m;
  const double ep = half_one_minus_sigma_num_ * std::exp(x - root_) / c1_den_;  // c1 e^x
  const double em = c2_ * std::exp(-x);                                         // c2 e^-x
  const double c = std::cos(x);
  const double s = std::sin(x);
  switch (derivative) {
    case 0:
      return scale_ * (ep + em - c + sigma_ * s);
    case 1:
      return scale_ * beta_ * (ep - em + s + sigma_ * c);
    case 2:
      return scale_ * beta_ * beta_ * (ep + em + c - sigma_ * s);
    case 3:
      return scale_ * beta_ * beta_ * beta_ * (ep - em - s - sigma_ * c);
    default:
      return std::numeric_limits<double>::quiet_NaN();
  }
}

GaussLegendreRule gauss_legendre(int n) {
  if (n < 1 || n > 200) {
    throw std::invalid_argument("gauss_legendre: points (" + std::to_string(n) +
                                ") must be in 1..200");
  }
  const auto un = static_cast<std::size_t>(n);
  GaussLegendreRule rule;
  rule.nodes.resize(un);
  rule.weights.resize(un);
  for (int k = 0; k < (n + 1) / 2; ++k) {
    // Tricomi's initial guess, then Newton on P_n(x) with the three-term recurrence.
    double x = std::cos(std::numbers::pi * (k + 0.75) / (n + 0.5));
    double dp = 1.0;
    for (int it = 0; it < 100; ++it) {
      double p0 = 1.0;
      double p1 = x;
      for (int j = 2; j <= n; ++j) {
        const double p2 = ((2.0 * j - 1.0) * x * p1 - (j - 1.0) * p0) / j;
        p0 = p1;
        p1 = p2;
      }
      const double pn = (n == 1) ? x : p1;
      const double pnm1 = (n == 1) ? 1.0 : p0;
      dp = n * (x * pn - pnm1) / (x * x - 1.0);
      const double dx = pn / dp;
      x -= dx;
      if (std::abs(dx) <= 1e-17) break;
    }
    // Re-evaluate the derivative at the converged node for the weight.
    double p0 = 1.0;
    double p1 = x;
    for (int j = 2; j <= n; ++j) {
      const double p2 = ((2.0 * j - 1.0) * x * p1 - (j - 1.0) * p0) / j;
      p0 = p1;
      p1 = p2;
    }
    const double pn = (n == 1) ? x : p1;
    const double pnm1 = (n == 1) ? 1.0 : p0;
    dp = n * (x * pn - pnm1) / (x * x - 1.0);
    const double w = 2.0 / ((1.0 - x * x) * dp * dp);
    const auto lo = static_cast<std::size_t>(k);
    const auto hi = un - 1 - lo;
    rule.nodes[lo] = -x;
    rule.nodes[hi] = x;
    rule.weights[lo] = w;
    rule.weights[hi] = w;
  }
  if (n % 2 == 1) rule.nodes[un / 2] = 0.0;
  return rule;
}

}  // namespace flexctl::hal
