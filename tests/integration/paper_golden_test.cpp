// paper-simulation (constraints off) must keep the paper's unconstrained law exactly: the
// commanded outputs of every scheme over 15 s on the simulated plant are compared with golden
// data written by this same test from the code before the constrained solve existed (commit
// c2a7670, `FLEXCTL_REGENERATE_GOLDEN=1 ./paper_golden_test`; regenerate only on purpose).
// The loop is the runner's order (read, update, write, commit the applied outputs) without the
// supervisor, on the exact ZOH step models, so only mpc/, hal/ and config/ are involved.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include "flexctl/config/config.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "flexctl/hal/sim_daq.hpp"
#include "flexctl/mpc/scheme.hpp"

namespace flexctl {
namespace {

constexpr int kSamples = 1500;  // 15 s at Ts = 10 ms
constexpr int kEvery = 10;      // samples kept in the golden file
const char* const kGolden = FLEXCTL_SOURCE_DIR "/tests/data/golden/paper_simulation_u_cmd.csv";

struct Row {
  std::string scheme;
  int sample = 0;
  double u_m = 0.0, u_p = 0.0;
};

std::vector<Row> run_paper_simulation() {
  config::LoadRequest req;
  req.preset = "paper-simulation";
  const config::Config cfg = config::load(req);
  const double ts = cfg.loop.period_ms * 1e-3;
  const int nm = static_cast<int>(std::lround(cfg.controller.model_length_s / ts));
  const hal::BeamModel plant(cfg.plant);
  mpc::PlantStepModels models;
  models.ts_s = ts;
  for (const hal::PlantInput input : {hal::kMotorInput, hal::kPztInput}) {
    const Eigen::MatrixXd s = hal::step_responses(plant, input, ts, nm);
    for (const hal::PlantOutput output : {hal::kThetaOutput, hal::kVibrationOutput}) {
      models.pair[static_cast<std::size_t>(output)][static_cast<std::size_t>(input)] =
          mpc::StepModel(s.col(output), input == hal::kMotorInput && output == hal::kThetaOutput);
    }
  }
  const double theta_sp_v =
      cfg.plant.potentiometer.gain_v_per_rad * cfg.motion.setpoint_deg * std::numbers::pi / 180.0;
  std::vector<Row> rows;
  for (const mpc::SchemeKind k : {mpc::SchemeKind::kNC, mpc::SchemeKind::kMC, mpc::SchemeKind::kPC,
                                  mpc::SchemeKind::kMP, mpc::SchemeKind::kMIMO}) {
    mpc::ControllerParams params = cfg.controller;
    params.scheme = k;
    const auto scheme = mpc::make_scheme(params, models, ts, theta_sp_v);
    // Sub-stepped, as the plant ran when the golden data were written: lifted periods change
    // the plant's round-off, which the closed loop carries to ~1e-9 of the outputs.
    hal::SimDaq daq(plant, cfg.amplifiers, cfg.daq, cfg.sim, ts, {.lift_periods = false});
    hal::DaqInputs in;
    mpc::Vec2 u{};
    for (int n = 0; n <= kSamples; ++n) {
      (void)daq.read(in);
      const mpc::Vec2 y{in.v_theta_v, in.v_vib_v};
      if (n == 0) scheme->reset(y, {0.0, 0.0});
      (void)scheme->update(y, u);
      hal::DaqOutputs applied;
      (void)daq.write({.v_m_v = u[0], .v_p_v = u[1]}, applied);
      scheme->commit({applied.v_m_v, applied.v_p_v});
      if (n % kEvery == 0) rows.push_back({std::string(mpc::to_string(k)), n, u[0], u[1]});
    }
  }
  return rows;
}

TEST(PaperSimulationGolden, ConstraintsOffKeepEveryCommandedOutputOfTheUnconstrainedLaw) {
  const std::vector<Row> rows = run_paper_simulation();
  if (std::getenv("FLEXCTL_REGENERATE_GOLDEN") != nullptr) {
    std::ofstream f(kGolden);
    ASSERT_TRUE(f) << kGolden;
    f << "# paper-simulation, constraints off: u_cmd [V] at the actuator every " << kEvery
      << " samples of " << kSamples << " (tests/integration/paper_golden_test.cpp)\n"
      << "scheme,sample,u_m_v,u_p_v\n";
    char line[128];
    for (const Row& r : rows) {
      std::snprintf(line, sizeof line, "%s,%d,%.17g,%.17g\n", r.scheme.c_str(), r.sample, r.u_m,
                    r.u_p);
      f << line;
    }
    std::printf("golden data written to %s\n", kGolden);
    return;
  }
  std::ifstream f(kGolden);
  ASSERT_TRUE(f) << kGolden;
  std::vector<Row> golden;
  for (std::string line; std::getline(f, line);) {
    if (line.empty() || line[0] == '#' || line.rfind("scheme,", 0) == 0) continue;
    std::istringstream ss(line);
    Row r;
    std::string field;
    std::getline(ss, r.scheme, ',');
    std::getline(ss, field, ',');
    r.sample = std::stoi(field);
    std::getline(ss, field, ',');
    r.u_m = std::stod(field);
    std::getline(ss, field, ',');
    r.u_p = std::stod(field);
    golden.push_back(r);
  }
  ASSERT_EQ(golden.size(), rows.size());
  // %.17g round-trips a double exactly; 1e-12 relative allows only a different rounding of a
  // sum (another compiler's instruction selection), not a change of the control law.
  constexpr double kRelTol = 1e-12;
  int bitwise = 0;
  for (std::size_t i = 0; i < rows.size(); ++i) {
    ASSERT_EQ(rows[i].scheme, golden[i].scheme);
    ASSERT_EQ(rows[i].sample, golden[i].sample);
    EXPECT_NEAR(rows[i].u_m, golden[i].u_m, kRelTol * (1.0 + std::abs(golden[i].u_m)))
        << rows[i].scheme << " sample " << rows[i].sample;
    EXPECT_NEAR(rows[i].u_p, golden[i].u_p, kRelTol * (1.0 + std::abs(golden[i].u_p)))
        << rows[i].scheme << " sample " << rows[i].sample;
    bitwise += rows[i].u_m == golden[i].u_m && rows[i].u_p == golden[i].u_p;
  }
  RecordProperty("bitwise_equal_rows", bitwise);
  std::printf("bitwise equal rows: %d of %zu\n", bitwise, rows.size());
}

}  // namespace
}  // namespace flexctl
