#include "flexctl/app/simulate.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <numbers>
#include <stdexcept>

#include "flexctl/app/rig.hpp"
#include "flexctl/app/setup.hpp"
#include "flexctl/hal/sim_daq.hpp"
#include "flexctl/mpc/units.hpp"
#include "flexctl/runtime/scheme_law.hpp"
#include "flexctl/runtime/supervisor.hpp"
#include "flexctl/runtime/telemetry.hpp"

namespace flexctl::app {

namespace {}  // namespace

SimulationResult simulate(const config::Config& cfg, const hal::BeamModel& plant,
                          const mpc::PlantStepModels& models, mpc::SchemeKind kind,
                          double duration_s, const ProgressFn& progress,
                          const std::string& telemetry_csv, mpc::RealizationCache* realizations,
                          Recording keep) {
  if (!(duration_s > 0.0) || !std::isfinite(duration_s)) {
    throw std::invalid_argument("duration must be a positive number of seconds, got " +
                                std::to_string(duration_s));
  }
  const double ts = period_s(cfg);
  std::unique_ptr<mpc::Scheme> scheme = build_scheme(cfg, kind, models, realizations);
  runtime::SchemeLaw law(*scheme);
  hal::SimDaq daq(plant, cfg.amplifiers, cfg.daq, cfg.sim, ts);
  const SimTruthProbe truth(daq);
  const auto n_samples = static_cast<std::uint64_t>(std::llround(duration_s / ts));

  std::unique_ptr<runtime::TelemetryWriter> telemetry;
  if (!telemetry_csv.empty()) {
    // The ring holds the whole run, so stepped time can outpace the writer without a drop.
    config::TelemetryParams tp = cfg.telemetry;
    tp.ring_capacity = static_cast<int>(std::max<std::uint64_t>(
        n_samples + 2, static_cast<std::uint64_t>(cfg.telemetry.ring_capacity)));
    runtime::TelemetryInfo info;
    info.title = "flexctl simulate " + std::string(mpc::to_string(kind)) + " (sim, stepped time)";
    info.period_s = ts;
    info.theta_is_truth = true;
    info.law_status_names = law.status_names();
    info.config_summary = "preset " + cfg.preset + ", rig " + cfg.rig_name + ", setpoint " +
                          std::to_string(cfg.motion.setpoint_deg) + " deg, substep " +
                          std::to_string(cfg.sim.substep_ms) + " ms";
    telemetry = std::make_unique<runtime::TelemetryWriter>(telemetry_csv, tp, info);
  }
  const runtime::CycleOptions options{
      .truth = &truth, .setpoint_deg = cfg.motion.setpoint_deg, .sink = telemetry.get()};
  runtime::ControlCycle cycle(daq, law, cfg.supervisor, cfg.loop.overrun_burst,
                              runtime::sensor_context(cfg), options);
  cycle.request_arm();

  SimulationResult r;
  r.scheme = kind;
  const auto substeps =
      static_cast<std::size_t>(std::llround(cfg.loop.period_ms / cfg.sim.substep_ms));
  const std::size_t n_truth = static_cast<std::size_t>(n_samples) * substeps + 1;
  r.trace.dt_s = cfg.sim.substep_ms * 1e-3;
  if (keep.trace) r.trace.reserve(n_truth);
  if (keep.samples) r.samples.reserve(static_cast<std::size_t>(n_samples) + 1);
  MetricsAccumulator metrics(r.trace.dt_s, cfg.motion.setpoint_deg, n_truth);
  auto record_truth = [&](double t, double theta_rad, double tip_m, double vm, double vp) {
    const double theta_deg = theta_rad * mpc::kRadToDeg;
    const double tip_mm = tip_m * 1e3;
    metrics.push(t, theta_deg, tip_mm, vm, vp);
    if (keep.trace) r.trace.push(t, theta_deg, tip_mm, vm, vp);
  };

  mpc::Vec2 held{0.0, 0.0};  // outputs applied over the period the plant just advanced through
  const std::uint64_t progress_every = std::max<std::uint64_t>(1, n_samples / 50);
  for (std::uint64_t k = 0; k <= n_samples; ++k) {
    const runtime::CycleRecord& rec =
        cycle.step(runtime::CycleInput{k, static_cast<double>(k) * ts, 0.0, false, 0});
    if (k == 0) {
      const hal::PlantTruth t0 = daq.truth();
      record_truth(t0.t_s, t0.theta_rad, t0.tip_m, 0.0, 0.0);
    } else {
      for (const hal::PlantTruth& s : daq.substeps()) {
        record_truth(s.t_s, s.theta_rad, s.tip_m, held[0], held[1]);
      }
    }
    held = rec.u_applied;
    if (keep.samples) r.samples.push_back(rec);
    if (rec.controlled) {
      ++r.dmc_status_counts[rec.law_status];
      r.max_qp_iterations = std::max(r.max_qp_iterations, rec.law_iterations);
    }
    if (cycle.faulted()) {
      r.faulted = true;
      r.fault = std::string(to_string(rec.fault)) + " at t = " + std::to_string(rec.t_s) + " s";
      break;
    }
    if (progress && k % progress_every == 0) progress(rec.t_s, duration_s);
  }
  if (progress) progress(duration_s, duration_s);
  if (telemetry) {
    telemetry->close();
    r.telemetry_dropped = telemetry->stats().dropped;
  }
  r.metrics = metrics.finish();
  return r;
}

namespace {

void check_stream(std::ofstream& f, const std::string& path) {
  f.flush();
  if (!f) throw std::runtime_error("cannot write " + path);
}

}  // namespace

void write_trace_csv(const std::string& path, const SimulationResult& r) {
  std::ofstream f(path);
  if (!f) throw std::runtime_error("cannot open " + path + " for writing");
  f << "# flexctl simulate plant truth on the sub-step grid, scheme " << mpc::to_string(r.scheme)
    << "\n# units: t_s [s], theta_deg [deg], tip_mm [mm], v_m_v [V], v_p_v [V]\n"
    << "t_s,theta_deg,tip_mm,v_m_v,v_p_v\n";
  char line[256];
  const TruthTrace& t = r.trace;
  for (std::size_t i = 0; i < t.t_s.size(); ++i) {
    std::snprintf(line, sizeof line, "%.4f,%.9g,%.9g,%.9g,%.9g\n", t.t_s[i], t.theta_deg[i],
                  t.tip_mm[i], t.v_m_v[i], t.v_p_v[i]);
    f << line;
  }
  check_stream(f, path);
}

}  // namespace flexctl::app
