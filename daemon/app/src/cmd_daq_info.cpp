#include <cstdio>
#include <iostream>
#include <stdexcept>
#include <string>

#include "flexctl/app/commands.hpp"
#include "flexctl/app/json.hpp"
#include "flexctl/hal/plant_params.hpp"
#if FLEXCTL_HAVE_COMEDI
#include "flexctl/hal/comedi_daq.hpp"
#endif

namespace flexctl::app {

namespace {

struct Channel {
  const char* role;
  const char* direction;
  const hal::AnalogChannel& ch;
};

/// What the simulated DAQ models: the same channels, ranges and resolution as the card it
/// stands in for (or none, with daq.ideal), the amplifiers, the sensor noise.
int describe_sim(const config::Config& cfg, bool json) {
  const hal::DaqParams& d = cfg.daq;
  const Channel channels[] = {{"potentiometer (theta)", "input", d.theta_in},
                              {"vibration sensor", "input", d.strain_in},
                              {"motor amplifier", "output", d.motor_out},
                              {"PZT amplifier", "output", d.pzt_out}};
  if (json) {
    JsonWriter j;
    j.begin_object().key("backend").value("sim");
    j.key("ideal").value(d.ideal);
    j.key("resolution_bits").value(d.resolution_bits);
    j.key("channels").begin_array();
    for (const Channel& c : channels) {
      j.begin_object().key("role").value(c.role).key("direction").value(c.direction);
      j.key("channel").value(c.ch.channel);
      j.key("min_v").value(c.ch.min_v).key("max_v").value(c.ch.max_v);
      j.key("code_v").value(hal::code_step_v(d, c.ch));
      j.end_object();
    }
    j.end_array();
    j.key("amplifiers").begin_object();
    j.key("motor").begin_object().key("gain_v_per_v").value(cfg.amplifiers.motor.gain_v_per_v);
    j.key("limit_v").value(cfg.amplifiers.motor.limit_v).end_object();
    j.key("pzt").begin_object().key("gain_v_per_v").value(cfg.amplifiers.pzt.gain_v_per_v);
    j.key("limit_v").value(cfg.amplifiers.pzt.limit_v).end_object();
    j.end_object();
    j.key("noise_v").begin_object().key("theta").value(cfg.sim.noise.theta_v);
    j.key("vibration").value(cfg.sim.noise.strain_v).end_object();
    j.key("seed").value(static_cast<unsigned long long>(cfg.sim.seed));
    j.key("substep_ms").value(cfg.sim.substep_ms);
    j.end_object();
    std::cout << j.str() << "\n";
    return kExitOk;
  }
  std::printf("backend: sim (the simulated rig: the beam plant behind a model of the DAQ)\n");
  if (d.ideal) {
    std::printf("converters: ideal (no codes, ranges or rails: values pass through)\n");
  } else {
    std::printf("converters: %d bits\n", d.resolution_bits);
  }
  for (const Channel& c : channels) {
    std::printf("  %-22s %-6s channel %d, %+g..%+g V", c.role, c.direction, c.ch.channel,
                c.ch.min_v, c.ch.max_v);
    if (!d.ideal) std::printf(", one code %.3g V", hal::code_step_v(d, c.ch));
    std::printf("\n");
  }
  std::printf("amplifiers: motor %g V/V limited to +-%g V, PZT %g V/V limited to +-%g V\n",
              cfg.amplifiers.motor.gain_v_per_v, cfg.amplifiers.motor.limit_v,
              cfg.amplifiers.pzt.gain_v_per_v, cfg.amplifiers.pzt.limit_v);
  std::printf("sensor noise: theta %g V, vibration %g V (seed %llu); plant sub-step %g ms\n",
              cfg.sim.noise.theta_v, cfg.sim.noise.strain_v,
              static_cast<unsigned long long>(cfg.sim.seed), cfg.sim.substep_ms);
  return kExitOk;
}

}  // namespace

int cmd_daq_info(const config::Config& cfg, bool json) {
  if (cfg.daq.backend == "sim") return describe_sim(cfg, json);
#if FLEXCTL_HAVE_COMEDI
  const hal::ComediDaq daq = [&] {
    try {
      return hal::ComediDaq(cfg.daq, cfg.amplifiers);
    } catch (const std::runtime_error& e) {
      throw std::invalid_argument(e.what());  // a device that is not there or does not fit
    }
  }();
  if (json) {
    JsonWriter j;
    j.begin_object().key("backend").value("comedi").key("device").value(cfg.daq.device);
    j.key("description").value(daq.describe()).end_object();
    std::cout << j.str() << "\n";
  } else {
    std::printf("%s", daq.describe().c_str());
  }
  return kExitOk;
#else
  throw std::invalid_argument(
      "daq-info on comedi needs the Comedi backend (built without FLEXCTL_WITH_COMEDI)");
#endif
}

}  // namespace flexctl::app
