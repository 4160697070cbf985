#pragma once

/// @file
/// Physical parameters of the flexible one-link rig (Hassan et al. 2007, Tables 1-3) and of the
/// simulated DAQ. Plain structs with in-class defaults: the defaults are the paper's values; the
/// presets in config/ override what differs. Field nesting mirrors the configuration key paths
/// (`plant.beam.length_m` is `PlantParams::beam.length_m`).

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

namespace flexctl::hal {

/// Aluminium beam, Table 1.
struct BeamParams {
  double density_kg_m3 = 2700.0;      ///< rho [kg / m^3]
  double youngs_modulus_pa = 6.9e10;  ///< E_b [N / m^2]
  double length_m = 1.0;              ///< L [m]
  double width_m = 0.035;             ///< W_b [m]
  double thickness_m = 0.0019;        ///< t_b [m]
};

/// DC motor and hub, Table 2.
struct HubParams {
  double inertia_kg_m2 = 0.14;                  ///< J_h, motor-fixture inertia [kg m^2]
  double viscous_friction_nm_s_per_rad = 0.95;  ///< B_m [N m s / rad]
  double torque_constant_nm_per_v = 0.06;       ///< k_u [N m / V] at the motor terminals
};

/// Joint potentiometer, Table 2.
struct PotentiometerParams {
  double gain_v_per_rad = 0.3979;  ///< k_theta [V / rad]
};

/// One PZT actuator site: films bonded on [start_m, start_m + length_m].
struct PztSite {
  double start_m = 0.075;   ///< r_s, distance from the hub [m]
  double length_m = 0.025;  ///< r_e - r_s [m]
  int films = 2;            ///< films at this site (1 = one side, 2 = both sides, wired to add)
  double polarity = 1.0;    ///< sgn(z_c) of the site as wired: +1 or -1
};

/// How the PZT passive stiffness enters K (Eq. 16).
enum class PztStiffnessModel : std::uint8_t {
  kFull,      ///< full matrix int_patch phi_i'' phi_j'' (modes are not orthogonal over a patch)
  kDiagonal,  ///< the paper's diagonal form (Eq. 16); kept to reproduce its claim
};

/// PZT actuator films, Table 3 (all films in parallel on one voltage v_p).
struct PztParams {
  double d31_m_per_v = 175e-12;       ///< d31 [C / N] = [m / V]
  double youngs_modulus_pa = 6.5e10;  ///< E_c [N / m^2]
  double width_m = 0.025;             ///< W_c [m]
  double thickness_m = 5e-4;          ///< t_c [m]
  double capacitance_f = 2e-8;        ///< C_c of one film [F] (not used by the mechanics)
  PztStiffnessModel stiffness = PztStiffnessModel::kFull;
  std::vector<PztSite> sites{PztSite{0.075, 0.025, 2, 1.0}, PztSite{0.15, 0.025, 2, 1.0}};
};

/// PVDF film sensor, Table 3 (the paper's simulation sensor). Cc is the printed 2.7e-6 F, which
/// sets the V_oc scale; a parallel-plate estimate of such a film gives about 9e-9 F.
struct PvdfParams {
  double d31_m_per_v = 23e-12;     ///< d31 [C / N]
  double youngs_modulus_pa = 2e9;  ///< E_c [N / m^2]
  double width_m = 0.035;          ///< W_c [m]
  double thickness_m = 2e-4;       ///< t_c [m]
  double capacitance_f = 2.7e-6;   ///< C_c [F], as printed in Table 3
  double start_m = 0.0;            ///< r_s [m]
  double end_m = 0.5;              ///< r_e [m]
  double polarity = 1.0;           ///< sgn(z_c)
};

/// Foil strain gauge in a bridge with an instrumentation amplifier (the rig's vibration sensor).
/// Output [V] = (t_b / 2) w''(r_g) * gauge_factor * bridge_factor * excitation_v * amplifier_gain.
struct StrainGaugeParams {
  double station_m = 0.05;           ///< r_g, gauge centre from the hub [m]
  double gauge_factor = 2.1;         ///< GF [-]
  double bridge_excitation_v = 5.0;  ///< V_ex [V]
  double bridge_factor = 0.25;       ///< output per (GF * strain * V_ex): 1/4 quarter bridge [-]
  double amplifier_gain = 2000.0;    ///< instrumentation amplifier gain [V / V]
};

/// Which sensor provides the vibration CV (y[1]).
enum class VibrationSensor : std::uint8_t { kPvdf, kStrainGauge };

/// Which omega_i enters H_ii = 2 zeta_i m_ii omega_i (Eq. 9).
enum class DampingModel : std::uint8_t {
  /// omega_i = sqrt(Ks_ii / M_ii) of the bare clamped-free beam, Ks the Eq. 8 stiffness without
  /// the PZT films (the paper's Eq. 9; baseline of both presets).
  kCantilever,
  /// omega_i = sqrt((Ks + K_P)_ii / M_ii): the diagonal estimate of the cantilever with its PZT
  /// films bonded (Eq. 16 stiffness); 7 % higher on mode 1 (1.66 Hz for 1.55 Hz) of the paper's
  /// beam.
  kCantileverWithFilms,
  kCoupled,  ///< modal damping of the coupled hub-beam modes (zeta on each coupled mode)
};

/// Scaling of the clamped-free mode shapes. Physics must not depend on it (tested).
enum class ModeNormalisation : std::uint8_t {
  kUnitTip,   ///< phi_i(L) = 1 (half the classical cosh - cos ... form, whose tip is 2)
  kUnitMass,  ///< rho A int phi_i^2 = 1
};

/// Gear nonlinearities the paper blames for the simulation/experiment mismatch.
struct GearParams {
  double backlash_rad = 0.0;          ///< total dead band between motor and hub [rad]; 0 = off
  double coulomb_friction_nm = 0.0;   ///< Coulomb friction torque at the hub [N m]; 0 = off
  double motor_inertia_kg_m2 = 0.01;  ///< motor-side inertia when backlash separates it [kg m^2]
  double contact_stiffness_nm_per_rad = 2000.0;  ///< gear mesh stiffness in contact [N m / rad]
};

/// The whole plant (sim backend). Mirrors `plant.*` in the configuration.
struct PlantParams {
  BeamParams beam;
  HubParams hub;
  PotentiometerParams potentiometer;
  int modes = 4;                ///< N assumed modes (1..10)
  double modal_damping = 0.01;  ///< zeta_i on every mode [-]
  DampingModel damping_model = DampingModel::kCantilever;
  ModeNormalisation mode_normalisation = ModeNormalisation::kUnitTip;
  PztParams pzt;
  PvdfParams pvdf;
  StrainGaugeParams strain_gauge;
  VibrationSensor vibration_sensor = VibrationSensor::kPvdf;
  GearParams gear;
};

/// One amplifier between a DAQ output and an actuator.
struct AmplifierParams {
  double gain_v_per_v = 1.0;  ///< actuator volts per DAQ volt [V / V]
  double limit_v = 1e9;       ///< |actuator voltage| limit [V]
};

/// Both amplifiers. Controller outputs are actuator volts; the DAQ writes actuator / gain.
struct AmplifiersParams {
  AmplifierParams motor{2.4, 24.0};
  AmplifierParams pzt{20.0, 200.0};
};

/// One analog channel of the DAQ card.
struct AnalogChannel {
  int channel = 0;       ///< channel number on the subdevice
  double min_v = -10.0;  ///< range low end [V]
  double max_v = 10.0;   ///< range high end [V]
};

/// The DAQ card as the controller sees it (both backends).
struct DaqParams {
  std::string backend = "sim";  ///< "sim" or "comedi"; never chosen silently
  int resolution_bits = 16;     ///< ADC/DAC resolution [bits]
  bool ideal = false;           ///< sim only: no codes, ranges or rails (paper-simulation)
  AnalogChannel theta_in{0, -10.0, 10.0};   ///< potentiometer input
  AnalogChannel strain_in{1, -10.0, 10.0};  ///< vibration sensor input
  AnalogChannel motor_out{0, -10.0, 10.0};  ///< motor amplifier command
  AnalogChannel pzt_out{1, -10.0, 10.0};    ///< PZT amplifier command
  std::string device = "/dev/comedi0";      ///< comedi device node
  std::string calibration_file;             ///< comedi softcal file; empty = default path
};

/// One ADC or DAC code of channel `ch` of `daq` [V]: its range over 2^resolution_bits codes; 0
/// on the simulator's ideal DAQ (`daq.ideal`), which passes values through without codes.
/// @note Real-time safe.
[[nodiscard]] inline double code_step_v(const DaqParams& daq, const AnalogChannel& ch) noexcept {
  if (daq.ideal) return 0.0;
  return (ch.max_v - ch.min_v) / std::ldexp(1.0, daq.resolution_bits);
}

/// Kinds of injected sim faults (`sim.fault.kind`).
enum class SimFaultKind : std::uint8_t {
  kNone,
  kStuck,
  kRail,
  kNan,
  kReadError,
  kWriteError,
  kSlowRead
};

/// Which input a sim fault hits (`sim.fault.channel`).
enum class SimFaultChannel : std::uint8_t { kTheta, kStrain };

/// Fault injection of the sim backend.
struct SimFaultParams {
  SimFaultKind kind = SimFaultKind::kNone;
  SimFaultChannel channel = SimFaultChannel::kTheta;
  double at_s = 0.0;           ///< time from which the fault is active [s]
  double slow_read_ms = 25.0;  ///< extra read latency of kSlowRead, real-time runs only [ms]
};

/// Sensor noise of the sim backend (Gaussian, seeded).
struct SimNoiseParams {
  double theta_v = 0.0;   ///< std dev on the potentiometer signal [V]
  double strain_v = 0.0;  ///< std dev on the vibration signal [V]
};

/// Simulation settings (`sim.*`).
struct SimParams {
  double substep_ms = 1.0;  ///< plant integration grid inside one Ts [ms]
  std::uint64_t seed = 42;  ///< noise generator seed
  SimNoiseParams noise;
  double motor_disturbance_v = 0.0;        ///< constant voltage added at the motor [V]
  double motor_disturbance_start_s = 0.0;  ///< from this time on [s]
  SimFaultParams fault;
};

}  // namespace flexctl::hal
