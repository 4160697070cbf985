// Plant benchmarks: one sub-step of the simulated rig (linear and gear-nonlinear paths) and the
// setup cost of the assumed-modes model and its ZOH.

#include <benchmark/benchmark.h>

#include "flexctl/hal/beam_model.hpp"
#include "flexctl/hal/sim_plant.hpp"

namespace {

using flexctl::hal::BeamModel;
using flexctl::hal::PlantParams;
using flexctl::hal::SimParams;
using flexctl::hal::SimPlant;
using flexctl::hal::VibrationSensor;

PlantParams paper_simulation() { return PlantParams{}; }

PlantParams lab_rig() {
  PlantParams p;
  p.vibration_sensor = VibrationSensor::kStrainGauge;
  return p;
}

PlantParams lab_rig_gear() {
  PlantParams p = lab_rig();
  p.gear.backlash_rad = 0.005;
  p.gear.coulomb_friction_nm = 0.05;
  return p;
}

PlantParams ten_modes() {
  PlantParams p;
  p.modes = 10;
  return p;
}

// One 1 ms sub-step with inputs held (what SimDaq does ten times per 10 ms sample).
void BM_PlantSubstep(benchmark::State& state, PlantParams (*make)()) {
  const BeamModel model(make());
  SimPlant plant(model, SimParams{});
  state.counters["rk4_steps"] = plant.rk4_steps_per_substep();
  double vm = 1.0;
  for (auto _ : state) {
    plant.step(vm, 20.0);
    benchmark::DoNotOptimize(plant.state().data());
    // A slow square wave keeps the gear crossing its dead band on the nonlinear path.
    if (plant.steps() % 500 == 0) vm = -vm;
  }
}
BENCHMARK_CAPTURE(BM_PlantSubstep, paper_simulation, &paper_simulation);
BENCHMARK_CAPTURE(BM_PlantSubstep, lab_rig, &lab_rig);
BENCHMARK_CAPTURE(BM_PlantSubstep, lab_rig_backlash_friction, &lab_rig_gear);
BENCHMARK_CAPTURE(BM_PlantSubstep, ten_modes, &ten_modes);

void BM_BuildBeamModel(benchmark::State& state) {
  PlantParams p;
  p.modes = static_cast<int>(state.range(0));
  for (auto _ : state) {
    const BeamModel model(p);
    benchmark::DoNotOptimize(model.A().data());
  }
}
BENCHMARK(BM_BuildBeamModel)->Arg(4)->Arg(10)->Unit(benchmark::kMicrosecond);

// Model plus the ZOH of one sub-step: the setup cost of a SimPlant on the linear path.
void BM_BuildBeamModelAndZoh(benchmark::State& state) {
  PlantParams p;
  p.modes = static_cast<int>(state.range(0));
  for (auto _ : state) {
    const BeamModel model(p);
    const flexctl::hal::ZohPlant z = flexctl::hal::discretise_zoh(model.A(), model.B(), 1e-3);
    benchmark::DoNotOptimize(z.Ad.data());
  }
}
BENCHMARK(BM_BuildBeamModelAndZoh)->Arg(4)->Arg(10)->Unit(benchmark::kMicrosecond);

}  // namespace
