#include "flexctl/daemon/metrics.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace flexctl::daemon {

void TruthTrace::reserve(std::size_t n) {
  t_s.reserve(n);
  theta_deg.reserve(n);
  tip_mm.reserve(n);
  v_m_v.reserve(n);
  v_p_v.reserve(n);
}

void TruthTrace::push(double t, double theta, double tip, double vm, double vp) {
  t_s.push_back(t);
  theta_deg.push_back(theta);
  tip_mm.push_back(tip);
  v_m_v.push_back(vm);
  v_p_v.push_back(vp);
}

namespace {

struct Biquad {
  double b0, b1, b2, a1, a2;
};

Biquad butterworth_lowpass(double fs_hz, double fc_hz) {
  const double k = std::tan(std::numbers::pi * fc_hz / fs_hz);  // prewarped
  const double norm = 1.0 / (1.0 + std::numbers::sqrt2 * k + k * k);
  const double b0 = k * k * norm;
  return {b0, 2.0 * b0, b0, 2.0 * (k * k - 1.0) * norm,
          (1.0 - std::numbers::sqrt2 * k + k * k) * norm};
}

/// Direct form II transposed, starting in the steady state of a constant input x[0] (unity DC
/// gain: z1 = (1 - b0) x0, z2 = (b2 - a2) x0), so the start carries no transient.
void filter_in_place(const Biquad& f, std::vector<double>& x) {
  if (x.empty()) return;
  double z1 = (1.0 - f.b0) * x.front();
  double z2 = (f.b2 - f.a2) * x.front();
  for (double& v : x) {
    const double in = v;
    const double out = f.b0 * in + z1;
    z1 = f.b1 * in - f.a1 * out + z2;
    z2 = f.b2 * in - f.a2 * out;
    v = out;
  }
}

double max_abs(const std::vector<double>& v, std::size_t begin, std::size_t end) {
  double m = 0.0;
  for (std::size_t i = begin; i < end && i < v.size(); ++i) m = std::max(m, std::abs(v[i]));
  return m;
}

std::size_t index_at(const TruthTrace& tr, double t) {
  const auto it = std::lower_bound(tr.t_s.begin(), tr.t_s.end(), t - 1e-9);
  return static_cast<std::size_t>(it - tr.t_s.begin());
}

}  // namespace

std::vector<double> lowpass_zero_phase(const std::vector<double>& x, double fs_hz, double fc_hz) {
  const Biquad f = butterworth_lowpass(fs_hz, fc_hz);
  const std::size_t n = x.size();
  if (n < 2) return x;
  const std::size_t pad = std::min<std::size_t>(n - 1, 9);  // scipy: 3 * max(len(a), len(b))
  std::vector<double> ext;
  ext.reserve(n + 2 * pad);
  for (std::size_t i = pad; i >= 1; --i) ext.push_back(2.0 * x.front() - x[i]);
  ext.insert(ext.end(), x.begin(), x.end());
  for (std::size_t i = 1; i <= pad; ++i) ext.push_back(2.0 * x.back() - x[n - 1 - i]);
  filter_in_place(f, ext);
  std::reverse(ext.begin(), ext.end());
  filter_in_place(f, ext);
  std::reverse(ext.begin(), ext.end());
  // In place rather than a second vector: on a paravirtualised guest the pages of a fresh
  // 160 kB result cost more than the filter itself.
  ext.erase(ext.begin(), ext.begin() + static_cast<std::ptrdiff_t>(pad));
  ext.resize(n);
  return ext;
}

std::optional<double> log_decrement_damping_pct(const std::vector<double>& x, std::size_t begin,
                                                std::size_t end) {
  end = std::min(end, x.size());
  if (end < begin + 3) return std::nullopt;
  // Extrema (strict sign change of the slope) of the filtered signal.
  std::vector<double> extrema;
  std::vector<std::size_t> where;
  for (std::size_t i = begin + 1; i + 1 < end; ++i) {
    const double l = x[i] - x[i - 1];
    const double r = x[i + 1] - x[i];
    if ((l > 0.0 && r <= 0.0) || (l < 0.0 && r >= 0.0)) {
      extrema.push_back(x[i]);
      where.push_back(i);
    }
  }
  if (extrema.empty()) return std::nullopt;
  std::size_t start = 0;
  for (std::size_t k = 1; k < extrema.size(); ++k) {
    if (std::abs(extrema[k]) > std::abs(extrema[start])) start = k;
  }
  // Peak-to-trough amplitude of each half cycle, against the cycle count (half a cycle each).
  std::vector<double> n, lnA;
  for (std::size_t k = start; k + 1 < extrema.size(); ++k) {
    const double a = std::abs(extrema[k] - extrema[k + 1]);
    if (!(a > 0.0)) continue;
    n.push_back(0.5 * static_cast<double>(k - start));
    lnA.push_back(std::log(a));
  }
  if (n.size() < 6) return std::nullopt;  // fewer than three cycles
  const double m = static_cast<double>(n.size());
  double sn = 0, sa = 0, snn = 0, sna = 0;
  for (std::size_t k = 0; k < n.size(); ++k) {
    sn += n[k];
    sa += lnA[k];
    snn += n[k] * n[k];
    sna += n[k] * lnA[k];
  }
  const double slope = (m * sna - sn * sa) / (m * snn - sn * sn);
  const double delta = -slope;  // logarithmic decrement per cycle
  return 100.0 * delta / std::sqrt(4.0 * std::numbers::pi * std::numbers::pi + delta * delta);
}

RunMetrics compute_metrics(const TruthTrace& tr, double setpoint_deg) {
  RunMetrics m;
  const std::size_t n = tr.t_s.size();
  if (n == 0) return m;
  const std::size_t i14 = index_at(tr, 14.0);
  const std::size_t i15 = std::min(index_at(tr, 15.0) + 1, n);
  m.tip_max_14_15_mm = max_abs(tr.tip_mm, i14, i15);

  const double target = 0.98 * setpoint_deg;
  for (std::size_t i = 0; i < n; ++i) {
    if ((setpoint_deg >= 0.0 && tr.theta_deg[i] >= target) ||
        (setpoint_deg < 0.0 && tr.theta_deg[i] <= target)) {
      m.rotation_time_s = tr.t_s[i];
      if (i < i15) m.tip_max_after_rotation_mm = max_abs(tr.tip_mm, i, i15);
      break;
    }
  }
  const std::vector<double> low = lowpass_zero_phase(tr.tip_mm, 1.0 / tr.dt_s, 5.0);
  m.damping_ratio_pct = log_decrement_damping_pct(low, 0, i15);

  const std::size_t last_second = index_at(tr, tr.t_s.back() - 1.0);
  double sum = 0.0;
  for (std::size_t i = last_second; i < n; ++i) sum += tr.theta_deg[i];
  m.theta_final_deg = sum / static_cast<double>(n - last_second);
  m.motor_v_peak = max_abs(tr.v_m_v, 0, n);
  m.pzt_v_peak = max_abs(tr.v_p_v, 0, n);
  return m;
}

}  // namespace flexctl::daemon
