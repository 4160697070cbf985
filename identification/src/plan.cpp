#include "flexctl/identification/plan.hpp"

#include <cmath>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>

namespace flexctl::identification {
namespace {

/// Longest plan accepted [samples]: 10^8 samples is 11.6 days at 10 ms (1.6 GB of table); a
/// longer plan is a units mistake, not an experiment.
constexpr std::int64_t kMaxPlanSamples = 100'000'000;
/// Fewest rest samples: the baseline mean and the detrended noise estimate need a few dozen.
constexpr std::int64_t kMinRestSamples = 10;
/// PRBS motor gaps are 1..kMaxGapBits bit times.
constexpr int kMaxGapBits = 16;

std::string number(double v) {
  std::ostringstream os;
  os.precision(12);
  os << v;
  return os.str();
}

/// Uniform integer in [lo, hi] from the raw engine output. The standard distributions are
/// implementation-defined; this mapping makes a seed give the same plan with any library (the
/// modulo bias is below 2^-50 for these ranges).
std::int64_t draw(std::mt19937_64& rng, std::int64_t lo, std::int64_t hi) {
  const auto span = static_cast<std::uint64_t>(hi - lo) + 1u;
  return lo + static_cast<std::int64_t>(rng() % span);
}

[[noreturn]] void bad(const std::string& what) { throw std::invalid_argument(what); }

void require_positive(const char* name, double v, const char* unit) {
  if (!std::isfinite(v) || v <= 0.0) {
    bad(std::string(name) + " (" + number(v) + " " + unit + ") must be a finite number > 0");
  }
}

/// Duration -> whole samples (nearest), at least `min_samples`.
std::int64_t samples_of(const char* name, double seconds, double period_s,
                        std::int64_t min_samples) {
  require_positive(name, seconds, "s");
  const double n = std::round(seconds / period_s);
  if (!(n <= static_cast<double>(kMaxPlanSamples))) {
    bad(std::string(name) + " (" + number(seconds) + " s) is longer than " +
        std::to_string(kMaxPlanSamples) + " samples at Ts = " + number(period_s) + " s");
  }
  const auto k = static_cast<std::int64_t>(n);
  if (k < min_samples) {
    bad(std::string(name) + " (" + number(seconds) + " s) must be at least " +
        std::to_string(min_samples) + " sample(s) of Ts = " + number(period_s) + " s");
  }
  return k;
}

}  // namespace

std::string_view to_string(SegmentKind kind) noexcept {
  switch (kind) {
    case SegmentKind::kRest:
      return "rest";
    case SegmentKind::kStep:
      return "step";
    case SegmentKind::kHold:
      return "hold";
    case SegmentKind::kReturn:
      return "return";
    case SegmentKind::kPrbs:
      return "prbs";
  }
  return "unknown";
}

std::string_view to_string(Mv mv) noexcept { return mv == Mv::kMotor ? "motor" : "pzt"; }

std::string_view to_string(PlayerStatus status) noexcept {
  switch (status) {
    case PlayerStatus::kRunning:
      return "running";
    case PlayerStatus::kDone:
      return "done";
    case PlayerStatus::kAbort:
      return "abort";
  }
  return "unknown";
}

std::string_view to_string(AbortReason reason) noexcept {
  switch (reason) {
    case AbortReason::kNone:
      return "none";
    case AbortReason::kTravelLimit:
      return "travel limit";
    case AbortReason::kNonFiniteAngle:
      return "non-finite angle";
    case AbortReason::kRequested:
      return "requested";
  }
  return "unknown";
}

StepTestPlan::StepTestPlan(const PlanParams& params, double period_s)
    : params_(params), period_s_(period_s) {
  require_positive("period_s", period_s, "s");
  require_positive("motor_amplitude_v", params.motor_amplitude_v, "V");
  require_positive("pzt_amplitude_v", params.pzt_amplitude_v, "V");
  require_positive("travel_limit_rad", params.travel_limit_rad, "rad");
  if (std::isnan(params.motor_limit_v) || params.motor_amplitude_v > params.motor_limit_v) {
    bad("motor_amplitude_v (" + number(params.motor_amplitude_v) +
        " V) exceeds the motor amplifier limit (" + number(params.motor_limit_v) + " V)");
  }
  if (std::isnan(params.pzt_limit_v) || params.pzt_amplitude_v > params.pzt_limit_v) {
    bad("pzt_amplitude_v (" + number(params.pzt_amplitude_v) +
        " V) exceeds the PZT amplifier limit (" + number(params.pzt_limit_v) + " V)");
  }
  if (params.repeats < 1 || params.repeats > 1000) {
    bad("repeats (" + std::to_string(params.repeats) + ") must be in 1..1000");
  }
  pulse_ = samples_of("motor_pulse_s", params.motor_pulse_s, period_s, 1);
  hold_ = samples_of("hold_s", params.hold_s, period_s, 1);
  rest_ = samples_of("rest_s", params.rest_s, period_s, kMinRestSamples);
  bit_ = params.prbs ? samples_of("prbs_bit_s", params.prbs_bit_s, period_s, 1) : 1;
  if (params.prbs && pulse_ < 2) {
    bad("motor_pulse_s (" + number(params.motor_pulse_s) +
        " s) must be at least 2 samples with prbs (pulse widths are drawn from [pulse/2, pulse])");
  }

  const std::int64_t motor_cycle = rest_ + 2 * (pulse_ + hold_);
  const std::int64_t pzt_cycle = rest_ + 2 * hold_;
  const std::int64_t total = params.repeats * (motor_cycle + pzt_cycle);
  if (total > kMaxPlanSamples) {
    bad("the plan would be " + std::to_string(total) + " samples (" +
        number(static_cast<double>(total) * period_s) + " s); at most " +
        std::to_string(kMaxPlanSamples) + " samples are accepted");
  }
  v_m_.reserve(static_cast<std::size_t>(total));
  v_p_.reserve(static_cast<std::size_t>(total));

  const double am = params.motor_amplitude_v;
  const double ap = params.pzt_amplitude_v;
  if (!params.prbs) {
    for (int r = 0; r < params.repeats; ++r) {
      add(Mv::kMotor, SegmentKind::kRest, r, rest_, 0.0);
      add(Mv::kMotor, SegmentKind::kStep, r, pulse_, am);
      add(Mv::kMotor, SegmentKind::kHold, r, hold_, 0.0);
      add(Mv::kMotor, SegmentKind::kReturn, r, pulse_, -am);
      add(Mv::kMotor, SegmentKind::kHold, r, hold_, 0.0);
    }
    for (int r = 0; r < params.repeats; ++r) {
      add(Mv::kPzt, SegmentKind::kRest, r, rest_, 0.0);
      add(Mv::kPzt, SegmentKind::kStep, r, hold_, ap);
      add(Mv::kPzt, SegmentKind::kReturn, r, hold_, 0.0);
    }
  } else {
    add_prbs_motor(params.repeats);
    add_prbs_pzt(params.repeats);
  }
}

void StepTestPlan::add(Mv mv, SegmentKind kind, int repeat, std::int64_t n, double level) {
  const std::int64_t begin = length();
  const double vm = mv == Mv::kMotor ? level : 0.0;
  const double vp = mv == Mv::kPzt ? level : 0.0;
  v_m_.insert(v_m_.end(), static_cast<std::size_t>(n), vm);
  v_p_.insert(v_p_.end(), static_cast<std::size_t>(n), vp);
  segments_.push_back(PlanSegment{mv, kind, repeat, begin, begin + n, level});
}

// The motor PRBS moves the angle only by whole +/- pulse pairs of equal width, so the arm
// alternates between its rest angle and one pulse away: a zero-mean PRBS on an integrator would
// random-walk (the notes saw 67 deg) where this stays within one pulse of travel.
void StepTestPlan::add_prbs_motor(int repeat_budget) {
  const std::int64_t budget =
      static_cast<std::int64_t>(repeat_budget) * (rest_ + 2 * (pulse_ + hold_)) - rest_ - hold_;
  add(Mv::kMotor, SegmentKind::kRest, 0, rest_, 0.0);
  std::mt19937_64 rng(params_.prbs_seed);
  const std::int64_t min_width = (pulse_ + 1) / 2;
  const double a = params_.motor_amplitude_v;
  const std::int64_t begin = length();
  std::int64_t used = 0;
  for (;;) {
    const std::int64_t w = draw(rng, min_width, pulse_);
    const std::int64_t g1 = draw(rng, 1, kMaxGapBits) * bit_;
    const std::int64_t g2 = draw(rng, 1, kMaxGapBits) * bit_;
    if (used + 2 * w + g1 + g2 > budget) break;
    for (const double level : {a, -a}) {
      v_m_.insert(v_m_.end(), static_cast<std::size_t>(w), level);
      v_p_.insert(v_p_.end(), static_cast<std::size_t>(w), 0.0);
      const std::int64_t g = level > 0.0 ? g1 : g2;
      v_m_.insert(v_m_.end(), static_cast<std::size_t>(g), 0.0);
      v_p_.insert(v_p_.end(), static_cast<std::size_t>(g), 0.0);
    }
    used += 2 * w + g1 + g2;
  }
  // Pad to the budget so the PRBS plan is as long as the step plan it replaces.
  v_m_.insert(v_m_.end(), static_cast<std::size_t>(budget - used), 0.0);
  v_p_.insert(v_p_.end(), static_cast<std::size_t>(budget - used), 0.0);
  segments_.push_back(PlanSegment{Mv::kMotor, SegmentKind::kPrbs, 0, begin, length(), a});
  add(Mv::kMotor, SegmentKind::kHold, 0, hold_, 0.0);
}

void StepTestPlan::add_prbs_pzt(int repeat_budget) {
  const std::int64_t budget =
      static_cast<std::int64_t>(repeat_budget) * (rest_ + 2 * hold_) - rest_ - hold_;
  add(Mv::kPzt, SegmentKind::kRest, 0, rest_, 0.0);
  // A different stream from the motor's, still determined by the one seed.
  std::mt19937_64 rng(params_.prbs_seed ^ 0x9E3779B97F4A7C15ull);
  const double a = params_.pzt_amplitude_v;
  const std::int64_t begin = length();
  for (std::int64_t used = 0; used < budget; used += bit_) {
    const std::int64_t n = std::min(bit_, budget - used);
    const double level = (rng() >> 63) != 0 ? a : -a;
    v_m_.insert(v_m_.end(), static_cast<std::size_t>(n), 0.0);
    v_p_.insert(v_p_.end(), static_cast<std::size_t>(n), level);
  }
  segments_.push_back(PlanSegment{Mv::kPzt, SegmentKind::kPrbs, 0, begin, length(), a});
  add(Mv::kPzt, SegmentKind::kHold, 0, hold_, 0.0);
}

PlanOutputs StepTestPlan::at(std::int64_t i) const noexcept {
  if (i < 0 || i >= length()) return PlanOutputs{};
  const auto k = static_cast<std::size_t>(i);
  return PlanOutputs{v_m_[k], v_p_[k]};
}

PlayerStatus PlanPlayer::step(double theta_rad, PlanOutputs& out) noexcept {
  out = PlanOutputs{};
  if (status_ != PlayerStatus::kRunning) return status_;
  if (!std::isfinite(theta_rad)) {
    status_ = PlayerStatus::kAbort;
    reason_ = AbortReason::kNonFiniteAngle;
    abort_theta_ = theta_rad;
    return status_;
  }
  if (std::abs(theta_rad) > plan_->params().travel_limit_rad) {
    status_ = PlayerStatus::kAbort;
    reason_ = AbortReason::kTravelLimit;
    abort_theta_ = theta_rad;
    return status_;
  }
  if (next_ >= plan_->length()) {
    status_ = PlayerStatus::kDone;
    return status_;
  }
  out = plan_->at(next_);
  ++next_;
  return status_;
}

void PlanPlayer::abort() noexcept {
  if (status_ == PlayerStatus::kAbort) return;
  status_ = PlayerStatus::kAbort;
  reason_ = AbortReason::kRequested;
}

void PlanPlayer::reset() noexcept {
  next_ = 0;
  status_ = PlayerStatus::kRunning;
  reason_ = AbortReason::kNone;
  abort_theta_ = 0.0;
}

}  // namespace flexctl::identification
