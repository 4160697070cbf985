// Scheme update and whole-run benchmarks (issue 4): BM_SchemeUpdate/<scheme>/<preset> times one
// update + commit on the exact step models (Nm = 3000), BM_Simulate/<scheme> a 20 s stepped run.

#include <benchmark/benchmark.h>

#include <map>
#include <memory>
#include <string>

#include "flexctl/config/config.hpp"
#include "flexctl/daemon/setup.hpp"
#include "flexctl/daemon/simulate.hpp"
#include "flexctl/hal/beam_model.hpp"

namespace {

using flexctl::mpc::SchemeKind;

constexpr SchemeKind kSchemes[] = {SchemeKind::kNC, SchemeKind::kMC, SchemeKind::kPC,
                                   SchemeKind::kMP, SchemeKind::kMIMO};

struct Setup {
  flexctl::config::Config cfg;
  std::unique_ptr<flexctl::hal::BeamModel> plant;
  flexctl::mpc::PlantStepModels models;
};

const Setup& setup_of(const std::string& preset) {
  static std::map<std::string, Setup> cache;
  auto it = cache.find(preset);
  if (it == cache.end()) {
    Setup s;
    flexctl::config::LoadRequest req;
    req.preset = preset;
    s.cfg = flexctl::config::load(req);
    s.plant = std::make_unique<flexctl::hal::BeamModel>(s.cfg.plant);
    s.models = flexctl::daemon::exact_step_models(*s.plant, flexctl::daemon::period_s(s.cfg),
                                                  flexctl::daemon::model_length_samples(s.cfg));
    it = cache.emplace(preset, std::move(s)).first;
  }
  return it->second;
}

void scheme_update(benchmark::State& state, SchemeKind kind, std::string preset) {
  const Setup& s = setup_of(preset);
  auto scheme = flexctl::daemon::build_scheme(s.cfg, kind, s.models);
  scheme->reset({0.0, 0.0}, {0.0, 0.0});
  flexctl::mpc::Vec2 u{};
  std::uint64_t i = 0;
  for (auto _ : state) {
    // A measurement that changes every sample, so no branch is skipped on du == 0.
    const flexctl::mpc::Vec2 y{1e-4 * static_cast<double>(i % 97),
                               1e-5 * static_cast<double>(i % 13)};
    benchmark::DoNotOptimize(scheme->update(y, u));
    scheme->commit(u);
    benchmark::DoNotOptimize(u);
    ++i;
  }
}

void simulate_run(benchmark::State& state, SchemeKind kind) {
  const Setup& s = setup_of("paper-simulation");
  for (auto _ : state) {
    auto r = flexctl::daemon::simulate(s.cfg, *s.plant, s.models, kind, 20.0);
    benchmark::DoNotOptimize(r.metrics.tip_max_14_15_mm);
  }
  state.counters["x_real_time"] = benchmark::Counter(20.0 * static_cast<double>(state.iterations()),
                                                     benchmark::Counter::kIsRate);
}

const bool kRegistered = [] {
  for (const char* preset : {"paper-simulation", "lab-rig"}) {
    for (const SchemeKind k : kSchemes) {
      const std::string name =
          "BM_SchemeUpdate/" + std::string(flexctl::mpc::to_string(k)) + "/" + preset;
      benchmark::RegisterBenchmark(name.c_str(), scheme_update, k, std::string(preset));
    }
  }
  for (const SchemeKind k : kSchemes) {
    const std::string name = "BM_Simulate/" + std::string(flexctl::mpc::to_string(k));
    benchmark::RegisterBenchmark(name.c_str(), simulate_run, k)->Unit(benchmark::kMillisecond);
  }
  return true;
}();

}  // namespace
