// The plant summary behind `flexctl model` and its step-response CSV.

#include "flexctl/hal/model_report.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "hal/test_helpers.hpp"

namespace flexctl::hal {
namespace {

using testing::lab_rig_plant;
using testing::paper_plant;

TEST(ModelReport, SummarisesTheModel) {
  const BeamModel model(paper_plant());
  const ModelReport r = make_model_report(model);
  EXPECT_EQ(r.n_modes, 4);
  EXPECT_EQ(r.modes_hz, model.coupled_frequencies_hz());
  EXPECT_EQ(r.cantilever_hz, model.cantilever_frequencies_hz());
  EXPECT_EQ(r.pzt_stiffness, model.pzt_stiffness());
  EXPECT_EQ(r.pzt_force, model.pzt_force());
  EXPECT_EQ(r.vibration_coefficients, model.vibration_coefficients());
  EXPECT_EQ(r.tip_mode_values, model.tip_mode_values());
  ASSERT_EQ(r.poles.size(), 10u);
  // Sorted by frequency; the rigid mode gives the pole at the origin; the elastic poles come in
  // conjugate pairs with positive damping (B_m on the hub damps the first coupled mode by ~8 %
  // on top of the 1 % modal damping).
  EXPECT_NEAR(r.poles[0].freq_hz, 0.0, 1e-9);
  for (std::size_t i = 1; i < r.poles.size(); ++i) {
    EXPECT_GE(r.poles[i].freq_hz, r.poles[i - 1].freq_hz);
    const double mag = std::hypot(r.poles[i].re, r.poles[i].im);
    EXPECT_NEAR(r.poles[i].freq_hz, mag / (2.0 * std::numbers::pi), 1e-12 * mag);
    EXPECT_NEAR(r.poles[i].damping, -r.poles[i].re / mag, 1e-15);
  }
  int pairs = 0;
  for (std::size_t i = 0; i + 1 < r.poles.size(); ++i) {
    if (r.poles[i].im < 0.0 && r.poles[i + 1].im > 0.0) {
      EXPECT_NEAR(r.poles[i].re, r.poles[i + 1].re, 1e-9 * r.poles[i].freq_hz);
      EXPECT_GT(r.poles[i].damping, 0.0);
      EXPECT_LT(r.poles[i].damping, 0.2);
      ++pairs;
    }
  }
  EXPECT_EQ(pairs, 4);
  ASSERT_TRUE(r.motor_slope_v_per_v_s.has_value());
  EXPECT_NEAR(*r.motor_slope_v_per_v_s, 0.3979 * 0.06 / 0.95, 1e-15);
  ASSERT_TRUE(r.motor_lag_s.has_value());
  EXPECT_NEAR(*r.motor_lag_s, model.mass()(0, 0) / 0.95, 1e-15);
}

// Undamped: the poles are +-j omega at the coupled frequencies, plus a double pole at 0.
TEST(ModelReport, UndampedPolesAreTheCoupledFrequencies) {
  PlantParams p = paper_plant();
  p.hub.viscous_friction_nm_s_per_rad = 0.0;
  p.modal_damping = 0.0;
  const ModelReport r = make_model_report(BeamModel(p));
  ASSERT_EQ(r.poles.size(), 10u);
  EXPECT_LT(r.poles[0].freq_hz, 1e-6);
  EXPECT_LT(r.poles[1].freq_hz, 1e-6);
  for (std::size_t k = 0; k < 4; ++k) {
    for (std::size_t j : {2 + 2 * k, 3 + 2 * k}) {
      EXPECT_NEAR(r.poles[j].freq_hz / r.modes_hz[k], 1.0, 1e-10);
      EXPECT_NEAR(r.poles[j].damping, 0.0, 1e-10);
    }
  }
}

// The report's static gains (direct solve) against the settled exact step responses.
TEST(ModelReport, StaticGainsMatchTheSettledStepResponse) {
  for (const PlantParams& p : {paper_plant(), lab_rig_plant()}) {
    const BeamModel model(p);
    const ModelReport r = make_model_report(model);
    const int n = 20000;  // 200 s at 10 ms: the slowest mode has decayed by ~1e-10
    const Eigen::MatrixXd y = step_responses(model, kPztInput, 0.01, n);
    EXPECT_NEAR(y(n - 1, kVibrationOutput) / r.vib_per_pzt_v_per_v, 1.0, 1e-8);
    EXPECT_NE(r.tip_per_pzt_m_per_v, 0.0);
  }
}

TEST(ModelReport, NoMotorSlopeWithoutViscousFriction) {
  PlantParams p = paper_plant();
  p.hub.viscous_friction_nm_s_per_rad = 0.0;
  const ModelReport r = make_model_report(BeamModel(p));
  EXPECT_FALSE(r.motor_slope_v_per_v_s.has_value());
  EXPECT_FALSE(r.motor_lag_s.has_value());
}

TEST(StepResponseCsv, HasTheHeaderAndOneRowPerSample) {
  const BeamModel model(paper_plant());
  std::ostringstream os;
  write_step_responses_csv(os, model, 0.01, 2.0);
  std::istringstream is(os.str());
  std::string line;
  std::vector<std::string> rows;
  int comments = 0;
  std::string header;
  while (std::getline(is, line)) {
    if (line.rfind("#", 0) == 0) {
      ++comments;
    } else if (header.empty()) {
      header = line;
    } else {
      rows.push_back(line);
    }
  }
  EXPECT_GE(comments, 1);
  EXPECT_EQ(header, "t_s,v_theta_per_v_m,v_vib_per_v_m,v_theta_per_v_p,v_vib_per_v_p");
  ASSERT_EQ(rows.size(), 201u);  // t = 0 .. 2 s
  EXPECT_EQ(rows.front(), "0,0,0,0,0");
  const Eigen::MatrixXd ym = step_responses(model, kMotorInput, 0.01, 200);
  const Eigen::MatrixXd yp = step_responses(model, kPztInput, 0.01, 200);
  double t = 0.0, a = 0.0, b = 0.0, c = 0.0, d = 0.0;
  ASSERT_EQ(std::sscanf(rows.back().c_str(), "%lf,%lf,%lf,%lf,%lf", &t, &a, &b, &c, &d), 5);
  EXPECT_NEAR(t, 2.0, 1e-12);
  // Printed with 12 significant digits.
  EXPECT_NEAR(a, ym(199, 0), 1e-11 * std::abs(ym(199, 0)));
  EXPECT_NEAR(b, ym(199, 1), 1e-11 * std::abs(ym(199, 1)));
  EXPECT_NEAR(c, yp(199, 0), 1e-11 * std::abs(yp(199, 0)) + 1e-300);
  EXPECT_NEAR(d, yp(199, 1), 1e-11 * std::abs(yp(199, 1)));
}

TEST(StepResponseCsv, WritesFilesAndRejectsBadArguments) {
  const BeamModel model(paper_plant());
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("flexctl_csv_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "steps.csv").string();
  write_step_responses_csv(path, model, 0.01, 0.5);
  std::ifstream f(path);
  std::string first;
  ASSERT_TRUE(std::getline(f, first));
  EXPECT_EQ(first.rfind("#", 0), 0u);
  std::filesystem::remove_all(dir);
  std::ostringstream os;
  EXPECT_THROW(write_step_responses_csv(os, model, 0.0, 1.0), std::invalid_argument);
  EXPECT_THROW(write_step_responses_csv(os, model, 0.01, 0.001), std::invalid_argument);
  try {
    write_step_responses_csv("/nonexistent-dir/x.csv", model, 0.01, 1.0);
    ADD_FAILURE() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent-dir/x.csv"), std::string::npos);
  }
}

}  // namespace
}  // namespace flexctl::hal
