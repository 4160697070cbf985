#include "flexctl/app/metrics.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <new>
#include <numbers>
#include <stdexcept>
#include <string>
#include <utility>

namespace flexctl::app {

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

/// Section k (0-based) of the order-n Butterworth low-pass by the bilinear transform with the
/// cutoff prewarped: the analog pair 1 / (s^2 + 2 sin((2k + 1) pi / (2n)) s + 1), unity DC gain.
Biquad butterworth_section(double fs_hz, double fc_hz, int n, int k) {
  const double K = std::tan(std::numbers::pi * fc_hz / fs_hz);
  const double c = 2.0 * std::sin((2.0 * k + 1.0) * std::numbers::pi / (2.0 * n));
  const double norm = 1.0 / (1.0 + c * K + K * K);
  const double b0 = K * K * norm;
  return {b0, 2.0 * b0, b0, 2.0 * (K * K - 1.0) * norm, (1.0 - c * K + K * K) * norm};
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

/// Whether a sample at t_s counts as at or after the instant `mark` [s]: the 1 ns slack keeps
/// a grid time a rounding below the mark (14 s as 1.4e4 sub-steps of 1 ms) on the mark's side.
bool at_or_after(double t_s, double mark) { return !(t_s < mark - 1e-9); }

/// Least-squares line through (k / 2, y_k), k = 0..n-1: ln amplitude on the cycle count.
struct Line {
  double intercept, slope;
};
Line fit_line(const std::vector<double>& y, std::size_t n) {
  const double m = static_cast<double>(n);
  double sn = 0, sa = 0, snn = 0, sna = 0;
  for (std::size_t k = 0; k < n; ++k) {
    const double x = 0.5 * static_cast<double>(k);
    sn += x;
    sa += y[k];
    snn += x * x;
    sna += x * y[k];
  }
  const double slope = (m * sna - sn * sa) / (m * snn - sn * sn);
  return {(sa - slope * sn) / m, slope};
}

/// Whether theta [deg] has reached `level` [deg] on its way toward a setpoint of sign setpoint_deg
/// (at or beyond it, away from 0).
bool reached(double theta_deg, double level_deg, double setpoint_deg) {
  return setpoint_deg >= 0.0 ? theta_deg >= level_deg : theta_deg <= level_deg;
}

/// The instant theta passed `level` between the previous sample (t0, theta0), which had not
/// reached it, and this one (t1, theta1), which has: linear interpolation.
double crossing_time(double t0, double theta0, double t1, double theta1, double level) {
  return t0 + (level - theta0) / (theta1 - theta0) * (t1 - t0);
}

constexpr int kSections = kDampingLowpassOrder / 2;
static_assert(kDampingLowpassOrder % 2 == 0, "the low-pass is a cascade of biquads");

}  // namespace

void lowpass_zero_phase_in_place(std::vector<double>& x, double fs_hz, double fc_hz) {
  std::array<Biquad, kSections> sections{};
  for (int k = 0; k < kSections; ++k) {
    sections[static_cast<std::size_t>(k)] =
        butterworth_section(fs_hz, fc_hz, kDampingLowpassOrder, k);
  }
  const std::size_t n = x.size();
  if (n < 2) return;
  const std::size_t pad = std::min(n - 1, kLowpassPadding);
  // Odd reflections about both ends, taken before either end moves.
  std::array<double, kLowpassPadding> front{};
  for (std::size_t k = 0; k < pad; ++k) front[k] = 2.0 * x.front() - x[pad - k];
  const double last = x.back();
  for (std::size_t i = 1; i <= pad; ++i) x.push_back(2.0 * last - x[n - 1 - i]);
  x.insert(x.begin(), front.begin(), front.begin() + static_cast<std::ptrdiff_t>(pad));
  // Each section has unity DC gain, so each starts in the steady state of the padded signal's
  // first value, as the cascade's steady state does.
  for (const Biquad& f : sections) filter_in_place(f, x);
  std::reverse(x.begin(), x.end());
  for (const Biquad& f : sections) filter_in_place(f, x);
  std::reverse(x.begin(), x.end());
  x.erase(x.begin(), x.begin() + static_cast<std::ptrdiff_t>(pad));
  x.resize(n);
}

std::vector<double> lowpass_zero_phase(const std::vector<double>& x, double fs_hz, double fc_hz) {
  std::vector<double> y;
  y.reserve(x.size() + 2 * kLowpassPadding);
  y.assign(x.begin(), x.end());
  lowpass_zero_phase_in_place(y, fs_hz, fc_hz);
  return y;
}

std::optional<double> log_decrement_damping_pct(const std::vector<double>& x, std::size_t begin,
                                                std::size_t end, double fs_hz) {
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
  if (extrema.size() < 2) return std::nullopt;
  // From the largest extremum on; of extrema equal to within kLargestPeakTolerance (a steady
  // oscillation, peaks sampled on the grid) the first.
  double peak = 0.0;
  for (const double e : extrema) peak = std::max(peak, std::abs(e));
  std::size_t start = 0;
  while (std::abs(extrema[start]) < (1.0 - kLargestPeakTolerance) * peak) ++start;
  // Half cycle k runs from extremum k to k + 1; its amplitude is peak to trough.
  const std::size_t halves = extrema.size() - 1;
  std::vector<double> amplitude(halves);
  for (std::size_t k = 0; k < halves; ++k) amplitude[k] = std::abs(extrema[k + 1] - extrema[k]);
  // The candidate half cycles of the first mode: successive from the largest extremum on, slower
  // than the cutoff (so not a leak of a higher mode) and above the relative floor.
  const double largest =
      start < halves ? *std::max_element(amplitude.begin() + static_cast<std::ptrdiff_t>(start),
                                         amplitude.end())
                     : 0.0;
  const double min_half_samples = fs_hz / (2.0 * kDampingLowpassHz);
  std::vector<double> lnA;
  for (std::size_t k = start; k < halves; ++k) {
    const auto length = static_cast<double>(where[k + 1] - where[k]);
    if (!(amplitude[k] > kNoiseFloorRelative * largest) || length < min_half_samples) break;
    lnA.push_back(std::log(amplitude[k]));
  }
  if (lnA.size() < static_cast<std::size_t>(kMinHalfCycles)) return std::nullopt;
  // A noise floor shows as a tail that stands above the decay of the first three cycles: then
  // only the half cycles above kNoiseFloorFactor times the tail's median amplitude count. (A
  // mode still ringing at the end, or not decaying at all, is the signal there, not a floor.)
  std::vector<double> tail;
  const double last_second = static_cast<double>(end - 1) - fs_hz;
  for (std::size_t k = 0; k < halves; ++k) {
    if (!(static_cast<double>(where[k + 1]) < last_second)) tail.push_back(amplitude[k]);
  }
  if (!tail.empty()) {
    const auto mid = tail.begin() + static_cast<std::ptrdiff_t>(tail.size() / 2);
    std::nth_element(tail.begin(), mid, tail.end());
    double median = *mid;
    if (tail.size() % 2 == 0) median = 0.5 * (median + *std::max_element(tail.begin(), mid));
    const Line first = fit_line(lnA, static_cast<std::size_t>(kMinHalfCycles));
    const double n_end = 0.5 * static_cast<double>(halves - 1 - start);
    const double predicted = std::exp(first.intercept + first.slope * n_end);
    if (median > kNoiseFloorFactor * predicted) {
      const double floor = std::log(kNoiseFloorFactor * median);
      const auto above =
          std::find_if(lnA.begin(), lnA.end(), [&](double v) { return !(v > floor); });
      lnA.erase(above, lnA.end());
      if (lnA.size() < static_cast<std::size_t>(kMinHalfCycles)) return std::nullopt;
    }
  }
  const double delta = -fit_line(lnA, lnA.size()).slope;  // logarithmic decrement per cycle
  return 100.0 * delta / std::sqrt(4.0 * std::numbers::pi * std::numbers::pi + delta * delta);
}

MetricsAccumulator::MetricsAccumulator(double dt_s, double setpoint_deg,
                                       std::size_t expected_samples)
    : dt_s_(dt_s), setpoint_deg_(setpoint_deg), target_deg_(0.98 * setpoint_deg) {
  if (!(dt_s > 0.0) || !std::isfinite(dt_s)) {
    throw std::invalid_argument(
        "metrics: sample spacing must be a positive number of seconds, got " +
        std::to_string(dt_s));
  }
  tip_mm_.reserve(expected_samples + 2 * kLowpassPadding);
  // The last second holds 1 / dt + 1 grid samples; one more covers the slack of at_or_after,
  // and one more makes the oldest kept sample provably outside it (checked in finish). A run
  // expected to be shorter needs no more than its own samples.
  const auto ring = static_cast<std::size_t>(
      std::min(std::ceil(1.0 / dt_s) + 3.0, static_cast<double>(expected_samples) + 3.0));
  ring_t_.assign(ring, 0.0);
  ring_theta_.assign(ring, 0.0);
}

void MetricsAccumulator::push(double t_s, double theta_deg, double tip_mm, double v_m_v,
                              double v_p_v) {
  const std::size_t i = n_++;
  tip_mm_.push_back(tip_mm);
  if (!i14_ && at_or_after(t_s, 14.0)) i14_ = i;
  if (!i15_ && at_or_after(t_s, 15.0)) i15_ = i;
  // t98 needs theta to stay at the target: remember where the current stretch there began.
  const bool at_target = reached(theta_deg, target_deg_, setpoint_deg_);
  if (!at_target) {
    entry_.reset();
  } else if (!entry_) {
    entry_ = i;
    entry_t_s_ = t_s;
  }
  // The velocity window: the first crossings of its two levels, between grid samples.
  for (auto [fraction, crossed] :
       {std::pair{kVelocityFromFraction, &t10_s_}, std::pair{kVelocityToFraction, &t90_s_}}) {
    const double level = fraction * setpoint_deg_;
    if (*crossed || !reached(theta_deg, level, setpoint_deg_)) continue;
    *crossed = i == 0 ? t_s : crossing_time(last_t_s_, last_theta_deg_, t_s, theta_deg, level);
  }
  last_t_s_ = t_s;
  last_theta_deg_ = theta_deg;
  ring_t_[ring_head_] = t_s;
  ring_theta_[ring_head_] = theta_deg;
  if (++ring_head_ == ring_t_.size()) ring_head_ = 0;
  motor_peak_ = std::max(motor_peak_, std::abs(v_m_v));
  pzt_peak_ = std::max(pzt_peak_, std::abs(v_p_v));
}

void MetricsAccumulator::push(const runtime::CycleRecord& rec) noexcept {
  if (out_of_memory_ || !std::isfinite(rec.truth.theta_deg) || !std::isfinite(rec.truth.tip_mm)) {
    return;
  }
  try {
    push(rec.t_s, rec.truth.theta_deg, rec.truth.tip_mm, rec.u_applied[0], rec.u_applied[1]);
  } catch (const std::bad_alloc&) {
    out_of_memory_ = true;
  }
}

RunMetrics MetricsAccumulator::finish() {
  if (finished_) throw std::logic_error("metrics: finish() called twice");
  finished_ = true;
  if (out_of_memory_) throw std::bad_alloc();
  RunMetrics m;
  const std::size_t n = n_;
  if (n == 0) return m;
  // The windows ending at 15 s exist only in a run that reaches 15 s.
  if (i15_) {
    const std::size_t i15 = *i15_ + 1;
    m.tip_max_14_15_mm = max_abs(tip_mm_, *i14_, i15);
    if (entry_ && *entry_ < i15) m.tip_max_after_rotation_mm = max_abs(tip_mm_, *entry_, i15);
  }
  if (entry_) m.rotation_time_s = entry_t_s_;
  const double fs = 1.0 / dt_s_;
  const std::size_t end = i15_ ? *i15_ + 1 : n;
  lowpass_zero_phase_in_place(tip_mm_, fs, kDampingLowpassHz);
  m.damping_ratio_pct = log_decrement_damping_pct(tip_mm_, 0, end, fs);

  // Mean theta over the last second, summed oldest first like a pass over the whole trace.
  const std::size_t cap = ring_t_.size();
  const std::size_t kept = std::min(n, cap);
  const std::size_t oldest = n > cap ? ring_head_ : 0;
  const double mark = last_t_s_ - 1.0;
  std::size_t first = 0;
  while (first < kept && !at_or_after(ring_t_[(oldest + first) % cap], mark)) ++first;
  if (first == 0 && n > cap) {
    throw std::logic_error("metrics: samples closer than the spacing of " + std::to_string(dt_s_) +
                           " s; the last second does not fit the ring");
  }
  double sum = 0.0;
  for (std::size_t k = first; k < kept; ++k) sum += ring_theta_[(oldest + k) % cap];
  m.theta_final_deg = sum / static_cast<double>(kept - first);
  m.motor_v_peak = motor_peak_;
  m.pzt_v_peak = pzt_peak_;
  if (setpoint_deg_ != 0.0 && t10_s_ && t90_s_ && *t90_s_ > *t10_s_) {
    m.mean_angular_velocity_deg_s =
        (kVelocityToFraction - kVelocityFromFraction) * setpoint_deg_ / (*t90_s_ - *t10_s_);
  }
  return m;
}

namespace {

/// A plain (always defined) metric as a MetricField's value: NaN, which JSON writes as null,
/// reads back as empty.
std::optional<double> defined(double v) {
  return std::isfinite(v) ? std::optional<double>(v) : std::nullopt;
}
double plain(std::optional<double> v) { return v ? *v : std::numeric_limits<double>::quiet_NaN(); }

}  // namespace

const std::array<MetricField, 8> kMetricFields{{
    {"tip_max_14_15_mm", "mm", [](const RunMetrics& m) { return m.tip_max_14_15_mm; },
     [](RunMetrics& m, std::optional<double> v) { m.tip_max_14_15_mm = v; }},
    {"tip_max_after_rotation_mm", "mm",
     [](const RunMetrics& m) { return m.tip_max_after_rotation_mm; },
     [](RunMetrics& m, std::optional<double> v) { m.tip_max_after_rotation_mm = v; }},
    {"damping_ratio_pct", "%", [](const RunMetrics& m) { return m.damping_ratio_pct; },
     [](RunMetrics& m, std::optional<double> v) { m.damping_ratio_pct = v; }},
    {"theta_final_deg", "deg", [](const RunMetrics& m) { return defined(m.theta_final_deg); },
     [](RunMetrics& m, std::optional<double> v) { m.theta_final_deg = plain(v); }},
    {"rotation_time_s", "s", [](const RunMetrics& m) { return m.rotation_time_s; },
     [](RunMetrics& m, std::optional<double> v) { m.rotation_time_s = v; }},
    {"motor_v_peak", "V", [](const RunMetrics& m) { return defined(m.motor_v_peak); },
     [](RunMetrics& m, std::optional<double> v) { m.motor_v_peak = plain(v); }},
    {"pzt_v_peak", "V", [](const RunMetrics& m) { return defined(m.pzt_v_peak); },
     [](RunMetrics& m, std::optional<double> v) { m.pzt_v_peak = plain(v); }},
    {"mean_angular_velocity_deg_s", "deg/s",
     [](const RunMetrics& m) { return m.mean_angular_velocity_deg_s; },
     [](RunMetrics& m, std::optional<double> v) { m.mean_angular_velocity_deg_s = v; }},
}};

const MetricField* find_metric(std::string_view name) noexcept {
  for (const MetricField& f : kMetricFields) {
    if (f.name == name) return &f;
  }
  return nullptr;
}

RunMetrics compute_metrics(const TruthTrace& tr, double setpoint_deg) {
  MetricsAccumulator acc(tr.dt_s, setpoint_deg, tr.t_s.size());
  for (std::size_t i = 0; i < tr.t_s.size(); ++i) {
    acc.push(tr.t_s[i], tr.theta_deg[i], tr.tip_mm[i], tr.v_m_v[i], tr.v_p_v[i]);
  }
  return acc.finish();
}

}  // namespace flexctl::app
