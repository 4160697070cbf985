#include "flexctl/hal/model_report.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <numbers>
#include <sstream>
#include <stdexcept>

namespace flexctl::hal {

ModelReport make_model_report(const BeamModel& model) {
  const int N = model.n_modes();
  ModelReport r;
  r.n_modes = N;
  r.sensor = model.params().vibration_sensor;
  r.modes_hz = model.coupled_frequencies_hz();
  r.cantilever_hz = model.cantilever_frequencies_hz();
  r.pzt_stiffness = model.pzt_stiffness();
  r.pzt_force = model.pzt_force();
  r.vibration_coefficients = model.vibration_coefficients();
  r.tip_mode_values = model.tip_mode_values();

  const Eigen::EigenSolver<Eigen::MatrixXd> es(model.A(), false);
  if (es.info() != Eigen::Success) {
    throw std::runtime_error("make_model_report: eigenvalues of A did not converge");
  }
  for (Eigen::Index i = 0; i < es.eigenvalues().size(); ++i) {
    const std::complex<double> l = es.eigenvalues()(i);
    const double mag = std::abs(l);
    r.poles.push_back(PoleInfo{l.real(), l.imag(), mag / (2.0 * std::numbers::pi),
                               mag > 0.0 ? -l.real() / mag : 1.0});
  }
  std::sort(r.poles.begin(), r.poles.end(), [](const PoleInfo& a, const PoleInfo& b) {
    return a.freq_hz != b.freq_hz ? a.freq_hz < b.freq_hz : a.im < b.im;
  });

  // Static PZT gains: theta returns to rest (no stiffness on it, Bm theta integrates the
  // coupling impulse to zero), the elastic coordinates settle at K_qq q = f_P.
  const Eigen::MatrixXd Kqq = model.stiffness().bottomRightCorner(N, N);
  const Eigen::VectorXd q = Kqq.ldlt().solve(r.pzt_force);
  r.vib_per_pzt_v_per_v = r.vibration_coefficients.dot(q);
  r.tip_per_pzt_m_per_v = r.tip_mode_values.dot(q);

  const PlantParams& p = model.params();
  const double bm = p.hub.viscous_friction_nm_s_per_rad;
  if (bm > 0.0) {
    r.motor_slope_v_per_v_s = p.potentiometer.gain_v_per_rad * p.hub.torque_constant_nm_per_v / bm;
    r.motor_lag_s = model.mass()(0, 0) / bm;
  }
  return r;
}

void write_step_responses_csv(std::ostream& out, const BeamModel& model, double ts_s,
                              double duration_s) {
  if (!(ts_s > 0.0) || !std::isfinite(ts_s)) {
    std::ostringstream os;
    os << "write_step_responses_csv: ts_s (" << ts_s << ") must be finite and > 0";
    throw std::invalid_argument(os.str());
  }
  if (!(duration_s >= ts_s) || !std::isfinite(duration_s) || duration_s / ts_s > 1e7) {
    std::ostringstream os;
    os << "write_step_responses_csv: duration_s (" << duration_s << ") must be >= ts_s (" << ts_s
       << ") and at most 1e7 samples";
    throw std::invalid_argument(os.str());
  }
  const int n = static_cast<int>(std::floor(duration_s / ts_s + 1e-9));
  const Eigen::MatrixXd ym = step_responses(model, kMotorInput, ts_s, n);
  const Eigen::MatrixXd yp = step_responses(model, kPztInput, ts_s, n);
  const bool pvdf = model.params().vibration_sensor == VibrationSensor::kPvdf;
  out << "# flexctl open-loop unit-step responses from rest (exact zero-order hold)\n"
      << "# ts_s=" << ts_s << " modes=" << model.n_modes()
      << " vibration_sensor=" << (pvdf ? "pvdf" : "strain_gauge") << "\n"
      << "# units: t_s [s], responses [sensor V per actuator V]\n"
      << "t_s,v_theta_per_v_m,v_vib_per_v_m,v_theta_per_v_p,v_vib_per_v_p\n";
  out.precision(12);
  out << 0.0 << ",0,0,0,0\n";
  for (int k = 0; k < n; ++k) {
    out << (k + 1) * ts_s << ',' << ym(k, kThetaOutput) << ',' << ym(k, kVibrationOutput) << ','
        << yp(k, kThetaOutput) << ',' << yp(k, kVibrationOutput) << '\n';
  }
  if (!out) throw std::runtime_error("write_step_responses_csv: write failed");
}

void write_step_responses_csv(const std::string& path, const BeamModel& model, double ts_s,
                              double duration_s) {
  std::ofstream f(path, std::ios::trunc);
  if (!f) throw std::runtime_error("write_step_responses_csv: cannot open '" + path + "'");
  write_step_responses_csv(f, model, ts_s, duration_s);
  f.close();
  if (!f) throw std::runtime_error("write_step_responses_csv: cannot write '" + path + "'");
}

}  // namespace flexctl::hal
