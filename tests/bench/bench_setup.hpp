#pragma once

// The preset setups the benchmarks share (built once per process), and the 20 s stepped run that
// BM_Simulate times and BM_Sweep takes as its single-thread baseline.

#include <map>
#include <memory>
#include <string>

#include "flexctl/app/setup.hpp"
#include "flexctl/app/simulate.hpp"
#include "flexctl/config/config.hpp"
#include "flexctl/hal/beam_model.hpp"

namespace flexctl::bench {

struct Setup {
  flexctl::config::Config cfg;
  std::unique_ptr<flexctl::hal::BeamModel> plant;
  flexctl::mpc::PlantStepModels models;
};

/// "paper-simulation", "lab-rig" (constraints off), "lab-rig-constrained" (as shipped) or
/// "lab-rig-soft" (as shipped but a 0.05 V soft vibration limit, so that the QP with slacks runs).
inline const Setup& setup_of(const std::string& name) {
  static std::map<std::string, Setup> cache;
  auto it = cache.find(name);
  if (it == cache.end()) {
    Setup s;
    flexctl::config::LoadRequest req;
    req.preset = name.starts_with("lab-rig") ? "lab-rig" : name;
    s.cfg = flexctl::config::load(req);
    if (name == "lab-rig") s.cfg.controller.constraints.enabled = false;
    if (name == "lab-rig-soft") s.cfg.controller.constraints.vibration_limit_v = 0.05;
    s.plant = std::make_unique<flexctl::hal::BeamModel>(s.cfg.plant);
    s.models = flexctl::app::exact_step_models(*s.plant, flexctl::app::period_s(s.cfg),
                                               flexctl::app::model_length_samples(s.cfg));
    it = cache.emplace(name, std::move(s)).first;
  }
  return it->second;
}

/// One 20 s run of `kind` on a setup, keeping neither samples nor trace (what a sweep run keeps).
inline flexctl::app::SimulationResult simulate_20s(const Setup& s, flexctl::mpc::SchemeKind kind) {
  return flexctl::app::simulate(s.cfg, *s.plant, s.models, kind, 20.0, {}, {}, nullptr,
                                {.samples = false, .trace = false});
}

}  // namespace flexctl::bench
