// The fake ni-6221 board wired to the beam plant: AO volts -> amplifier -> actuator volts ->
// hal::SimPlant -> sensor volts -> AI pins. The same amplifier model as the Daq wrapper (gain,
// then the symmetric limit) and the same plant as the sim backend, with the lab-rig defaults.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <exception>
#include <new>

#include "fake_device.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "flexctl/hal/plant_params.hpp"
#include "flexctl/hal/sim_plant.hpp"

namespace fakecomedi {

namespace {

// Wiring of the lab rig (the DaqParams defaults): AO 0 motor, AO 1 PZT, AI 0 theta, AI 1 strain.
constexpr unsigned kThetaAi = 0;
constexpr unsigned kVibrationAi = 1;

// A stalled process (debugger, suspended CI job) must not cost minutes of plant sub-steps; the
// lightly damped beam has settled long before 10 s under held outputs.
constexpr double kMaxAdvanceS = 10.0;

flexctl::hal::PlantParams lab_rig_plant() {
  flexctl::hal::PlantParams p;
  p.vibration_sensor = flexctl::hal::VibrationSensor::kStrainGauge;
  return p;
}

double amplify(double daq_v, const flexctl::hal::AmplifierParams& amp) noexcept {
  return std::clamp(daq_v * amp.gain_v_per_v, -amp.limit_v, amp.limit_v);
}

}  // namespace

class BeamLink {
 public:
  BeamLink() : plant_(flexctl::hal::BeamModel(lab_rig_plant()), flexctl::hal::SimParams{}) {}

  void reset() noexcept {
    plant_.reset();
    carry_s_ = 0.0;
  }

  unsigned long advance(double dt_s, double ao0_v, double ao1_v) noexcept {
    if (!(dt_s > 0.0)) return 0;
    const double h = plant_.substep_s();
    carry_s_ += std::min(dt_s, kMaxAdvanceS);
    // Whole sub-steps only; the remainder waits for the next call (a relative slack so that
    // 10 ms on a 1 ms grid is 10 steps, not 9 and a carry of 0.999 ms).
    const auto n = static_cast<unsigned long>(std::floor(carry_s_ / h + 1e-9));
    carry_s_ = std::max(0.0, carry_s_ - static_cast<double>(n) * h);
    const double vm = amplify(ao0_v, amplifiers_.motor);
    const double vp = amplify(ao1_v, amplifiers_.pzt);
    for (unsigned long i = 0; i < n; ++i) plant_.step(vm, vp);
    return n;
  }

  [[nodiscard]] double sensor(unsigned channel) const noexcept {
    if (channel == kThetaAi) return plant_.v_theta_v();
    if (channel == kVibrationAi) return plant_.v_vib_v();
    return 0.0;
  }

  void state(fakecomedi_plant_state& out) const noexcept {
    out.wired = 1;
    out.t_s = plant_.t_s();
    out.theta_rad = plant_.theta_rad();
    out.tip_m = plant_.tip_m();
    out.motor_v = plant_.applied_motor_v();
    out.pzt_v = plant_.applied_pzt_v();
    out.v_theta_v = plant_.v_theta_v();
    out.v_vib_v = plant_.v_vib_v();
  }

 private:
  flexctl::hal::SimPlant plant_;
  flexctl::hal::AmplifiersParams amplifiers_;
  double carry_s_ = 0.0;
};

BeamLink* make_beam_link() noexcept {
  try {
    return new BeamLink();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fakecomedi: cannot build the beam plant: %s\n", e.what());
  } catch (...) {
    std::fprintf(stderr, "fakecomedi: cannot build the beam plant\n");
  }
  return nullptr;
}

void reset_beam(BeamLink& beam) noexcept { beam.reset(); }

unsigned long advance_beam(BeamLink& beam, double dt_s, double ao0_v, double ao1_v) noexcept {
  return beam.advance(dt_s, ao0_v, ao1_v);
}

double beam_sensor_volts(const BeamLink& beam, unsigned channel) noexcept {
  return beam.sensor(channel);
}

void beam_state(const BeamLink& beam, fakecomedi_plant_state& out) noexcept { beam.state(out); }

}  // namespace fakecomedi
