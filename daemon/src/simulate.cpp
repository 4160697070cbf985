#include "flexctl/daemon/simulate.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <numbers>
#include <stdexcept>

#include "flexctl/daemon/setup.hpp"
#include "flexctl/daemon/version.hpp"
#include "flexctl/hal/sim_daq.hpp"

namespace flexctl::daemon {

namespace {
constexpr double kRadToDeg = 180.0 / std::numbers::pi;
}  // namespace

SimulationResult simulate(const config::Config& cfg, const hal::BeamModel& plant,
                          const mpc::PlantStepModels& models, mpc::SchemeKind kind,
                          double duration_s, const ProgressFn& progress) {
  if (!(duration_s > 0.0) || !std::isfinite(duration_s)) {
    throw std::invalid_argument("duration must be a positive number of seconds, got " +
                                std::to_string(duration_s));
  }
  const double ts = period_s(cfg);
  std::unique_ptr<mpc::Scheme> scheme = build_scheme(cfg, kind, models);
  hal::SimDaq daq(plant, cfg.amplifiers, cfg.daq, cfg.sim, ts);

  SimulationResult r;
  r.scheme = kind;
  const auto n_samples = static_cast<std::uint64_t>(std::llround(duration_s / ts));
  const auto substeps = static_cast<std::size_t>(std::llround(cfg.loop.period_ms / cfg.sim.substep_ms));
  r.trace.dt_s = cfg.sim.substep_ms * 1e-3;
  r.trace.reserve(static_cast<std::size_t>(n_samples) * substeps + 1);
  r.samples.reserve(static_cast<std::size_t>(n_samples) + 1);

  hal::DaqOutputs applied{};
  const std::uint64_t progress_every = std::max<std::uint64_t>(1, n_samples / 50);
  for (std::uint64_t k = 0; k <= n_samples; ++k) {
    SampleRecord rec;
    rec.sample = k;
    rec.t_s = static_cast<double>(k) * ts;
    rec.read_status = daq.read(rec.y);
    if (k == 0) {
      const hal::PlantTruth t0 = daq.truth();
      r.trace.push(t0.t_s, t0.theta_rad * kRadToDeg, t0.tip_m * 1e3, 0.0, 0.0);
    } else {
      for (const hal::PlantTruth& s : daq.substeps()) {
        r.trace.push(s.t_s, s.theta_rad * kRadToDeg, s.tip_m * 1e3, applied.v_m_v, applied.v_p_v);
      }
    }
    const hal::PlantTruth now = daq.truth();
    rec.theta_deg = now.theta_rad * kRadToDeg;
    rec.tip_mm = now.tip_m * 1e3;
    if (k == n_samples) {
      r.samples.push_back(rec);
      break;
    }
    if (rec.read_status != hal::IoStatus::kOk && rec.read_status != hal::IoStatus::kSaturated) {
      daq.make_safe();
      r.faulted = true;
      r.fault = "DAQ read " + std::string(hal::to_string(rec.read_status)) + " at t = " +
                std::to_string(rec.t_s) + " s";
      r.samples.push_back(rec);
      break;
    }
    const mpc::Vec2 y{rec.y.v_theta_v, rec.y.v_vib_v};
    if (k == 0) scheme->reset(y, {0.0, 0.0});
    mpc::Vec2 u{};
    rec.dmc_status = scheme->update(y, u);
    ++r.dmc_status_counts[static_cast<std::size_t>(rec.dmc_status)];
    rec.u_cmd = {u[0], u[1]};
    rec.write_status = daq.write(rec.u_cmd, applied);
    scheme->commit({applied.v_m_v, applied.v_p_v});
    rec.u = applied;
    r.samples.push_back(rec);
    if (rec.write_status != hal::IoStatus::kOk && rec.write_status != hal::IoStatus::kSaturated) {
      daq.make_safe();
      r.faulted = true;
      r.fault = "DAQ write " + std::string(hal::to_string(rec.write_status)) + " at t = " +
                std::to_string(rec.t_s) + " s";
      break;
    }
    if (progress && k % progress_every == 0) progress(rec.t_s, duration_s);
  }
  if (progress) progress(duration_s, duration_s);
  r.metrics = compute_metrics(r.trace, cfg.motion.setpoint_deg);
  return r;
}

namespace {

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

void check_stream(std::ofstream& f, const std::string& path) {
  f.flush();
  if (!f) throw std::runtime_error("cannot write " + path);
}

}  // namespace

void write_telemetry_csv(const std::string& path, const SimulationResult& r,
                         const config::Config& cfg) {
  std::ofstream f(path);
  if (!f) throw std::runtime_error("cannot open " + path + " for writing");
  f << "# flexctl simulate telemetry\n"
    << "# scheme: " << mpc::to_string(r.scheme) << "\n"
    << "# preset: " << cfg.preset << "  rig: " << cfg.rig_name << "\n"
    << "# period_ms: " << cfg.loop.period_ms << "  substep_ms: " << cfg.sim.substep_ms
    << "  setpoint_deg: " << cfg.motion.setpoint_deg << "\n"
    << "# git_revision: " << kGitRevision << "  flexctl " << kVersion << "\n"
    << "# start_time: " << utc_now() << " (stepped time, faster than real time)\n"
    << "# units: t_s [s], theta_deg [deg] (true), tip_mm [mm] (true elastic w(L)), "
       "v_theta_v and v_oc_v [V] (measured), v_m_v and v_p_v [V] (applied at the actuator), "
       "v_m_cmd_v and v_p_cmd_v [V] (commanded)\n";
  if (r.faulted) f << "# fault: " << r.fault << "\n";
  f << "sample,t_s,theta_deg,tip_mm,v_theta_v,v_oc_v,v_m_v,v_p_v,status,v_m_cmd_v,v_p_cmd_v,"
       "read_status,write_status\n";
  char line[512];
  for (const SampleRecord& s : r.samples) {
    std::snprintf(line, sizeof line, "%llu,%.4f,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%s,%.9g,%.9g,%s,%s\n",
                  static_cast<unsigned long long>(s.sample), s.t_s, s.theta_deg, s.tip_mm,
                  s.y.v_theta_v, s.y.v_vib_v, s.u.v_m_v, s.u.v_p_v,
                  std::string(mpc::to_string(s.dmc_status)).c_str(), s.u_cmd.v_m_v,
                  s.u_cmd.v_p_v, std::string(hal::to_string(s.read_status)).c_str(),
                  std::string(hal::to_string(s.write_status)).c_str());
    f << line;
  }
  check_stream(f, path);
}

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

}  // namespace flexctl::daemon
