#include "flexctl/identification/estimate.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <utility>

#include "flexctl/mpc/text.hpp"

namespace flexctl::identification {

using text::num;
namespace {

/// A window whose detrended spread is below this fraction of the CV's range over the recording
/// counts as quiet whatever the noise: what is left of a response at that level moves the next
/// repeat's baseline by less than 0.2 % (noise-free simulations have no noise to compare with).
constexpr double kQuietFloorRelative = 2e-3;
/// Input deviations from the rest value below this fraction of the amplitude are exact zeros:
/// the rest value is a mean, and 1 ulp of it must not count as excitation.
constexpr double kInputZeroRelative = 1e-9;
/// The other MV may move at most this fraction of its amplitude during a block.
constexpr double kOtherMvTolerance = 1e-3;
/// Ridge weight of the detection fit, relative to r(0) (raised by 100x while the recursion is
/// not positive definite in floating point).
constexpr double kDetectionLambda = 1e-8;
/// The coefficients' noise is their scatter over the last quarter of the FIR part.
constexpr int kScatterTailDivisor = 4;
/// The settling band of the coefficients is at least this many times their scatter.
constexpr double kSettlingNoiseFactor = 3.0;
/// The settling band of the averaged data is at least this many noise levels: the last of
/// ~3000 samples outside the band must be response, not noise (P(|z| > 5) = 6e-7 per sample).
constexpr double kDataNoiseFactor = 5.0;
/// A pair counts as settled when its response settles before this fraction of the FIR length.
constexpr double kSettledFraction = 0.9;

[[noreturn]] void fail(const std::string& what) { throw EstimationError(what); }

const char* cv_name(int cv) { return cv == 0 ? "theta" : "vibration"; }

struct LineFit {
  double mean = 0.0;
  double slope = 0.0;         ///< per sample
  double residual_std = 0.0;  ///< detrended standard deviation (n - 2 degrees of freedom)
};

LineFit fit_line(std::span<const double> y) {
  const auto n = static_cast<double>(y.size());
  LineFit f;
  if (y.empty()) return f;
  double sum = 0.0;
  for (const double v : y) sum += v;
  f.mean = sum / n;
  if (y.size() < 3) return f;
  const double xc = 0.5 * (n - 1.0);
  double sxy = 0.0;
  double sxx = 0.0;
  for (std::size_t i = 0; i < y.size(); ++i) {
    const double x = static_cast<double>(i) - xc;
    sxy += x * (y[i] - f.mean);
    sxx += x * x;
  }
  f.slope = sxy / sxx;
  double ss = 0.0;
  for (std::size_t i = 0; i < y.size(); ++i) {
    const double e = y[i] - f.mean - f.slope * (static_cast<double>(i) - xc);
    ss += e * e;
  }
  f.residual_std = std::sqrt(ss / (n - 2.0));
  return f;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 == 1 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

std::span<const double> window(std::span<const double> x, std::int64_t begin, std::int64_t end) {
  return x.subspan(static_cast<std::size_t>(begin), static_cast<std::size_t>(end - begin));
}

/// One repeat of a block: samples [begin, end), rest segment [rest_begin, rest_end).
struct Cycle {
  std::int64_t begin = 0;
  std::int64_t end = 0;
  std::int64_t rest_begin = 0;
  std::int64_t rest_end = 0;
};

std::vector<Cycle> cycles_of(const StepTestPlan& plan, Mv mv) {
  std::vector<Cycle> cycles;
  int repeat = -1;
  for (const PlanSegment& s : plan.segments()) {
    if (s.mv != mv) continue;
    if (s.repeat != repeat) {
      repeat = s.repeat;
      cycles.push_back(Cycle{s.begin, s.end, s.begin, s.begin});
    }
    Cycle& c = cycles.back();
    c.end = s.end;
    if (s.kind == SegmentKind::kRest) {
      c.rest_begin = s.begin;
      c.rest_end = s.end;
    }
  }
  return cycles;
}

/// Cumulative sum.
Eigen::VectorXd cumsum(const Eigen::VectorXd& x) {
  Eigen::VectorXd s(x.size());
  double acc = 0.0;
  for (Eigen::Index i = 0; i < x.size(); ++i) {
    acc += x(i);
    s(i) = acc;
  }
  return s;
}

/// yhat(t) = sum_{k=1..n} h_k u(t - k), t in [0, L).
Eigen::VectorXd convolve(const Eigen::VectorXd& u, const Eigen::VectorXd& h) {
  const Eigen::Index length = u.size();
  const Eigen::Index n = h.size();
  Eigen::VectorXd y = Eigen::VectorXd::Zero(length);
  for (Eigen::Index s = 0; s < length; ++s) {
    if (u(s) == 0.0) continue;
    const Eigen::Index kmax = std::min(n, length - 1 - s);
    for (Eigen::Index k = 1; k <= kmax; ++k) y(s + k) += h(k - 1) * u(s);
  }
  return y;
}

struct Settling {
  int samples = 0;
};

/// 95 % settling of x_1..x_n towards `final_value`: the first k from which every x_j stays
/// within the band. The band is kSettlingBand of the largest deviation from the final value
/// (x_0 = 0 included, so for a monotone step it is 5 % of the final value), widened to
/// kSettlingNoiseFactor times `scatter` (the coefficients' own noise) so that noise alone does
/// not stretch the settling time to the end of the fit.
Settling settling_of(const Eigen::VectorXd& x, double final_value, double scatter) {
  const Eigen::Index n = x.size();
  const double deviation =
      std::max(std::abs(final_value), (x.array() - final_value).abs().maxCoeff());
  const double band = std::max(kSettlingBand * deviation, kSettlingNoiseFactor * scatter);
  Eigen::Index last_out = -1;
  for (Eigen::Index k = 0; k < n; ++k) {
    if (std::abs(x(k) - final_value) > band) last_out = k;
  }
  // x(k) is coefficient k + 1; the first coefficient inside the band for good is last_out + 2.
  Settling s;
  s.samples = static_cast<int>(std::min<Eigen::Index>(last_out + 2, n));
  return s;
}

/// Standard deviation of x around `centre`.
double scatter_of(const Eigen::VectorXd& x, double centre) {
  if (x.size() < 2) return 0.0;
  return std::sqrt((x.array() - centre).square().sum() / static_cast<double>(x.size() - 1));
}

/// Columns of BlockRecord::x: the extra regressors of the fit.
enum ExtraColumn : Eigen::Index {
  kIntegrated = 0,  ///< x(t) = sum_{s < t} u(s): its coefficient is an integrating slope
  kConstant = 1,    ///< baseline level
  kTrend = 2,       ///< baseline drift, (t - L/2) / L
  kExtraColumns = 3,
};

/// The averaged record of one block, every repeat's pre-step mean removed and scaled by 1 / A.
struct BlockRecord {
  Eigen::VectorXd u;  ///< L: input deviation from rest / A, exact zeros at rest
  Eigen::MatrixXd y;  ///< L x 2: [theta, vibration] minus the pre-step mean, / A
  /// L x 2: y with the line through the pre-step and final means removed (settling checks).
  Eigen::MatrixXd y_detrended;
  Eigen::MatrixXd x;  ///< L x kExtraColumns extra regressors
  Eigen::Index first_row = 0;
  int used = 0;
  int total = 0;
  double max_applied_v = 0.0;
};

BlockRecord average_block(const StepTestPlan& plan, const Recording& rec, Mv mv,
                          const std::array<double, 2>& noise, const std::array<double, 2>& floors,
                          const EstimateOptions& options) {
  const std::vector<Cycle> cycles = cycles_of(plan, mv);
  if (cycles.empty()) fail(std::string("the plan has no ") + std::string(to_string(mv)) + " block");
  const double amplitude =
      mv == Mv::kMotor ? plan.params().motor_amplitude_v : plan.params().pzt_amplitude_v;
  const Mv other = mv == Mv::kMotor ? Mv::kPzt : Mv::kMotor;
  const double other_amplitude =
      other == Mv::kMotor ? plan.params().motor_amplitude_v : plan.params().pzt_amplitude_v;
  const std::span<const double> u = rec.mv(mv);
  const std::span<const double> uo = rec.mv(other);
  const std::int64_t length = cycles.front().end - cycles.front().begin;
  const std::int64_t end_window = std::min(plan.rest_samples(), plan.hold_samples());

  BlockRecord out;
  out.total = static_cast<int>(cycles.size());
  out.u = Eigen::VectorXd::Zero(length);
  out.y = Eigen::MatrixXd::Zero(length, 2);
  out.y_detrended = Eigen::MatrixXd::Zero(length, 2);
  std::ostringstream why;  // reasons for left-out repeats, for the error message
  for (const Cycle& c : cycles) {
    if (c.end - c.begin != length || c.rest_end - c.rest_begin < 3) {
      fail("the " + std::string(to_string(mv)) + " block's repeats differ in length");
    }
    const double other_rest = window(uo, c.rest_begin, c.rest_end)[0];
    for (std::int64_t t = c.begin; t < c.end; ++t) {
      const double dv = uo[static_cast<std::size_t>(t)] - other_rest;
      if (std::abs(dv) > kOtherMvTolerance * other_amplitude) {
        fail(std::string(to_string(other)) + " moved by " + num(dv) + " V at sample " +
             std::to_string(t) + " during the " + std::string(to_string(mv)) +
             " block; the plan holds it at 0 V");
      }
    }
    for (std::int64_t t = c.begin; t < c.end; ++t) {
      out.max_applied_v = std::max(out.max_applied_v, std::abs(u[static_cast<std::size_t>(t)]));
    }
    bool quiet = true;
    for (int cv = 0; cv < 2 && quiet; ++cv) {
      const std::span<const double> y = rec.cv(static_cast<Cv>(cv));
      const auto ucv = static_cast<std::size_t>(cv);
      const double limit = kQuietRatio * noise[ucv] + options.adc_step_v[ucv] + floors[ucv];
      const LineFit before = fit_line(window(y, c.rest_begin, c.rest_end));
      const LineFit after = fit_line(window(y, c.end - end_window, c.end));
      if (before.residual_std > limit || after.residual_std > limit) {
        quiet = false;
        why << " repeat " << (&c - cycles.data()) + 1 << ": " << cv_name(cv) << " spread "
            << num(std::max(before.residual_std, after.residual_std)) << " V > " << num(limit)
            << " V;";
      }
    }
    if (!quiet) continue;
    ++out.used;
    const double u_rest = fit_line(window(u, c.rest_begin, c.rest_end)).mean;
    for (std::int64_t t = 0; t < length; ++t) {
      double du = u[static_cast<std::size_t>(c.begin + t)] - u_rest;
      if (std::abs(du) <= kInputZeroRelative * amplitude) du = 0.0;
      out.u(t) += du / amplitude;
    }
    for (int cv = 0; cv < 2; ++cv) {
      const std::span<const double> y = rec.cv(static_cast<Cv>(cv));
      const LineFit before = fit_line(window(y, c.rest_begin, c.rest_end));
      const LineFit after = fit_line(window(y, c.end - end_window, c.end));
      // For the settling checks only: the line through the two window means. The fit itself
      // estimates level and drift jointly with the response (a line fixed from the windows
      // would also take away any net displacement an integrating CV really made).
      const double t_before = 0.5 * static_cast<double>(c.rest_begin + c.rest_end - 1);
      const double t_after = 0.5 * static_cast<double>(2 * c.end - end_window - 1);
      const double drift = (after.mean - before.mean) / (t_after - t_before);
      for (std::int64_t t = 0; t < length; ++t) {
        const auto at = static_cast<std::size_t>(c.begin + t);
        const double base = before.mean + drift * (static_cast<double>(c.begin + t) - t_before);
        out.y(t, cv) += (y[at] - before.mean) / amplitude;
        out.y_detrended(t, cv) += (y[at] - base) / amplitude;
      }
    }
  }
  if (out.used == 0) {
    fail("none of the " + std::to_string(out.total) + " " + std::string(to_string(mv)) +
         " repeats settled (noise theta " + num(noise[0]) + " V, vibration " + num(noise[1]) +
         " V):" + why.str() + " lengthen hold_s or rest_s, or check the rig for disturbances");
  }
  const double inv = 1.0 / out.used;
  out.u *= inv;
  out.y *= inv;
  out.y_detrended *= inv;
  Eigen::Index first = -1;
  for (Eigen::Index t = 0; t < length; ++t) {
    if (out.u(t) != 0.0) {
      first = t;
      break;
    }
  }
  if (first < 0) {
    fail("the " + std::string(to_string(mv)) + " block's applied input never left its rest value");
  }
  out.first_row = first + 1;
  out.x = Eigen::MatrixXd::Zero(length, kExtraColumns);
  for (Eigen::Index t = 1; t < length; ++t) {
    out.x(t, kIntegrated) = out.x(t - 1, kIntegrated) + out.u(t - 1);
  }
  out.x.col(kConstant).setOnes();
  for (Eigen::Index t = 0; t < length; ++t) {
    out.x(t, kTrend) =
        (static_cast<double>(t) - 0.5 * static_cast<double>(length)) / static_cast<double>(length);
  }
  return out;
}

/// sqrt(h^T R h) / (sigma sqrt(dof_h)): the energy of the fitted response (the FIR part, not the
/// baseline) against what a fit with the same degrees of freedom extracts from pure noise
/// (about 1 for a pair below the noise).
double snr_of(const FirNormalEquations& eq, const FirFit& fit, Eigen::Index target) {
  // (R + lambda I) h + q b = c, so h^T R h = h^T (c - q b) - lambda |h|^2.
  Eigen::VectorXd rhs = eq.c.col(target);
  if (eq.extras() > 0) rhs -= eq.q * fit.extra;
  const double fitted = std::max(fit.h.dot(rhs) - fit.lambda * fit.h.squaredNorm(), 0.0);
  const double dof_h = std::max(fit.dof - static_cast<double>(eq.extras()), 1.0);
  const double noise2 = fit.residual_variance(eq.rows) * dof_h;
  return noise2 > 0.0 ? std::sqrt(fitted / noise2) : std::numeric_limits<double>::infinity();
}

/// The fit at lambda = kDetectionLambda r(0), raised 100-fold while the recursion is not
/// positive definite in floating point (a pulse input has near-zeros in its spectrum).
FirFit fit_almost_unregularised(const FirNormalEquations& eq, Mv mv) {
  FirOptions o;
  o.rule = LambdaRule::kFixed;
  for (double rel = kDetectionLambda;; rel *= 100.0) {
    o.fixed_relative = rel;
    try {
      return fit_fir(eq, o)[0];
    } catch (const std::domain_error& e) {
      if (rel > 1.0) fail(std::string(to_string(mv)) + " block: " + e.what());
    }
  }
}

/// Noise records the coefficient noise is estimated from: the scatter of a standard deviation
/// over K draws is 1 / sqrt(2 K), 12.5 % at 32.
constexpr int kNoiseDraws = 32;
/// Seed of the noise records, so that identifying the same recording twice gives the same file.
constexpr std::uint64_t kNoiseSeed = 0x5eed'f1e7;

/// Standard deviation of each step coefficient a_1..a_n that the estimation's own noise causes
/// [CV per MV]: the same linear estimator (FIR length nf, the ridge weights it used, the slope
/// of an integrating pair refitted as the detection fit does, the tail rule beyond nf) applied
/// to kNoiseDraws records of white noise with the fit's residual variance `s2` on the block's
/// input. The estimator is linear and unbiased on pure noise, so the root mean square of the
/// draws at each lag is that lag's standard deviation.
Eigen::VectorXd coefficient_sigma(const BlockRecord& block, Eigen::Index nf, Eigen::Index n,
                                  double s2, bool integrating, double detection_relative,
                                  double final_relative, int seed_offset) {
  const Eigen::Index length = block.u.size();
  std::mt19937_64 rng(kNoiseSeed + static_cast<std::uint64_t>(seed_offset));
  std::normal_distribution<double> gauss(0.0, std::sqrt(std::max(s2, 0.0)));
  Eigen::MatrixXd noise(length, kNoiseDraws);
  for (Eigen::Index j = 0; j < kNoiseDraws; ++j) {
    for (Eigen::Index t = 0; t < length; ++t) noise(t, j) = gauss(rng);
  }
  const FirNormalEquations eq = fir_normal_equations(
      std::span<const double>(block.u.data(), static_cast<std::size_t>(length)), noise, nf,
      block.first_row, block.x);
  Eigen::MatrixXd held = Eigen::MatrixXd::Zero(kExtraColumns, kNoiseDraws);
  FirOptions fixed;
  fixed.rule = LambdaRule::kFixed;
  if (integrating) {
    fixed.fixed_relative = detection_relative;
    const std::vector<FirFit> ramp = fit_fir(eq, fixed);
    for (Eigen::Index j = 0; j < kNoiseDraws; ++j) {
      held(kIntegrated, j) = ramp[static_cast<std::size_t>(j)].extra(kIntegrated);
    }
  }
  fixed.fixed_relative = final_relative;
  const std::vector<FirFit> fits = fit_fir(eq.reduced({kConstant, kTrend}, held), fixed);
  Eigen::VectorXd sum2 = Eigen::VectorXd::Zero(n);
  for (Eigen::Index j = 0; j < kNoiseDraws; ++j) {
    const double slope = held(kIntegrated, j);
    Eigen::VectorXd g(n);
    g.head(nf) = fits[static_cast<std::size_t>(j)].h.array() + slope;
    g.tail(n - nf).setConstant(slope);
    sum2 += cumsum(g).cwiseAbs2();
  }
  return (sum2 / static_cast<double>(kNoiseDraws)).cwiseSqrt();
}

}  // namespace

Recording::Recording(std::int64_t capacity) {
  if (capacity < 0) {
    throw std::invalid_argument("Recording capacity (" + std::to_string(capacity) +
                                ") must be >= 0");
  }
  const auto n = static_cast<std::size_t>(capacity);
  theta_.assign(n, 0.0);
  vib_.assign(n, 0.0);
  vm_.assign(n, 0.0);
  vp_.assign(n, 0.0);
}

bool Recording::push(double v_theta_v, double v_vib_v, double v_m_v, double v_p_v) noexcept {
  if (size_ >= capacity()) return false;
  const auto i = static_cast<std::size_t>(size_);
  theta_[i] = v_theta_v;
  vib_[i] = v_vib_v;
  vm_[i] = v_m_v;
  vp_[i] = v_p_v;
  ++size_;
  return true;
}

Identification estimate(const StepTestPlan& plan, const Recording& recording,
                        const EstimateOptions& options) {
  const int n = options.model_length;
  if (n < 2) fail("model_length (" + std::to_string(n) + ") must be at least 2 samples");
  if (n > plan.hold_samples()) {
    fail("model_length (" + std::to_string(n) + " samples, " + num(n * plan.period_s()) +
         " s) exceeds the plan's hold (" + std::to_string(plan.hold_samples()) + " samples, " +
         num(static_cast<double>(plan.hold_samples()) * plan.period_s()) +
         " s): the responses are observed for hold_s only; lengthen hold_s");
  }
  if (recording.size() < plan.length()) {
    fail("the recording has " + std::to_string(recording.size()) + " samples, the plan " +
         std::to_string(plan.length()) + " (" + num(plan.duration_s()) +
         " s); an aborted or incomplete test cannot be estimated");
  }
  const std::array<std::span<const double>, 4> columns{recording.theta_v(), recording.vibration_v(),
                                                       recording.motor_v(), recording.pzt_v()};
  static constexpr const char* kColumnNames[4] = {"V_theta", "vibration", "v_m", "v_p"};
  for (std::size_t c = 0; c < columns.size(); ++c) {
    for (std::int64_t t = 0; t < plan.length(); ++t) {
      if (!std::isfinite(columns[c][static_cast<std::size_t>(t)])) {
        fail(std::string(kColumnNames[c]) + " is not finite at sample " + std::to_string(t));
      }
    }
  }

  Identification result;
  IdentificationReport& report = result.report;
  report.model_length = n;
  report.ts_s = plan.period_s();
  report.samples = plan.length();
  result.models.ts_s = plan.period_s();
  result.models.identified = true;

  // Noise per CV: median detrended spread of the rest segments.
  std::array<double, 2> floors{};
  for (int cv = 0; cv < 2; ++cv) {
    const std::span<const double> y = recording.cv(static_cast<Cv>(cv));
    std::vector<double> spreads;
    for (const PlanSegment& s : plan.segments()) {
      if (s.kind == SegmentKind::kRest) {
        spreads.push_back(fit_line(window(y, s.begin, s.end)).residual_std);
      }
    }
    report.noise_v[static_cast<std::size_t>(cv)] = median(std::move(spreads));
    const auto [lo, hi] = std::minmax_element(y.begin(), y.begin() + plan.length());
    floors[static_cast<std::size_t>(cv)] = kQuietFloorRelative * std::max(*hi - *lo, 1e-300);
  }

  const auto min_fir = static_cast<Eigen::Index>(
      std::min<double>(n, std::max(10.0, std::ceil(kMinFirSeconds / plan.period_s()))));
  for (int mvi = 0; mvi < 2; ++mvi) {
    const Mv mv = static_cast<Mv>(mvi);
    const auto umv = static_cast<std::size_t>(mvi);
    const BlockRecord block = average_block(plan, recording, mv, report.noise_v, floors, options);
    BlockReport& br = report.block[umv];
    br.repeats_total = block.total;
    br.repeats_used = block.used;
    br.amplitude_v =
        mv == Mv::kMotor ? plan.params().motor_amplitude_v : plan.params().pzt_amplitude_v;
    br.max_applied_v = block.max_applied_v;
    br.record_samples = block.u.size();

    const Eigen::Index length = block.u.size();
    Eigen::Index last_input = 0;
    for (Eigen::Index t = 0; t < length; ++t) {
      if (block.u(t) != 0.0) last_input = t;
    }
    const Eigen::Index end_window = std::min(plan.rest_samples(), plan.hold_samples());

    for (int cv = 0; cv < 2; ++cv) {
      const auto ucv = static_cast<std::size_t>(cv);
      PairReport& pr = report.pair[ucv][umv];
      const double record_noise =
          report.noise_v[ucv] / (br.amplitude_v * std::sqrt(static_cast<double>(block.used)));

      // FIR length from the data: how long this CV's averaged response takes to settle after
      // the block's last input change (95 % band, or kDataNoiseFactor noise levels).
      Eigen::Index data_settling = 1;
      {
        const Eigen::VectorXd y = block.y_detrended.col(cv);
        const double final_value = y.tail(end_window).mean();
        // The band is relative to the final transient's own peak: a PRBS record's largest
        // excursion can be many times the response to its last bit.
        const double peak =
            (y.tail(length - 1 - last_input).array() - final_value).abs().maxCoeff();
        const double band = std::max(kSettlingBand * peak, kDataNoiseFactor * record_noise);
        for (Eigen::Index t = length - 1; t > last_input; --t) {
          if (std::abs(y(t) - final_value) > band) {
            data_settling = t - last_input;
            break;
          }
        }
      }
      const auto fir_length_for = [&](Eigen::Index settling) {
        const auto wanted = static_cast<Eigen::Index>(
            std::ceil(kFirSettlingFactor * static_cast<double>(settling)));
        return std::clamp<Eigen::Index>(wanted, min_fir, n);
      };
      const auto equations = [&](Eigen::Index length_n, const Eigen::MatrixXd& extra) {
        try {
          return fir_normal_equations(
              std::span<const double>(block.u.data(), static_cast<std::size_t>(length)),
              block.y.col(cv), length_n, block.first_row, extra);
        } catch (const std::invalid_argument& e) {
          fail(std::string(to_string(mv)) + " block: " + e.what());
        }
      };
      Eigen::Index settling = data_settling;
      Eigen::Index nf = fir_length_for(settling);
      FirNormalEquations eq = equations(nf, block.x);

      // Detection fit: the integrating form with an almost unregularised FIR part of the data's
      // length. A ridge that shrinks h lets part of the response leak into the unpenalised
      // slope (a biased s with a standard error that does not know it); almost unregularised,
      // the slope is the least-squares one and its standard error holds. The FIR must stay
      // well inside the hold, or it could mimic the plateau that identifies the slope.
      const FirFit ramp = fit_almost_unregularised(eq, mv);
      const double tested = ramp.extra(kIntegrated);
      const double tested_se = std::sqrt(ramp.residual_variance(eq.rows) *
                                         ramp.extra_covariance_factor(kIntegrated, kIntegrated));
      pr.tested_slope = tested;
      pr.tested_slope_standard_error = tested_se;
      const double ramp_max =
          cumsum(Eigen::VectorXd(ramp.h.array() + tested)).cwiseAbs().maxCoeff() +
          std::abs(tested) * static_cast<double>(n - nf);
      const bool detected =
          std::abs(tested) > kSlopeSigmas * tested_se &&
          std::abs(tested) * static_cast<double>(n) >= kSlopeRampFraction * ramp_max;
      const IntegratingRule rule = options.integrating[ucv][umv];
      pr.integrating =
          rule == IntegratingRule::kYes || (rule == IntegratingRule::kAuto && detected);
      const double s_hat = pr.integrating ? tested : 0.0;

      // A self-regulating pair's settling is also taken from a preliminary fit over the whole
      // model length (level and drift, almost unregularised): the 95 % settling of its step
      // response. A PRBS record's final transient is only the response to its last bit, while
      // the fit uses the whole record. A preliminary response that is not significant has no
      // settling time to speak of and leaves the data's.
      if (!pr.integrating && nf < n) {
        const FirNormalEquations pre = equations(n, block.x.rightCols(kExtraColumns - kConstant));
        const FirFit pf = fit_almost_unregularised(pre, mv);
        if (snr_of(pre, pf, 0) >= kSignificanceRatio) {
          const Eigen::VectorXd a_pre = cumsum(pf.h);
          const Eigen::Index quarter = std::max<Eigen::Index>(2, n / kScatterTailDivisor);
          const double final_value = a_pre.tail(quarter).mean();
          settling = std::max<Eigen::Index>(
              settling,
              settling_of(a_pre, final_value, scatter_of(a_pre.tail(quarter), final_value))
                  .samples);
          if (fir_length_for(settling) != nf) {
            nf = fir_length_for(settling);
            eq = equations(nf, block.x);
          }
        }
      }
      pr.fir_settling_samples = static_cast<int>(settling);
      pr.fir_length = static_cast<int>(nf);
      const double scale = eq.r(0);
      const Eigen::Index rows = eq.rows;

      // Final fit: the FIR part under the configured ridge rule with level and drift, on
      // y - s x for an integrating pair (the slope held at its least-squares value), on y
      // otherwise.
      Eigen::MatrixXd held = Eigen::MatrixXd::Zero(kExtraColumns, 1);
      held(kIntegrated, 0) = s_hat;
      const FirNormalEquations final_eq = eq.reduced({kConstant, kTrend}, held);
      std::vector<FirFit> fits;
      try {
        fits = fit_fir(final_eq, options.fir);
      } catch (const std::exception& e) {
        fail(std::string(to_string(mv)) + " block: " + e.what());
      }
      const FirFit& fit = fits[0];

      // Coefficients 1..nf from the fit, nf+1..Nm by the DMC's own tail rule (constant slope s
      // or constant a_nf), which is what the short FIR assumes beyond nf.
      Eigen::VectorXd g(n);
      g.head(nf) = fit.h.array() + s_hat;
      g.tail(n - nf).setConstant(s_hat);
      Eigen::VectorXd a = cumsum(g);
      const Eigen::VectorXd yhat = s_hat * block.x.col(kIntegrated) +
                                   fit.extra(0) * block.x.col(kConstant) +
                                   fit.extra(1) * block.x.col(kTrend) + convolve(block.u, fit.h);
      const Eigen::VectorXd ybar = block.y.col(cv).tail(rows);
      const Eigen::VectorXd resid = ybar - yhat.tail(rows);
      const double ybar_norm = ybar.norm();
      pr.normalised_residual = ybar_norm > 0.0 ? resid.norm() / ybar_norm : 0.0;
      pr.residual_to_noise =
          record_noise > 0.0 ? std::sqrt(fit.residual_variance(rows)) / record_noise : 0.0;
      pr.snr = pr.integrating && tested_se > 0.0 ? std::abs(s_hat) / tested_se
                                                 : snr_of(final_eq, fit, 0);
      pr.significant = pr.snr >= kSignificanceRatio;
      pr.lambda_relative = fit.lambda / scale;
      pr.effective_parameters = fit.dof;

      // Settling: a self-regulating response towards a_nf; an integrating one towards its
      // asymptotic ramp, i.e. a_k - s k towards its final offset (the lag times s).
      const Eigen::Index scatter_tail = std::max<Eigen::Index>(2, nf / kScatterTailDivisor);
      Eigen::VectorXd settling_signal = a.head(nf);
      if (pr.integrating) {
        for (Eigen::Index k = 0; k < nf; ++k) {
          settling_signal(k) -= s_hat * static_cast<double>(k + 1);
        }
      }
      const double final_value = settling_signal.tail(scatter_tail).mean();
      const double scatter = scatter_of(settling_signal.tail(scatter_tail), final_value);
      const Settling st = settling_of(settling_signal, final_value, scatter);
      pr.settling_samples = st.samples;
      pr.settling_time_s = st.samples * plan.period_s();
      pr.suggested_horizon = std::max(1, st.samples);
      pr.settled = static_cast<double>(st.samples) <= kSettledFraction * static_cast<double>(nf);
      pr.gain = pr.integrating ? 0.0 : a(n - 1);
      pr.max_abs_coefficient = a.cwiseAbs().maxCoeff();

      mpc::StepModel& model = result.models.pair[ucv][umv];
      try {
        model = mpc::StepModel(std::move(a), pr.integrating);
        result.models.coefficient_sigma[ucv][umv] =
            coefficient_sigma(block, nf, n, fit.residual_variance(rows), pr.integrating,
                              ramp.lambda / scale, fit.lambda / scale, 2 * mvi + cv);
      } catch (const std::exception& e) {
        fail(std::string(cv_name(cv)) + "/" + std::string(to_string(mv)) + ": " + e.what());
      }
      pr.slope = model.slope();
    }
  }
  return result;
}

}  // namespace flexctl::identification
