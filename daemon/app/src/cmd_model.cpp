#include <spdlog/spdlog.h>

#include <cstdio>
#include <filesystem>
#include <iostream>

#include "flexctl/app/commands.hpp"
#include "flexctl/app/json.hpp"
#include "flexctl/app/plots.hpp"
#include "flexctl/app/run_dir.hpp"
#include "flexctl/app/setup.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "flexctl/hal/model_report.hpp"

namespace flexctl::app {

namespace {

std::vector<double> to_std(const Eigen::VectorXd& v) { return {v.data(), v.data() + v.size()}; }

const char* sensor_name(hal::VibrationSensor s) {
  return s == hal::VibrationSensor::kPvdf ? "pvdf" : "strain_gauge";
}

void print_json(const hal::ModelReport& r) {
  JsonWriter j;
  j.begin_object().key("modes_hz").value(r.modes_hz).key("n_modes").value(r.n_modes);
  j.key("cantilever_hz").value(r.cantilever_hz).key("sensor").value(sensor_name(r.sensor));
  j.key("poles").begin_array();
  for (const hal::PoleInfo& p : r.poles) {
    j.begin_object().key("re").value(p.re).key("im").value(p.im);
    j.key("freq_hz").value(p.freq_hz).key("damping").value(p.damping).end_object();
  }
  j.end_array();
  j.key("pzt_stiffness").begin_array();
  for (Eigen::Index i = 0; i < r.pzt_stiffness.rows(); ++i) {
    j.value(to_std(r.pzt_stiffness.row(i).transpose()));
  }
  j.end_array();
  j.key("pzt_force").value(to_std(r.pzt_force));
  j.key("vibration_coefficients").value(to_std(r.vibration_coefficients));
  j.key("tip_mode_values").value(to_std(r.tip_mode_values));
  j.key("static_gains").begin_object();
  j.key("vib_per_pzt_v_per_v").value(r.vib_per_pzt_v_per_v);
  j.key("tip_per_pzt_m_per_v").value(r.tip_per_pzt_m_per_v);
  j.key("motor_slope_v_per_v_s");
  if (r.motor_slope_v_per_v_s) {
    j.value(*r.motor_slope_v_per_v_s);
  } else {
    j.null();
  }
  j.key("motor_lag_s");
  if (r.motor_lag_s) {
    j.value(*r.motor_lag_s);
  } else {
    j.null();
  }
  j.end_object().end_object();
  std::cout << j.str() << "\n";
}

void print_vector(const char* name, const Eigen::VectorXd& v, const char* unit) {
  std::printf("  %-26s", name);
  for (Eigen::Index i = 0; i < v.size(); ++i) std::printf(" %12.5g", v(i));
  std::printf("  %s\n", unit);
}

void print_text(const config::Config& cfg, const hal::ModelReport& r) {
  std::printf("flexctl model: preset %s, N = %d modes, vibration sensor %s\n\n", cfg.preset.c_str(),
              r.n_modes, sensor_name(r.sensor));
  std::printf("  %-26s", "coupled modes [Hz]");
  for (const double f : r.modes_hz) std::printf(" %12.6g", f);
  std::printf("\n  %-26s", "cantilever modes [Hz]");
  for (const double f : r.cantilever_hz) std::printf(" %12.6g", f);
  std::printf("\n\n  open-loop poles (re [1/s], im [rad/s], f [Hz], zeta):\n");
  for (const hal::PoleInfo& p : r.poles) {
    std::printf("    %14.6g %14.6g %10.4g %10.4g\n", p.re, p.im, p.freq_hz, p.damping);
  }
  std::printf("\n");
  print_vector("f_P [per V]", r.pzt_force, "");
  print_vector("W_V / gauge row [V]", r.vibration_coefficients, "");
  print_vector("phi_i(L) [m]", r.tip_mode_values, "");
  std::printf("  K_P (modal units):\n");
  for (Eigen::Index i = 0; i < r.pzt_stiffness.rows(); ++i) {
    std::printf("   ");
    for (Eigen::Index k = 0; k < r.pzt_stiffness.cols(); ++k) {
      std::printf(" %12.5g", r.pzt_stiffness(i, k));
    }
    std::printf("\n");
  }
  std::printf("\n  static v_p -> V_vib  %12.6g V/V\n", r.vib_per_pzt_v_per_v);
  std::printf("  static v_p -> tip    %12.6g mm/V\n", r.tip_per_pzt_m_per_v * 1e3);
  if (r.motor_slope_v_per_v_s) {
    std::printf("  v_m -> V_theta slope %12.6g V/(V s) after a lag of %.4g s\n",
                *r.motor_slope_v_per_v_s, r.motor_lag_s.value_or(0.0));
  }
}

}  // namespace

int cmd_model(const config::Config& cfg, const ModelOptions& opt) {
  const hal::BeamModel model(cfg.plant);
  const hal::ModelReport report = hal::make_model_report(model);
  if (opt.json) {
    print_json(report);
  } else {
    print_text(cfg, report);
  }
  if (!opt.out_dir.empty()) {
    make_output_dir(opt.out_dir, "--out");
    const std::string csv = (std::filesystem::path(opt.out_dir) / "step_responses.csv").string();
    hal::write_step_responses_csv(csv, model, period_s(cfg), opt.step_duration_s);
    spdlog::info("open-loop step responses written to {}", csv);
    if (opt.plots && !run_python_tool("plot_step_responses.py", {csv})) {
      spdlog::error("plotting {} failed (python3-matplotlib missing?)", csv);
      return kExitInternal;
    }
  }
  return kExitOk;
}

}  // namespace flexctl::app
