#pragma once

// The integration tests' identification: the step-test plan of `cfg` on the simulated rig,
// through the loop in stepped time, estimated and written to `file` as `flexctl identify`
// writes it.

#include <gtest/gtest.h>

#include <filesystem>

#include "flexctl/app/identify.hpp"
#include "flexctl/app/setup.hpp"
#include "flexctl/config/config.hpp"
#include "flexctl/config/model_file.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "flexctl/hal/sim_daq.hpp"

namespace flexctl::testing_support {

/// Identifies the simulated rig of `cfg` and writes the model file `file`; a plan that does not
/// run to its end fails the calling test.
inline void identify_on_sim(const config::Config& cfg, const hal::BeamModel& plant,
                            const std::filesystem::path& file) {
  hal::SimDaq sim(plant, cfg.amplifiers, cfg.daq, cfg.sim, app::period_s(cfg));
  runtime::RunOptions ro;
  ro.mode = runtime::LoopMode::kStepped;
  ro.sensors = runtime::sensor_context(cfg);
  ro.handle_signals = false;
  app::IdentificationRun run(cfg, sim, ro);
  run.start();
  EXPECT_EQ(run.wait(), runtime::LoopExit::kDurationElapsed);
  const identification::Identification id = app::estimate_run(run);
  config::write_model_file(file.string(), id.models, app::model_metadata(cfg, "sim", id.report));
}

}  // namespace flexctl::testing_support
