#include "flexctl/hal/daq.hpp"

#include <algorithm>
#include <cmath>

namespace flexctl::hal {

std::string_view to_string(IoStatus s) noexcept {
  switch (s) {
    case IoStatus::kOk: return "ok";
    case IoStatus::kSaturated: return "saturated";
    case IoStatus::kNonFinite: return "non_finite";
    case IoStatus::kReadError: return "read_error";
    case IoStatus::kWriteError: return "write_error";
    case IoStatus::kTimeout: return "timeout";
  }
  return "unknown";
}

IoStatus Daq::read(DaqInputs& in) noexcept {
  in.theta_saturated = false;
  in.vib_saturated = false;
  const IoStatus s = do_read(in);
  if (s != IoStatus::kOk && s != IoStatus::kSaturated) return s;
  if (!std::isfinite(in.v_theta_v) || !std::isfinite(in.v_vib_v)) return IoStatus::kNonFinite;
  if (in.theta_saturated || in.vib_saturated) return IoStatus::kSaturated;
  return s;
}

namespace {
double clamp_to_limit(double v, double limit) noexcept { return std::clamp(v, -limit, limit); }
}  // namespace

IoStatus Daq::write(const DaqOutputs& cmd, DaqOutputs& applied) noexcept {
  if (!std::isfinite(cmd.v_m_v) || !std::isfinite(cmd.v_p_v)) {
    // A NaN move must never reach an amplifier: zero both outputs and report.
    make_safe();
    applied = DaqOutputs{};
    return IoStatus::kWriteError;
  }
  const double vm = clamp_to_limit(cmd.v_m_v, amplifiers_.motor.limit_v);
  const double vp = clamp_to_limit(cmd.v_p_v, amplifiers_.pzt.limit_v);
  double vm_daq = 0.0;
  double vp_daq = 0.0;
  const IoStatus s = do_write(vm / amplifiers_.motor.gain_v_per_v,
                              vp / amplifiers_.pzt.gain_v_per_v, vm_daq, vp_daq);
  applied.v_m_v = vm_daq * amplifiers_.motor.gain_v_per_v;
  applied.v_p_v = vp_daq * amplifiers_.pzt.gain_v_per_v;
  if (s != IoStatus::kOk) return s;
  return (vm != cmd.v_m_v || vp != cmd.v_p_v) ? IoStatus::kSaturated : IoStatus::kOk;
}

IoStatus Daq::make_safe() noexcept {
  double vm = 0.0;
  double vp = 0.0;
  return do_write(0.0, 0.0, vm, vp);
}

}  // namespace flexctl::hal
