// Scheme update and whole-run benchmarks (issues 4 and 5). All on the exact step models
// (Nm = 3000):
// - BM_SchemeUpdate/<scheme>/<preset> times one update + commit: paper-simulation; lab-rig with
//   controller.constraints.enabled = false (the unconstrained law, as measured before issue 5);
//   lab-rig-constrained, the preset as shipped (constraints on). The synthetic measurement never
//   follows the 45 deg setpoint, so the outputs drift into the amplifier limits; the counter
//   `constrained` is the fraction of updates that took the constrained path.
// - BM_SchemeSequence/<scheme>/<lab-rig | lab-rig-constrained | lab-rig-soft> replays 10,000
//   samples (100 s) recorded in closed loop on the simulated rig (plant, 16-bit DAQ, noise) with
//   that scheme and preset (lab-rig-soft: a 0.05 V soft vibration limit that binds, to time the
//   QP with slacks; the shipped 9 V limit never binds in this sequence): setpoint 45 deg, then 20
//   deg at 25 s, 70 deg at 50 s and 45 deg at 75 s, with a 0.5 V motor disturbance from 60 s. Each
//   replay feeds the recorded measurements and commits the recorded applied outputs, so every
//   replay takes the same path. Counters: median_us and worst_us of the per-sample update + commit
//   time, each sample's time the fastest over the replays (robust to preemption on a shared
//   machine; clock-read overhead subtracted), worst_raw_us the slowest single sample seen,
//   max_qp_iter (most QP iterations of one sample), and the samples that ended constrained or at
//   the iteration limit.
// - BM_Simulate/<scheme> a 20 s stepped run of paper-simulation.
// - BM_SimulateAll/<preset> what `flexctl simulate --scheme all` computes after the config: the
//   exact step models, then the five schemes' 20 s runs sharing one RealizationCache, on one
//   thread (the command spreads the runs over two workers). Repetitions report the median, and
//   `x_plant` is that time over the raw plant cost of the same 100 s (BM_PlantBaseline/<preset>:
//   the 100,000 SimPlant 1 ms sub-steps alone, inputs held), measured in the same run.

#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "bench_clock.hpp"
#include "bench_setup.hpp"
#include "flexctl/app/setup.hpp"
#include "flexctl/app/simulate.hpp"
#include "flexctl/config/config.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "flexctl/hal/sim_daq.hpp"
#include "flexctl/hal/sim_plant.hpp"

namespace {

using flexctl::mpc::SchemeKind;

constexpr SchemeKind kSchemes[] = {SchemeKind::kNC, SchemeKind::kMC, SchemeKind::kPC,
                                   SchemeKind::kMP, SchemeKind::kMIMO};

using flexctl::bench::Setup;
using flexctl::bench::setup_of;

void scheme_update(benchmark::State& state, SchemeKind kind, std::string preset) {
  const Setup& s = setup_of(preset);
  auto scheme = flexctl::app::build_scheme(s.cfg, kind, s.models);
  scheme->reset({0.0, 0.0}, {0.0, 0.0});
  flexctl::mpc::Vec2 u{};
  std::uint64_t i = 0;
  std::uint64_t constrained = 0;
  for (auto _ : state) {
    // A measurement that changes every sample, so no branch is skipped on du == 0.
    const flexctl::mpc::Vec2 y{1e-4 * static_cast<double>(i % 97),
                               1e-5 * static_cast<double>(i % 13)};
    const flexctl::mpc::DmcStatus status = scheme->update(y, u);
    benchmark::DoNotOptimize(status);
    constrained += status == flexctl::mpc::DmcStatus::kConstrained ? 1 : 0;
    scheme->commit(u);
    benchmark::DoNotOptimize(u);
    ++i;
  }
  state.counters["constrained"] =
      benchmark::Counter(static_cast<double>(constrained), benchmark::Counter::kAvgIterations);
}

/// One recorded closed-loop sample: what the scheme measured and what the actuators applied.
struct Recorded {
  flexctl::mpc::Vec2 y, u_applied;
  double theta_sp_v;
};

constexpr int kSequenceSamples = 10'000;

/// The closed-loop run the sequence benchmark replays (see the file comment).
std::vector<Recorded> record_sequence(const Setup& s, SchemeKind kind) {
  flexctl::config::Config cfg = s.cfg;
  cfg.sim.motor_disturbance_v = 0.5;
  cfg.sim.motor_disturbance_start_s = 60.0;
  const double ts = flexctl::app::period_s(cfg);
  auto scheme = flexctl::app::build_scheme(cfg, kind, s.models);
  flexctl::hal::SimDaq daq(*s.plant, cfg.amplifiers, cfg.daq, cfg.sim, ts);
  const double v_per_deg = flexctl::app::theta_setpoint_v(cfg) / cfg.motion.setpoint_deg;
  std::vector<Recorded> seq;
  seq.reserve(kSequenceSamples);
  flexctl::hal::DaqInputs in;
  flexctl::mpc::Vec2 u{};
  for (int k = 0; k < kSequenceSamples; ++k) {
    const double t = k * ts;
    const double sp_deg = t < 25.0 ? 45.0 : t < 50.0 ? 20.0 : t < 75.0 ? 70.0 : 45.0;
    scheme->set_setpoint(sp_deg * v_per_deg);
    (void)daq.read(in);
    Recorded r{.y = {in.v_theta_v, in.v_vib_v}, .u_applied = {}, .theta_sp_v = sp_deg * v_per_deg};
    if (k == 0) scheme->reset(r.y, {0.0, 0.0});
    (void)scheme->update(r.y, u);
    flexctl::hal::DaqOutputs applied;
    (void)daq.write({.v_m_v = u[0], .v_p_v = u[1]}, applied);
    r.u_applied = {applied.v_m_v, applied.v_p_v};
    scheme->commit(r.u_applied);
    seq.push_back(r);
  }
  return seq;
}

void scheme_sequence(benchmark::State& state, SchemeKind kind, std::string preset) {
  const Setup& s = setup_of(preset);
  const std::vector<Recorded> seq = record_sequence(s, kind);
  auto scheme = flexctl::app::build_scheme(s.cfg, kind, s.models);
  using flexctl::bench::Clock;
  const double overhead_s = flexctl::bench::clock_overhead_s();
  std::vector<double> best(seq.size(), 1.0);
  double worst_raw_s = 0.0;
  int max_iter = 0;
  std::int64_t constrained = 0, limit = 0;
  for (auto _ : state) {
    constrained = limit = 0;
    scheme->reset(seq.front().y, {0.0, 0.0});
    flexctl::mpc::Vec2 u{};
    for (std::size_t k = 0; k < seq.size(); ++k) {
      const Recorded& r = seq[k];
      scheme->set_setpoint(r.theta_sp_v);
      const auto t0 = Clock::now();
      const flexctl::mpc::DmcStatus status = scheme->update(r.y, u);
      scheme->commit(r.u_applied);
      const auto t1 = Clock::now();
      benchmark::DoNotOptimize(u);
      const double dt = std::chrono::duration<double>(t1 - t0).count() - overhead_s;
      best[k] = std::min(best[k], dt);
      worst_raw_s = std::max(worst_raw_s, dt);
      max_iter = std::max(max_iter, scheme->last_qp_iterations());
      constrained += status == flexctl::mpc::DmcStatus::kConstrained ? 1 : 0;
      limit += status == flexctl::mpc::DmcStatus::kIterationLimit ? 1 : 0;
    }
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(seq.size()));
  std::vector<double> sorted = best;
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2),
                   sorted.end());
  state.counters["median_us"] = 1e6 * sorted[sorted.size() / 2];
  state.counters["worst_us"] = 1e6 * *std::max_element(best.begin(), best.end());
  state.counters["worst_raw_us"] = 1e6 * worst_raw_s;
  state.counters["max_qp_iter"] = max_iter;
  state.counters["constrained"] = static_cast<double>(constrained);
  state.counters["iter_limit"] = static_cast<double>(limit);
}

void simulate_run(benchmark::State& state, SchemeKind kind) {
  const Setup& s = setup_of("paper-simulation");
  for (auto _ : state) {
    auto r = flexctl::bench::simulate_20s(s, kind);
    benchmark::DoNotOptimize(r.metrics.tip_max_14_15_mm);
  }
  state.counters["x_real_time"] = benchmark::Counter(20.0 * static_cast<double>(state.iterations()),
                                                     benchmark::Counter::kIsRate);
}

constexpr int kAllSubsteps = 5 * 20'000;  // five schemes x 20 s at 1 ms

/// Fastest of 20 passes over kAllSubsteps plant sub-steps [s]: the baseline of x_plant. The
/// fastest pass, so that a preempted pass on the shared machine does not inflate the baseline.
double plant_baseline_s(const Setup& s) {
  static std::map<const Setup*, double> cache;
  if (const auto it = cache.find(&s); it != cache.end()) return it->second;
  double best = 1e9;
  for (int pass = 0; pass < 20; ++pass) {
    flexctl::hal::SimPlant plant(*s.plant, s.cfg.sim);
    const auto t0 = flexctl::bench::Clock::now();
    for (int i = 0; i < kAllSubsteps; ++i) plant.step(1.0, 1.0);
    benchmark::DoNotOptimize(plant.state().data());
    best = std::min(best, std::chrono::duration<double>(flexctl::bench::Clock::now() - t0).count());
  }
  return cache.emplace(&s, best).first->second;
}

void plant_baseline(benchmark::State& state, std::string preset) {
  const Setup& s = setup_of(preset);
  for (auto _ : state) {
    flexctl::hal::SimPlant plant(*s.plant, s.cfg.sim);
    for (int i = 0; i < kAllSubsteps; ++i) plant.step(1.0, 1.0);
    benchmark::DoNotOptimize(plant.state().data());
  }
}

void simulate_all(benchmark::State& state, std::string preset) {
  const Setup& s = setup_of(preset);
  const double baseline_s = plant_baseline_s(s);
  double total_s = 0.0;
  for (auto _ : state) {
    const auto t0 = flexctl::bench::Clock::now();
    const flexctl::mpc::PlantStepModels models = flexctl::app::exact_step_models(
        *s.plant, flexctl::app::period_s(s.cfg), flexctl::app::model_length_samples(s.cfg));
    flexctl::mpc::RealizationCache realizations;
    for (const SchemeKind k : kSchemes) {
      auto r = flexctl::app::simulate(s.cfg, *s.plant, models, k, 20.0, {}, {}, &realizations,
                                      {.samples = false, .trace = false});
      benchmark::DoNotOptimize(r.metrics.tip_max_14_15_mm);
    }
    total_s += std::chrono::duration<double>(flexctl::bench::Clock::now() - t0).count();
  }
  state.counters["x_plant"] = total_s / static_cast<double>(state.iterations()) / baseline_s;
  state.counters["x_real_time"] = benchmark::Counter(
      100.0 * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}

const bool kRegistered = [] {
  for (const char* preset : {"paper-simulation", "lab-rig", "lab-rig-constrained"}) {
    for (const SchemeKind k : kSchemes) {
      const std::string name =
          "BM_SchemeUpdate/" + std::string(flexctl::mpc::to_string(k)) + "/" + preset;
      benchmark::RegisterBenchmark(name.c_str(), scheme_update, k, std::string(preset));
    }
  }
  for (const char* preset : {"lab-rig", "lab-rig-constrained", "lab-rig-soft"}) {
    for (const SchemeKind k : kSchemes) {
      // Five replays: each sample's fastest of five is what median_us and worst_us report.
      const std::string name =
          "BM_SchemeSequence/" + std::string(flexctl::mpc::to_string(k)) + "/" + preset;
      benchmark::RegisterBenchmark(name.c_str(), scheme_sequence, k, std::string(preset))
          ->Iterations(5)
          ->Unit(benchmark::kMillisecond);
    }
  }
  for (const SchemeKind k : kSchemes) {
    const std::string name = "BM_Simulate/" + std::string(flexctl::mpc::to_string(k));
    benchmark::RegisterBenchmark(name.c_str(), simulate_run, k)->Unit(benchmark::kMillisecond);
  }
  for (const char* preset : {"lab-rig-constrained", "paper-simulation"}) {
    benchmark::RegisterBenchmark(("BM_PlantBaseline/" + std::string(preset)).c_str(),
                                 plant_baseline, std::string(preset))
        ->Repetitions(5)
        ->ReportAggregatesOnly(true)
        ->Unit(benchmark::kMillisecond);
    benchmark::RegisterBenchmark(("BM_SimulateAll/" + std::string(preset)).c_str(), simulate_all,
                                 std::string(preset))
        ->Repetitions(5)
        ->ReportAggregatesOnly(true)
        ->Unit(benchmark::kMillisecond);
  }
  return true;
}();

}  // namespace
