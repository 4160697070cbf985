#include "flexctl/hal/sim_daq.hpp"

#include <cerrno>
#include <cmath>
#include <cstdint>
#include <ctime>
#include <limits>
#include <numbers>
#include <random>
#include <stdexcept>
#include <string>

#include "text.hpp"

namespace flexctl::hal {

using detail::num;

namespace {

void check_channel(const std::string& key, const AnalogChannel& c) {
  if (!std::isfinite(c.min_v) || !std::isfinite(c.max_v) || !(c.min_v < c.max_v)) {
    throw std::invalid_argument(key + " range [" + num(c.min_v) + ", " + num(c.max_v) +
                                "] V must be finite with min_v < max_v");
  }
  if (c.channel < 0) {
    throw std::invalid_argument(key + ".channel (" + std::to_string(c.channel) + ") must be >= 0");
  }
}

void check_amplifier(const std::string& key, const AmplifierParams& a) {
  if (!std::isfinite(a.gain_v_per_v) || a.gain_v_per_v == 0.0) {
    throw std::invalid_argument(key + ".gain_v_per_v (" + num(a.gain_v_per_v) +
                                ") must be finite and non-zero");
  }
  if (!(a.limit_v > 0.0) || std::isnan(a.limit_v)) {
    throw std::invalid_argument(key + ".limit_v (" + num(a.limit_v) + ") must be > 0");
  }
}

// Comedi's linear conversions (comedi_to_phys / comedi_from_phys with a linear range).
struct Converter {
  double min_v = -10.0;
  double max_v = 10.0;
  double maxdata = 65535.0;

  [[nodiscard]] double to_phys(std::uint32_t raw) const noexcept {
    return min_v + static_cast<double>(raw) * (max_v - min_v) / maxdata;
  }
  // Returns the code clamped to [0, maxdata]; `clamped` tells whether v was outside the range.
  [[nodiscard]] std::uint32_t from_phys(double v, bool& clamped) const noexcept {
    const double code = std::floor((v - min_v) / (max_v - min_v) * maxdata + 0.5);
    clamped = false;
    if (!(code >= 0.0)) {  // also NaN
      clamped = true;
      return 0;
    }
    if (code > maxdata) {
      clamped = true;
      return static_cast<std::uint32_t>(maxdata);
    }
    return static_cast<std::uint32_t>(code);
  }
};

Converter make_converter(const AnalogChannel& c, int bits) noexcept {
  return Converter{c.min_v, c.max_v,
                   static_cast<double>((std::uint64_t{1} << static_cast<unsigned>(bits)) - 1)};
}

}  // namespace

struct SimDaq::Impl {
  Impl(const BeamModel& model, const AmplifiersParams& amplifiers, const DaqParams& daq_params,
       const SimParams& sim_params, double period)
      : plant(model, sim_params),
        daq(daq_params),
        sim(sim_params),
        period_s(period),
        motor_gain(amplifiers.motor.gain_v_per_v),
        pzt_gain(amplifiers.pzt.gain_v_per_v),
        rng(sim_params.seed) {}

  // Standard normal by Box-Muller with the second variate cached: no allocation, and the
  // sequence is the same on every standard library (std::normal_distribution's is not).
  double gaussian() noexcept {
    if (has_spare) {
      has_spare = false;
      return spare;
    }
    constexpr double kTwoPow53 = 9007199254740992.0;
    const double u1 = (static_cast<double>(rng() >> 11) + 1.0) / kTwoPow53;  // (0, 1]
    const double u2 = static_cast<double>(rng() >> 11) / kTwoPow53;          // [0, 1)
    const double r = std::sqrt(-2.0 * std::log(u1));
    spare = r * std::sin(2.0 * std::numbers::pi * u2);
    has_spare = true;
    return r * std::cos(2.0 * std::numbers::pi * u2);
  }

  [[nodiscard]] bool fault_active(SimFaultKind kind) const noexcept {
    return sim.fault.kind == kind && time_s() >= sim.fault.at_s - 1e-9 * period_s;
  }
  [[nodiscard]] double time_s() const noexcept { return static_cast<double>(samples) * period_s; }

  void advance() noexcept {
    const double vm = held_motor_daq_v * motor_gain;
    const double vp = held_pzt_daq_v * pzt_gain;
    plant.step_period(vm, vp, substeps);
    valid_substeps = substeps.size();
    ++samples;
  }

  // ADC of one input: value in volts after conversion, saturation flag from the code.
  double convert_input(double v, const Converter& c, bool& saturated) const noexcept {
    saturated = false;
    if (daq.ideal) return v;
    bool clamped = false;
    const std::uint32_t raw = c.from_phys(v, clamped);
    saturated = raw == 0 || static_cast<double>(raw) == c.maxdata;
    return c.to_phys(raw);
  }

  void apply_fault(SimFaultChannel channel, double& v, bool& saturated,
                   const Converter& c) noexcept {
    if (sim.fault.channel != channel) return;
    if (fault_active(SimFaultKind::kRail)) {
      v = daq.ideal ? c.max_v : c.to_phys(static_cast<std::uint32_t>(c.maxdata));
      saturated = true;
    } else if (fault_active(SimFaultKind::kNan)) {
      v = std::numeric_limits<double>::quiet_NaN();
    } else if (fault_active(SimFaultKind::kStuck)) {
      if (!stuck_captured) {
        stuck_captured = true;
        stuck_value = v;
        stuck_saturated = saturated;
      }
      v = stuck_value;
      saturated = stuck_saturated;
    }
  }

  SimPlant plant;
  DaqParams daq;
  SimParams sim;
  double period_s;
  double motor_gain;
  double pzt_gain;
  Converter theta_adc, vib_adc, motor_dac, pzt_dac;
  std::vector<PlantTruth> substeps;
  std::size_t valid_substeps = 0;
  std::uint64_t samples = 0;  // periods advanced
  bool first_read = true;
  bool real_time = false;
  double held_motor_daq_v = 0.0;
  double held_pzt_daq_v = 0.0;
  std::mt19937_64 rng;
  bool has_spare = false;
  double spare = 0.0;
  bool stuck_captured = false;
  double stuck_value = 0.0;
  bool stuck_saturated = false;
};

SimDaq::SimDaq(const BeamModel& model, const AmplifiersParams& amplifiers, const DaqParams& daq,
               const SimParams& sim, double period_s, const SimDaqOptions& options)
    : Daq(amplifiers) {
  if (!(period_s > 0.0) || !std::isfinite(period_s)) {
    throw std::invalid_argument("loop.period_ms (" + num(period_s * 1e3) +
                                ") must be finite and > 0");
  }
  if (!(sim.substep_ms > 0.0) || !std::isfinite(sim.substep_ms)) {
    throw std::invalid_argument("sim.substep_ms (" + num(sim.substep_ms) +
                                ") must be finite and > 0");
  }
  const double ratio = period_s / (sim.substep_ms * 1e-3);
  const double whole = std::round(ratio);
  if (whole < 1.0 || std::abs(ratio - whole) > 1e-9 * ratio || whole > 1e6) {
    throw std::invalid_argument("loop.period_ms (" + num(period_s * 1e3) +
                                ") must be a whole number (1..1e6) of sim.substep_ms (" +
                                num(sim.substep_ms) + ")");
  }
  if (daq.resolution_bits < 1 || daq.resolution_bits > 31) {
    throw std::invalid_argument("daq.resolution_bits (" + std::to_string(daq.resolution_bits) +
                                ") must be in 1..31");
  }
  check_channel("daq.theta_in", daq.theta_in);
  check_channel("daq.strain_in", daq.strain_in);
  check_channel("daq.motor_out", daq.motor_out);
  check_channel("daq.pzt_out", daq.pzt_out);
  check_amplifier("amplifiers.motor", amplifiers.motor);
  check_amplifier("amplifiers.pzt", amplifiers.pzt);
  if (!(sim.noise.theta_v >= 0.0) || !std::isfinite(sim.noise.theta_v)) {
    throw std::invalid_argument("sim.noise.theta_v (" + num(sim.noise.theta_v) +
                                ") must be finite and >= 0");
  }
  if (!(sim.noise.strain_v >= 0.0) || !std::isfinite(sim.noise.strain_v)) {
    throw std::invalid_argument("sim.noise.strain_v (" + num(sim.noise.strain_v) +
                                ") must be finite and >= 0");
  }
  if (static_cast<unsigned>(sim.fault.kind) > static_cast<unsigned>(SimFaultKind::kSlowRead)) {
    throw std::invalid_argument("sim.fault.kind (" +
                                std::to_string(static_cast<unsigned>(sim.fault.kind)) +
                                ") is not a known fault kind");
  }
  if (sim.fault.channel != SimFaultChannel::kTheta &&
      sim.fault.channel != SimFaultChannel::kStrain) {
    throw std::invalid_argument("sim.fault.channel (" +
                                std::to_string(static_cast<unsigned>(sim.fault.channel)) +
                                ") is not a known channel");
  }
  if (!(sim.fault.at_s >= 0.0) || !std::isfinite(sim.fault.at_s)) {
    throw std::invalid_argument("sim.fault.at_s (" + num(sim.fault.at_s) +
                                ") must be finite and >= 0");
  }
  if (!(sim.fault.slow_read_ms >= 0.0) || !(sim.fault.slow_read_ms <= 60000.0)) {
    throw std::invalid_argument("sim.fault.slow_read_ms (" + num(sim.fault.slow_read_ms) +
                                ") must be in [0, 60000]");
  }
  impl_ = std::make_unique<Impl>(model, amplifiers, daq, sim, period_s);
  impl_->theta_adc = make_converter(daq.theta_in, daq.resolution_bits);
  impl_->vib_adc = make_converter(daq.strain_in, daq.resolution_bits);
  impl_->motor_dac = make_converter(daq.motor_out, daq.resolution_bits);
  impl_->pzt_dac = make_converter(daq.pzt_out, daq.resolution_bits);
  impl_->substeps.resize(static_cast<std::size_t>(whole));
  // Unprepared, step_period sub-steps one by one.
  if (options.lift_periods && whole <= SimPlant::kMaxLiftedSubsteps) {
    impl_->plant.prepare_period(static_cast<int>(whole));
  }
  // The held outputs start at what a 0 V write produces (half an LSB off zero on a bipolar
  // range, as on the real card after make_safe()).
  double vm = 0.0;
  double vp = 0.0;
  (void)do_write(0.0, 0.0, vm, vp);
}

SimDaq::~SimDaq() = default;

std::span<const PlantTruth> SimDaq::substeps() const noexcept {
  return {impl_->substeps.data(), impl_->valid_substeps};
}

PlantTruth SimDaq::truth() const noexcept { return impl_->plant.truth(); }

double SimDaq::time_s() const noexcept { return impl_->time_s(); }

void SimDaq::set_real_time(bool real_time) noexcept { impl_->real_time = real_time; }

const SimPlant& SimDaq::plant() const noexcept { return impl_->plant; }

int SimDaq::substeps_per_period() const noexcept {
  return static_cast<int>(impl_->substeps.size());
}

IoStatus SimDaq::do_read(DaqInputs& in) noexcept {
  Impl& s = *impl_;
  if (s.first_read) {
    s.first_read = false;
    s.substeps[0] = s.plant.truth();
    s.valid_substeps = 1;
  } else {
    s.advance();
  }
  // Draw both noise samples every read so the sequence does not depend on faults or settings.
  const double n_theta = s.gaussian() * s.sim.noise.theta_v;
  const double n_vib = s.gaussian() * s.sim.noise.strain_v;

  if (s.fault_active(SimFaultKind::kReadError)) return IoStatus::kReadError;
  if (s.fault_active(SimFaultKind::kSlowRead)) {
    if (!s.real_time) return IoStatus::kTimeout;
    const double ms = s.sim.fault.slow_read_ms;
    timespec ts{};
    ts.tv_sec = static_cast<time_t>(ms / 1000.0);
    ts.tv_nsec = static_cast<long>((ms - static_cast<double>(ts.tv_sec) * 1000.0) * 1e6);
    while (clock_nanosleep(CLOCK_MONOTONIC, 0, &ts, &ts) == EINTR) {
    }
  }

  bool theta_sat = false;
  bool vib_sat = false;
  double v_theta = s.convert_input(s.plant.v_theta_v() + n_theta, s.theta_adc, theta_sat);
  double v_vib = s.convert_input(s.plant.v_vib_v() + n_vib, s.vib_adc, vib_sat);
  s.apply_fault(SimFaultChannel::kTheta, v_theta, theta_sat, s.theta_adc);
  s.apply_fault(SimFaultChannel::kStrain, v_vib, vib_sat, s.vib_adc);
  in.v_theta_v = v_theta;
  in.v_vib_v = v_vib;
  in.theta_saturated = theta_sat;
  in.vib_saturated = vib_sat;
  return IoStatus::kOk;
}

IoStatus SimDaq::do_write(double motor_daq_v, double pzt_daq_v, double& motor_applied_daq_v,
                          double& pzt_applied_daq_v) noexcept {
  Impl& s = *impl_;
  if (s.fault_active(SimFaultKind::kWriteError)) {
    // The card did not take the write: the previous outputs stay on the amplifiers.
    motor_applied_daq_v = s.held_motor_daq_v;
    pzt_applied_daq_v = s.held_pzt_daq_v;
    return IoStatus::kWriteError;
  }
  if (!std::isfinite(motor_daq_v) || !std::isfinite(pzt_daq_v)) {
    motor_daq_v = 0.0;
    pzt_daq_v = 0.0;
  }
  bool clamped = false;
  if (s.daq.ideal) {
    s.held_motor_daq_v = motor_daq_v;
    s.held_pzt_daq_v = pzt_daq_v;
  } else {
    bool cm = false;
    bool cp = false;
    s.held_motor_daq_v = s.motor_dac.to_phys(s.motor_dac.from_phys(motor_daq_v, cm));
    s.held_pzt_daq_v = s.pzt_dac.to_phys(s.pzt_dac.from_phys(pzt_daq_v, cp));
    clamped = cm || cp;
  }
  motor_applied_daq_v = s.held_motor_daq_v;
  pzt_applied_daq_v = s.held_pzt_daq_v;
  return clamped ? IoStatus::kSaturated : IoStatus::kOk;
}

}  // namespace flexctl::hal
