// The Table 4 metrics of `flexctl simulate` on paper-simulation against those of the independent
// reference, tools/paper_reference.py (tests/data/golden/paper_simulation_metrics.csv): the same
// 20 s runs, the same definitions (README, "Metric definitions") implemented twice, the
// reference's low-pass by scipy's sosfiltfilt. Regenerate the data only on purpose (the script's
// header says how).

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "flexctl/config/config.hpp"
#include "flexctl/app/setup.hpp"
#include "flexctl/app/simulate.hpp"
#include "flexctl/hal/beam_model.hpp"

namespace flexctl {
namespace {

// The trajectories agree to 2e-11 of their peaks (paper_golden_test), so a maximum over a window
// where the tip has fallen to 1e-3 of its peak agrees to about 2e-8 of itself: measured worst
// 3.4e-9 (MIMO's 0.19 um at 14-15 s), 3.5e-10 (MC's 2.6 um), 1e-10 and below on the rest; the
// damping regressions see the same extrema and agree to 6e-11. 1e-7 relative is 30x the worst;
// an extremum moved by one sample would change a damping ratio by 1e-5 and more and still fail.
constexpr double kMetricRelTol = 1e-7;

std::optional<double> field(const std::string& s) {
  if (s.empty()) return std::nullopt;
  return std::stod(s);
}

TEST(PaperSimulationMetrics, SimulateReportsTheIndependentReferencesTable4) {
  config::LoadRequest req;
  req.preset = "paper-simulation";
  const config::Config cfg = config::load(req);
  const hal::BeamModel plant(cfg.plant);
  const mpc::PlantStepModels models = app::step_models_for(cfg, plant, "", false);

  std::ifstream f(FLEXCTL_SOURCE_DIR "/tests/data/golden/paper_simulation_metrics.csv");
  ASSERT_TRUE(f);
  int rows = 0;
  double worst = 0.0;
  for (std::string line; std::getline(f, line);) {
    if (line.empty() || line[0] == '#' || line.rfind("scheme,", 0) == 0) continue;
    std::vector<std::string> v;
    std::istringstream ss(line);
    for (std::string cell; std::getline(ss, cell, ',');) v.push_back(cell);
    if (line.back() == ',') v.emplace_back();
    ASSERT_EQ(v.size(), 8u) << line;
    ++rows;
    const mpc::SchemeKind kind = mpc::parse_scheme(v[0]);
    const app::SimulationResult r = app::simulate(
        cfg, plant, models, kind, 20.0, {}, {}, nullptr, {.samples = false, .trace = false});
    ASSERT_FALSE(r.faulted) << v[0];
    const app::RunMetrics& m = r.metrics;
    const std::pair<const char*, std::optional<double>> ours[7] = {
        {"tip_max_14_15_mm", m.tip_max_14_15_mm},
        {"tip_max_after_rotation_mm", m.tip_max_after_rotation_mm},
        {"damping_ratio_pct", m.damping_ratio_pct},
        {"theta_final_deg", m.theta_final_deg},
        {"rotation_time_s", m.rotation_time_s},
        {"motor_v_peak", m.motor_v_peak},
        {"pzt_v_peak", m.pzt_v_peak}};
    for (int c = 0; c < 7; ++c) {
      const std::optional<double> ref = field(v[static_cast<std::size_t>(c) + 1]);
      const auto& [name, mine] = ours[c];
      ASSERT_EQ(mine.has_value(), ref.has_value()) << v[0] << " " << name;
      if (!ref) continue;
      const double rel = std::abs(*mine - *ref) / std::max(std::abs(*ref), 1e-300);
      if (*ref != 0.0) worst = std::max(worst, rel);
      std::printf("%-4s %-26s flexctl %.10g reference %.10g relative difference %.2g\n",
                  v[0].c_str(), name, *mine, *ref, rel);
      EXPECT_NEAR(*mine, *ref, kMetricRelTol * std::abs(*ref)) << v[0] << " " << name;
    }
  }
  EXPECT_EQ(rows, 5);
  std::printf("max relative difference %.3g\n", worst);
  RecordProperty("max_rel_diff_metrics", std::to_string(worst));
}

}  // namespace
}  // namespace flexctl
