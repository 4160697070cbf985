// PaperSimulationGolden: flexctl's paper-simulation baseline against a second implementation,
// tools/paper_reference.py (numpy and scipy, written from the paper and the README, sharing no
// code with flexctl), whose output is committed under tests/data/golden/. It compares the exact
// ZOH step responses of the plant and the closed loops of NC, MC, PC, MP and MIMO with the
// paper's unconstrained law. Regenerate the data only on purpose, when the model or the law is
// meant to change: `/usr/bin/python3 tools/paper_reference.py` (see its header).
//
// The loop is the runner's order (read, update, write, commit the applied outputs) without the
// supervisor, on the exact ZOH step models, so only mpc/, hal/ and config/ are involved.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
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

const std::string kGoldenDir = FLEXCTL_SOURCE_DIR "/tests/data/golden/";

// Where the two implementations differ by construction, and what that costs:
// - the plant: the reference integrates the PZT patches by adaptive Gauss-Kronrod to 1e-13
//   relative and takes the beam integrals in closed form (flexctl: Gauss-Legendre, ~1e-15),
//   finds the roots with brentq, works in the unscaled classical shapes (phi(L) = +-2, flexctl
//   phi(L) = 1) and discretises with scipy's cont2discrete. Measured max |difference| / peak of a
//   pair: 4.2e-11 (theta <- v_m at k = 3000, the integrator carrying the round-off), 2.5e-12 on
//   the others. 1e-9 leaves room for another libm or BLAS and is still a million times below a
//   change of the model: the film-stiffened omega in Eq. 9 moves the responses by 1e-3 to 8e-3.
constexpr double kStepRelTol = 1e-9;
// - the closed loop: the reference sums Eq. 29 directly over every past move where flexctl
//   keeps a recursive profile, solves for K with another factorisation and steps the plant on
//   the 1 ms grid where flexctl lifts a period; the loops carry these round-offs through 1500
//   samples of a lightly damped beam. Measured max |difference| / peak of each signal over the
//   five schemes: 2.0e-11 (PC's V_oc). 1e-9 is 50x that and 1e6 below what Eq. 9's omega or a
//   changed tuning does (1e-3 and more, about 10 % of NC's tip).
constexpr double kLoopRelTol = 1e-9;

constexpr int kSamples = 1500;  // 15 s at Ts = 10 ms, as in the reference file

/// Numeric rows of a golden CSV ('#' comments and the header skipped); the first column is kept
/// as text in `key`.
struct CsvRow {
  std::string key;
  std::vector<double> values;
};

std::vector<CsvRow> read_csv(const std::string& name) {
  std::ifstream f(kGoldenDir + name);
  EXPECT_TRUE(f) << kGoldenDir + name;
  std::vector<CsvRow> rows;
  bool header = true;
  for (std::string line; std::getline(f, line);) {
    if (line.empty() || line[0] == '#') continue;
    if (header) {
      header = false;
      continue;
    }
    std::istringstream ss(line);
    CsvRow r;
    std::getline(ss, r.key, ',');
    for (std::string field; std::getline(ss, field, ',');) {
      r.values.push_back(field.empty() ? std::nan("") : std::stod(field));
    }
    rows.push_back(std::move(r));
  }
  return rows;
}

struct PaperSetup {
  config::Config cfg;
  double ts = 0.0;
  int nm = 0;
};

PaperSetup paper_setup() {
  config::LoadRequest req;
  req.preset = "paper-simulation";
  PaperSetup s;
  s.cfg = config::load(req);
  s.ts = s.cfg.loop.period_ms * 1e-3;
  s.nm = static_cast<int>(std::lround(s.cfg.controller.model_length_s / s.ts));
  return s;
}

/// Worst |a - b| / scale over a series, with where it happened.
struct Worst {
  double rel = 0.0;
  std::string where;
  void add(double a, double b, double scale, const std::string& what) {
    const double r = std::abs(a - b) / scale;
    if (!(r <= rel)) {  // NaN counts as worst
      rel = r;
      where = what;
    }
  }
};

TEST(PaperSimulationGolden, StepResponsesMatchTheIndependentReference) {
  const PaperSetup s = paper_setup();
  const hal::BeamModel plant(s.cfg.plant);
  const Eigen::MatrixXd motor = hal::step_responses(plant, hal::kMotorInput, s.ts, s.nm);
  const Eigen::MatrixXd pzt = hal::step_responses(plant, hal::kPztInput, s.ts, s.nm);
  // Reference columns: theta <- v_m, oc <- v_m, theta <- v_p, oc <- v_p.
  const Eigen::VectorXd ours[4] = {motor.col(hal::kThetaOutput), motor.col(hal::kVibrationOutput),
                                   pzt.col(hal::kThetaOutput), pzt.col(hal::kVibrationOutput)};
  const char* names[4] = {"theta<-v_m", "oc<-v_m", "theta<-v_p", "oc<-v_p"};
  const std::vector<CsvRow> ref = read_csv("paper_simulation_step_responses.csv");
  ASSERT_GT(ref.size(), 400u);
  for (int p = 0; p < 4; ++p) {
    const double peak = ours[p].cwiseAbs().maxCoeff();
    ASSERT_GT(peak, 0.0) << names[p];
    Worst w;
    for (const CsvRow& r : ref) {
      const int k = std::stoi(r.key);
      ASSERT_GE(k, 1);
      ASSERT_LE(k, s.nm);
      w.add(ours[p](k - 1), r.values[static_cast<std::size_t>(p)], peak,
            std::string(names[p]) + " k=" + r.key);
    }
    std::printf("step response %-10s max |flexctl - reference| / peak = %.3g (%s)\n", names[p],
                w.rel, w.where.c_str());
    RecordProperty(std::string("max_rel_diff_") + names[p], std::to_string(w.rel));
    EXPECT_LE(w.rel, kStepRelTol) << names[p] << " worst at " << w.where;
  }
}

/// One sample of a closed loop: y, the commanded outputs and the tip deflection.
struct Sample {
  double v_theta = 0.0, v_oc = 0.0, u_m = 0.0, u_p = 0.0, tip_mm = 0.0;
};

std::vector<Sample> run_scheme(const PaperSetup& s, const hal::BeamModel& plant,
                               const mpc::PlantStepModels& models, mpc::SchemeKind kind) {
  const double theta_sp_v = s.cfg.plant.potentiometer.gain_v_per_rad * s.cfg.motion.setpoint_deg *
                            std::numbers::pi / 180.0;
  mpc::ControllerParams params = s.cfg.controller;
  params.scheme = kind;
  const auto scheme = mpc::make_scheme(params, models, s.ts, theta_sp_v);
  hal::SimDaq daq(plant, s.cfg.amplifiers, s.cfg.daq, s.cfg.sim, s.ts);
  hal::DaqInputs in;
  mpc::Vec2 u{};
  std::vector<Sample> out;
  for (int n = 0; n <= kSamples; ++n) {
    (void)daq.read(in);
    const mpc::Vec2 y{in.v_theta_v, in.v_vib_v};
    if (n == 0) scheme->reset(y, {0.0, 0.0});
    (void)scheme->update(y, u);
    hal::DaqOutputs applied;
    (void)daq.write({.v_m_v = u[0], .v_p_v = u[1]}, applied);
    scheme->commit({applied.v_m_v, applied.v_p_v});
    out.push_back({y[0], y[1], u[0], u[1], daq.truth().tip_m * 1e3});
  }
  return out;
}

TEST(PaperSimulationGolden, ClosedLoopsOfEverySchemeMatchTheIndependentReference) {
  const PaperSetup s = paper_setup();
  ASSERT_FALSE(s.cfg.controller.constraints.enabled);  // the paper's unconstrained law
  const hal::BeamModel plant(s.cfg.plant);
  mpc::PlantStepModels models;
  models.ts_s = s.ts;
  for (const hal::PlantInput input : {hal::kMotorInput, hal::kPztInput}) {
    const Eigen::MatrixXd r = hal::step_responses(plant, input, s.ts, s.nm);
    for (const hal::PlantOutput output : {hal::kThetaOutput, hal::kVibrationOutput}) {
      models.pair[static_cast<std::size_t>(output)][static_cast<std::size_t>(input)] =
          mpc::StepModel(r.col(output), input == hal::kMotorInput && output == hal::kThetaOutput);
    }
  }
  std::map<std::string, std::vector<const CsvRow*>> ref;
  const std::vector<CsvRow> rows = read_csv("paper_simulation_closed_loop.csv");
  for (const CsvRow& r : rows) ref[r.key].push_back(&r);
  const char* signals[5] = {"v_theta", "v_oc", "u_m", "u_p", "tip"};
  double worst_all = 0.0;
  for (const mpc::SchemeKind k : {mpc::SchemeKind::kNC, mpc::SchemeKind::kMC, mpc::SchemeKind::kPC,
                                  mpc::SchemeKind::kMP, mpc::SchemeKind::kMIMO}) {
    const std::string name(mpc::to_string(k));
    const std::vector<Sample> ours = run_scheme(s, plant, models, k);
    ASSERT_GE(ref[name].size(), 150u) << name;
    for (int c = 0; c < 5; ++c) {
      auto get = [c](const Sample& x) {
        const double v[5] = {x.v_theta, x.v_oc, x.u_m, x.u_p, x.tip_mm};
        return v[c];
      };
      // Relative to the signal's peak over the run; a signal that stays 0 (v_p under NC and
      // MC) must be 0 in both.
      double peak = 0.0;
      for (const Sample& x : ours) peak = std::max(peak, std::abs(get(x)));
      Worst w;
      for (const CsvRow* r : ref[name]) {
        const double n = r->values[0];
        ASSERT_EQ(n, std::floor(n));
        ASSERT_LE(n, kSamples);
        const double theirs = r->values[static_cast<std::size_t>(c) + 1];
        const Sample& x = ours[static_cast<std::size_t>(n)];
        if (peak == 0.0) {
          EXPECT_EQ(theirs, 0.0) << name << " " << signals[c] << " sample " << n;
          continue;
        }
        w.add(get(x), theirs, peak, std::to_string(static_cast<int>(n)));
      }
      std::printf("%-4s %-7s max |flexctl - reference| / peak = %.3g (sample %s)\n", name.c_str(),
                  signals[c], w.rel, w.where.empty() ? "-" : w.where.c_str());
      worst_all = std::max(worst_all, w.rel);
      EXPECT_LE(w.rel, kLoopRelTol) << name << " " << signals[c] << " worst at sample " << w.where;
    }
  }
  RecordProperty("max_rel_diff_closed_loop", std::to_string(worst_all));
}

}  // namespace
}  // namespace flexctl
