#include "flexctl/app/identify.hpp"

#include <spdlog/fmt/fmt.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <numbers>
#include <stdexcept>

#include "flexctl/app/setup.hpp"
#include "flexctl/mpc/units.hpp"
#include "flexctl/version.hpp"

namespace flexctl::app {

namespace {

const char* kCvName[2] = {"V_theta", "vibration"};
const char* kMvName[2] = {"v_m", "v_p"};

}  // namespace

identification::PlanParams plan_params(const config::Config& cfg) {
  const config::IdentificationParams& c = cfg.identification;
  identification::PlanParams p;
  p.motor_amplitude_v = c.motor_amplitude_v;
  p.pzt_amplitude_v = c.pzt_amplitude_v;
  p.motor_pulse_s = c.motor_pulse_s;
  p.hold_s = c.hold_s;
  p.rest_s = c.rest_s;
  p.repeats = c.repeats;
  p.travel_limit_rad = c.travel_limit_deg / mpc::kRadToDeg;
  p.prbs = c.prbs;
  p.motor_limit_v = cfg.amplifiers.motor.limit_v;
  p.pzt_limit_v = cfg.amplifiers.pzt.limit_v;
  return p;
}

identification::EstimateOptions estimate_options(const config::Config& cfg,
                                                 const identification::StepTestPlan& plan) {
  identification::EstimateOptions o;
  o.model_length = model_length_samples(cfg);
  try {
    config::check_model_length(o.model_length, fmt::format("controller.model_length_s ({:g} s)",
                                                           cfg.controller.model_length_s));
  } catch (const config::ConfigError& e) {
    throw std::invalid_argument(e.what());
  }
  if (o.model_length > plan.hold_samples()) {
    throw std::invalid_argument(fmt::format(
        "controller.model_length_s ({:g} s = {} samples) must be <= identification.hold_s ({:g} "
        "s = {} samples): each step response is observed for one hold",
        cfg.controller.model_length_s, o.model_length, cfg.identification.hold_s,
        plan.hold_samples()));
  }
  o.adc_step_v = {hal::code_step_v(cfg.daq, cfg.daq.theta_in),
                  hal::code_step_v(cfg.daq, cfg.daq.strain_in)};
  return o;
}

// ---- PlanLaw ------------------------------------------------------------------------------------

PlanLaw::PlanLaw(const identification::StepTestPlan& plan, identification::Recording& recording,
                 double theta_gain_v_per_rad)
    : plan_(&plan), recording_(&recording), player_(plan), k_theta_(theta_gain_v_per_rad) {
  if (recording.capacity() < plan.length()) {
    throw std::invalid_argument("identification recording holds " +
                                std::to_string(recording.capacity()) + " samples, the plan has " +
                                std::to_string(plan.length()));
  }
  if (!(std::isfinite(k_theta_) && k_theta_ > 0.0)) {
    throw std::invalid_argument(
        "plant.potentiometer.gain_v_per_rad must be > 0 for the travel limit");
  }
}

void PlanLaw::reset(const mpc::Vec2& /*y*/, const mpc::Vec2& /*u_held*/) noexcept {
  player_.reset();
  recording_->clear();
  record_ = false;
}

namespace {
// LawOutcome::status of the plan law: playing a sample of the plan, or past its end (0 V).
constexpr std::uint8_t kPlaying = 0;
constexpr std::uint8_t kPlanDone = 1;
constexpr std::array<std::string_view, 2> kPlanStatusNames = {"plan", "plan_done"};
}  // namespace

runtime::LawOutcome PlanLaw::update(const mpc::Vec2& y, mpc::Vec2& u) noexcept {
  y_ = y;
  identification::PlanOutputs out;
  const identification::PlayerStatus s = player_.step(y[0] / k_theta_, out);
  record_ = s == identification::PlayerStatus::kRunning;
  u = {out.v_m_v, out.v_p_v};
  return {.status = record_ ? kPlaying : kPlanDone, .fault = abort_fault()};
}

void PlanLaw::commit(const mpc::Vec2& u_applied) noexcept {
  if (!record_) return;
  // Sized for the whole plan at construction: push cannot fail while the plan plays.
  (void)recording_->push(y_[0], y_[1], u_applied[0], u_applied[1]);
  record_ = false;
}

std::span<const std::string_view> PlanLaw::status_names() const noexcept {
  return kPlanStatusNames;
}

runtime::FaultInfo PlanLaw::abort_fault() const noexcept {
  using identification::AbortReason;
  switch (player_.abort_reason()) {
    case AbortReason::kTravelLimit:
      return {.fault = runtime::Fault::kTravelLimit,
              .channel = runtime::InputChannel::kTheta,
              .value = player_.abort_theta_rad() * mpc::kRadToDeg,
              .limit = plan_->params().travel_limit_rad * mpc::kRadToDeg};
    case AbortReason::kNonFiniteAngle:
      return {.fault = runtime::Fault::kNonFiniteInput,
              .channel = runtime::InputChannel::kTheta,
              .value = player_.abort_theta_rad()};
    case AbortReason::kNone:
    case AbortReason::kRequested:
      break;
  }
  return {};
}

// ---- IdentificationRun
// ----------------------------------------------------------------------------

namespace {

identification::StepTestPlan make_plan(const config::Config& cfg) {
  try {
    return identification::StepTestPlan(plan_params(cfg), period_s(cfg));
  } catch (const std::invalid_argument& e) {
    // The plan names its own setting (motor_amplitude_v, hold_s, ...): say where it comes from.
    throw std::invalid_argument(std::string("identification.") + e.what());
  }
}

/// The plan's samples plus the loop's stop sample, which disarms and writes 0 V (the plan has
/// already ended at 0 V, so nothing the estimation needs is lost).
runtime::RunOptions with_cycles(runtime::RunOptions o, std::int64_t plan_samples) {
  o.cycles = static_cast<std::uint64_t>(plan_samples) + 1;
  return o;
}

}  // namespace

void check_identification(const config::Config& cfg) {
  const identification::StepTestPlan plan = make_plan(cfg);
  (void)estimate_options(cfg, plan);
}

IdentificationRun::IdentificationRun(const config::Config& cfg, hal::Daq& daq,
                                     runtime::RunOptions options,
                                     const std::filesystem::path& out_dir)
    : plan_(make_plan(cfg)),
      est_(estimate_options(cfg, plan_)),
      rec_(plan_.length()),
      law_(plan_, rec_, cfg.plant.potentiometer.gain_v_per_rad),
      loop_(daq, law_, cfg.loop, cfg.supervisor, cfg.telemetry, out_dir,
            with_cycles(std::move(options), plan_.length())) {}

void IdentificationRun::start() {
  loop_.arm();
  loop_.start();
}

bool IdentificationRun::complete() const noexcept {
  return !loop_.running() && loop_.stats().exit == runtime::LoopExit::kDurationElapsed &&
         rec_.size() == plan_.length();
}

std::string describe_sample(const identification::StepTestPlan& plan, std::int64_t i) {
  const int repeats = plan.params().repeats;
  for (const identification::PlanSegment& s : plan.segments()) {
    if (i >= s.begin && i < s.end) {
      if (s.kind == identification::SegmentKind::kPrbs) {
        return fmt::format("{} prbs", identification::to_string(s.mv));
      }
      return fmt::format("{} {} {}/{}", identification::to_string(s.mv),
                         identification::to_string(s.kind), s.repeat + 1,
                         plan.params().prbs ? 1 : repeats);
    }
  }
  return "end";
}

identification::Identification estimate_run(const IdentificationRun& run) {
  if (!run.complete()) {
    throw identification::EstimationError(fmt::format(
        "the plan did not play to its end ({} of {} samples recorded): nothing to estimate",
        run.recording().size(), run.plan().length()));
  }
  identification::Identification id =
      identification::estimate(run.plan(), run.recording(), run.options());
  for (int cv = 0; cv < 2; ++cv) {
    for (int mv = 0; mv < 2; ++mv) {
      const auto c = static_cast<std::size_t>(cv);
      const auto m = static_cast<std::size_t>(mv);
      const bool expected = cv == 0 && mv == 0;
      if (id.models.pair[c][m].integrating() != expected) {
        const identification::PairReport& p = id.report.pair[c][m];
        throw identification::EstimationError(fmt::format(
            "{} <- {} came out {} (slope {:.3g} +- {:.3g} per sample), but the joint angle "
            "integrates v_m and nothing else: check the wiring and the sensors, then identify "
            "again",
            kCvName[c], kMvName[m], expected ? "self-regulating" : "integrating", p.tested_slope,
            p.tested_slope_standard_error));
      }
    }
  }
  return id;
}

config::ModelMetadata model_metadata(const config::Config& cfg, const std::string& backend,
                                     const identification::IdentificationReport& r) {
  config::Config as_run = cfg;
  as_run.daq.backend = backend;
  config::ModelMetadata md;
  md.provenance = config::provenance_of(as_run);
  md.git_revision = kGitRevision;
  md.samples = r.samples;
  md.noise_v = r.noise_v;
  for (std::size_t cv = 0; cv < 2; ++cv) {
    for (std::size_t mv = 0; mv < 2; ++mv) {
      md.fit_quality[cv][mv] = r.pair[cv][mv].normalised_residual;
      md.suggested_horizon[cv][mv] = r.pair[cv][mv].suggested_horizon;
    }
  }
  return md;
}

std::string format_identification(const identification::Identification& id,
                                  const config::Config& cfg) {
  const identification::IdentificationReport& r = id.report;
  std::string s = fmt::format(
      "identified {} pairs at Ts {:g} ms from {} samples ({:.0f} s), model length {} samples\n", 4,
      r.ts_s * 1e3, r.samples, static_cast<double>(r.samples) * r.ts_s, r.model_length);
  s += fmt::format("{:<22} {:>13} {:>24} {:>11} {:>10} {:>10} {:>11} {:>6}\n", "pair", "kind",
                   "gain / slope", "settle95 s", "horizon", "norm.res", "res/noise", "snr");
  for (std::size_t cv = 0; cv < 2; ++cv) {
    for (std::size_t mv = 0; mv < 2; ++mv) {
      const identification::PairReport& p = r.pair[cv][mv];
      const std::string pair = fmt::format("{} <- {}", kCvName[cv], kMvName[mv]);
      const std::string kind = p.integrating ? "integrating" : "self-reg.";
      const std::string gain = p.integrating ? fmt::format("slope {:.4g} V/V/sample", p.slope)
                                             : fmt::format("gain {:.4g} V/V", p.gain);
      // An integrating pair never settles; its settling time is that of its lag (PairReport).
      const std::string settle = p.integrating ? fmt::format("(lag {:.2f})", p.settling_time_s)
                                               : fmt::format("{:.2f}", p.settling_time_s);
      s += fmt::format("{:<22} {:>13} {:>24} {:>11} {:>10} {:>10.3g} {:>11.3g} {:>6.1f}{}\n", pair,
                       kind, gain, settle, p.suggested_horizon, p.normalised_residual,
                       p.residual_to_noise, p.snr, p.significant ? "" : "  below the noise");
    }
  }
  s += fmt::format("noise: V_theta {:.3g} mV rms, vibration {:.3g} mV rms\n", r.noise_v[0] * 1e3,
                   r.noise_v[1] * 1e3);
  s += fmt::format(
      "suggested prediction horizon [samples]: theta {} (lag of V_theta <- v_m), vibration {} "
      "(95 % settling of vibration <- v_p); configured {} / {}\n",
      r.pair[0][0].suggested_horizon, r.pair[1][1].suggested_horizon,
      cfg.controller.prediction_horizon.theta, cfg.controller.prediction_horizon.vibration);
  for (std::size_t mv = 0; mv < 2; ++mv) {
    const identification::BlockReport& b = r.block[mv];
    if (b.repeats_used < b.repeats_total) {
      s += fmt::format("{} block: {} of {} repeats settled and were averaged\n", kMvName[mv],
                       b.repeats_used, b.repeats_total);
    }
  }
  return s;
}

void write_step_models_csv(const std::filesystem::path& file, const mpc::PlantStepModels& m,
                           const std::string& title) {
  std::ofstream out(file);
  if (!out) throw std::runtime_error("cannot open " + file.string() + " for writing");
  out << "# " << title << "\n# ts_s=" << m.ts_s
      << "\n# units: t_s [s], responses [sensor V per actuator V]\n"
      << "t_s,v_theta_per_v_m,v_vib_per_v_m,v_theta_per_v_p,v_vib_per_v_p\n";
  out.precision(12);
  const Eigen::Index n = m.pair[0][0].length();
  for (Eigen::Index k = 0; k <= n; ++k) {
    out << static_cast<double>(k) * m.ts_s << ',' << m.pair[0][0].a(k) << ',' << m.pair[1][0].a(k)
        << ',' << m.pair[0][1].a(k) << ',' << m.pair[1][1].a(k) << '\n';
  }
  out.flush();
  if (!out) throw std::runtime_error("writing " + file.string() + " failed");
}

}  // namespace flexctl::app
