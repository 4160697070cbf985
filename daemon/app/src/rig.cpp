#include "flexctl/app/rig.hpp"

#include <stdexcept>
#include <utility>

#include "flexctl/app/setup.hpp"
#include "flexctl/mpc/text.hpp"
#include "flexctl/mpc/units.hpp"
#if FLEXCTL_HAVE_COMEDI
#include "flexctl/hal/comedi_daq.hpp"
#endif

namespace flexctl::app {

namespace {
constexpr double kMetresToMm = 1e3;
}  // namespace

runtime::TruthSample SimTruthProbe::sample() const noexcept {
  const hal::PlantTruth t = daq_->truth();
  return {.theta_deg = t.theta_rad * mpc::kRadToDeg, .tip_mm = t.tip_m * kMetresToMm};
}

Rig open_rig(const config::Config& cfg, const hal::BeamModel& plant, bool real_time) {
  Rig rig;
  if (cfg.daq.backend == "sim") {
    auto daq =
        std::make_unique<hal::SimDaq>(plant, cfg.amplifiers, cfg.daq, cfg.sim, period_s(cfg));
    daq->set_real_time(real_time);
    rig.truth = std::make_unique<SimTruthProbe>(*daq);
    rig.daq = std::move(daq);
    return rig;
  }
  if (cfg.daq.backend == "comedi") {
#if FLEXCTL_HAVE_COMEDI
    try {
      rig.daq = std::make_unique<hal::ComediDaq>(cfg.daq, cfg.amplifiers);
      return rig;
    } catch (const std::runtime_error& e) {
      // A missing device, a channel or range the board lacks, a calibration file that does not
      // fit: the configuration does not match the hardware (exit code 2), never a fallback.
      throw std::invalid_argument(e.what());
    }
#else
    throw std::invalid_argument(
        "daq.backend is comedi but this flexctl was built without FLEXCTL_WITH_COMEDI");
#endif
  }
  throw std::invalid_argument("daq.backend '" + cfg.daq.backend + "' is not sim or comedi");
}

runtime::RunOptions run_options(const config::Config& cfg, const Rig& rig, runtime::LoopMode mode,
                                std::string title, bool with_setpoint) {
  runtime::RunOptions ro;
  ro.mode = mode;
  ro.sensors = runtime::sensor_context(cfg);
  ro.truth = rig.truth.get();
  ro.telemetry.title = std::move(title);
  ro.telemetry.theta_is_truth = rig.truth != nullptr;
  ro.telemetry.config_summary = "preset " + cfg.preset + ", rig " + cfg.rig_name;
  if (with_setpoint) {
    ro.setpoint_deg = cfg.motion.setpoint_deg;
    ro.telemetry.config_summary += ", setpoint " + text::num(cfg.motion.setpoint_deg) + " deg";
  }
  return ro;
}

}  // namespace flexctl::app
