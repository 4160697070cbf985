#include "fields.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>

#include "presets.hpp"
#include "yaml_tree.hpp"

namespace flexctl::config::detail {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

constexpr RealRange kAnyReal{};
constexpr RealRange kPositive{0.0, kInf, true, false, false};
constexpr RealRange kNonNegative{0.0, kInf, false, false, false};
constexpr RealRange kSign{-1.0, 1.0, false, false, true};
constexpr RealRange closed(double lo, double hi) { return {lo, hi, false, false, false}; }
/// (lo, hi]
constexpr RealRange above(double lo, double hi) { return {lo, hi, true, false, false}; }
constexpr IntRange ints(std::int64_t lo, std::int64_t hi) { return {lo, hi}; }
constexpr IntRange at_least(std::int64_t lo) { return {lo, std::numeric_limits<int>::max()}; }

using mpc::kSchemeNames;
constexpr std::string_view kPdtShapeNames[] = {"first_order", "critically_damped"};
constexpr std::string_view kCorrectionNames[] = {"bias", "slope", "observer"};
constexpr std::string_view kDampingModelNames[] = {"cantilever", "cantilever_with_films",
                                                   "coupled"};
constexpr std::string_view kNormalisationNames[] = {"unit_tip", "unit_mass"};
constexpr std::string_view kStiffnessNames[] = {"full", "diagonal"};
constexpr std::string_view kSensorNames[] = {"pvdf", "strain_gauge"};
constexpr std::string_view kRealtimeNames[] = {"enforce", "best_effort"};
constexpr std::string_view kFaultKindNames[] = {"none",       "stuck",       "rail",     "nan",
                                                "read_error", "write_error", "slow_read"};
constexpr std::string_view kFaultChannelNames[] = {"theta", "strain"};
constexpr std::string_view kBackendNames[] = {"sim", "comedi"};

// Each enumeration's names must cover exactly its enumerators (they are contiguous from 0).
static_assert(std::size(kSchemeNames) == static_cast<std::size_t>(mpc::SchemeKind::kMIMO) + 1);
static_assert(std::size(kPdtShapeNames) ==
              static_cast<std::size_t>(mpc::PdtShape::kCriticallyDamped) + 1);
static_assert(std::size(kCorrectionNames) ==
              static_cast<std::size_t>(mpc::Correction::kObserver) + 1);
static_assert(std::size(kDampingModelNames) ==
              static_cast<std::size_t>(hal::DampingModel::kCoupled) + 1);
static_assert(std::size(kNormalisationNames) ==
              static_cast<std::size_t>(hal::ModeNormalisation::kUnitMass) + 1);
static_assert(std::size(kStiffnessNames) ==
              static_cast<std::size_t>(hal::PztStiffnessModel::kDiagonal) + 1);
static_assert(std::size(kSensorNames) ==
              static_cast<std::size_t>(hal::VibrationSensor::kStrainGauge) + 1);
static_assert(std::size(kRealtimeNames) ==
              static_cast<std::size_t>(RealtimePolicy::kBestEffort) + 1);
static_assert(std::size(kFaultKindNames) ==
              static_cast<std::size_t>(hal::SimFaultKind::kSlowRead) + 1);
static_assert(std::size(kFaultChannelNames) ==
              static_cast<std::size_t>(hal::SimFaultChannel::kStrain) + 1);

/// Pairs of keys for one setting, samples or seconds (fields.hpp).
constexpr SecondsAlternative kSecondsAlternatives[] = {
    {"controller.prediction_horizon.theta", "controller.prediction_horizon.theta_s"},
    {"controller.prediction_horizon.vibration", "controller.prediction_horizon.vibration_s"},
    {"controller.move_horizon.motor", "controller.move_horizon.motor_s"},
    {"controller.move_horizon.pzt", "controller.move_horizon.pzt_s"},
};

Choices backend_choices() { return kBackendNames; }
Choices preset_choices() { return builtin_preset_names(); }

/// Most PZT sites a configuration may list (the rig has two; the plant assembles K_P per site).
constexpr std::size_t kMaxPztSites = 16;

// The key path and the accessor come from the same tokens, so they cannot drift apart.
// clang-format off
#define FLEXCTL_REF(Root, Type, member) [](Root& r) -> Type& { return r.member; }
#define FLEXCTL_REAL(Root, member, unit, doc, range) \
  Field<Root>{#member, unit, doc, RealRef<Root>{FLEXCTL_REF(Root, double, member), range}}
#define FLEXCTL_INT(Root, member, unit, doc, range) \
  Field<Root>{#member, unit, doc, IntRef<Root>{FLEXCTL_REF(Root, int, member), range}}
#define FLEXCTL_U64(Root, member, doc) \
  Field<Root>{#member, "", doc, U64Ref<Root>{FLEXCTL_REF(Root, std::uint64_t, member)}}
#define FLEXCTL_BOOL(Root, member, doc) \
  Field<Root>{#member, "", doc, BoolRef<Root>{FLEXCTL_REF(Root, bool, member)}}
#define FLEXCTL_STRING(Root, member, doc, choices, allow_empty)                         \
  Field<Root>{#member, "", doc,                                                         \
              StringRef<Root>{FLEXCTL_REF(Root, std::string, member), choices, allow_empty}}
#define FLEXCTL_ENUM(Root, member, doc, names)                                          \
  Field<Root>{#member, "", doc,                                                         \
              EnumRef<Root>{[](Root& r) { return static_cast<int>(r.member); },         \
                            [](Root& r, int v) {                                        \
                              r.member = static_cast<decltype(r.member)>(v);            \
                            },                                                          \
                            names}}
#define FLEXCTL_SITES(Root, member, doc, max_items)                                     \
  Field<Root>{#member, "", doc,                                                         \
              SiteListRef<Root>{FLEXCTL_REF(Root, std::vector<hal::PztSite>, member),   \
                                max_items}}
// clang-format on

#define REAL(member, unit, doc, range) FLEXCTL_REAL(Config, member, unit, doc, range)
#define INT(member, unit, doc, range) FLEXCTL_INT(Config, member, unit, doc, range)
#define BOOL(member, doc) FLEXCTL_BOOL(Config, member, doc)
#define ENUM(member, doc, names) FLEXCTL_ENUM(Config, member, doc, names)

const ConfigField kConfigFields[] = {
    FLEXCTL_STRING(Config, preset, "built-in preset the values start from", preset_choices, false),
    FLEXCTL_STRING(Config, rig_name, "name of the rig in telemetry and model files", nullptr,
                   false),

    REAL(plant.beam.density_kg_m3, "kg / m^3", "rho, beam density", kPositive),
    REAL(plant.beam.youngs_modulus_pa, "Pa", "E_b, beam Young's modulus", kPositive),
    REAL(plant.beam.length_m, "m", "L, beam length", kPositive),
    REAL(plant.beam.width_m, "m", "W_b, beam width", kPositive),
    REAL(plant.beam.thickness_m, "m", "t_b, beam thickness", kPositive),
    REAL(plant.hub.inertia_kg_m2, "kg m^2", "J_h, motor-fixture inertia", kPositive),
    REAL(plant.hub.viscous_friction_nm_s_per_rad, "N m s / rad", "B_m, viscous friction",
         kNonNegative),
    REAL(plant.hub.torque_constant_nm_per_v, "N m / V", "k_u, torque per motor volt", kPositive),
    REAL(plant.potentiometer.gain_v_per_rad, "V / rad", "k_theta, potentiometer gain", kPositive),
    INT(plant.modes, "", "N, assumed modes", ints(1, 10)),
    REAL(plant.modal_damping, "", "zeta_i on every mode", closed(0.0, 1.0)),
    ENUM(plant.damping_model,
         "which omega_i enters H_ii = 2 zeta_i m_ii omega_i: the bare cantilever's (Eq. 9), the "
         "cantilever's with the PZT films' stiffness, or zeta on the coupled hub-beam modes",
         kDampingModelNames),
    ENUM(plant.mode_normalisation,
         "scaling of the mode shapes, phi_i(L) = 1 or rho A int phi_i^2 = 1 (physics does not "
         "depend on it)",
         kNormalisationNames),
    REAL(plant.pzt.d31_m_per_v, "m / V", "d31 of the PZT films", kPositive),
    REAL(plant.pzt.youngs_modulus_pa, "Pa", "E_c of the PZT films", kPositive),
    REAL(plant.pzt.width_m, "m", "W_c of the PZT films", kPositive),
    REAL(plant.pzt.thickness_m, "m", "t_c of the PZT films", kPositive),
    REAL(plant.pzt.capacitance_f, "F", "C_c of one PZT film", kPositive),
    ENUM(plant.pzt.stiffness, "PZT passive stiffness K_P: full matrix or the paper's diagonal",
         kStiffnessNames),
    FLEXCTL_SITES(Config, plant.pzt.sites, "PZT sites, films on [start_m, start_m + length_m]",
                  kMaxPztSites),
    REAL(plant.pvdf.d31_m_per_v, "m / V", "d31 of the PVDF film", kPositive),
    REAL(plant.pvdf.youngs_modulus_pa, "Pa", "E_c of the PVDF film", kPositive),
    REAL(plant.pvdf.width_m, "m", "W_c of the PVDF film", kPositive),
    REAL(plant.pvdf.thickness_m, "m", "t_c of the PVDF film", kPositive),
    REAL(plant.pvdf.capacitance_f, "F", "C_c of the PVDF film (Table 3 prints 2.7e-6)", kPositive),
    REAL(plant.pvdf.start_m, "m", "r_s, film start from the hub", kNonNegative),
    REAL(plant.pvdf.end_m, "m", "r_e, film end from the hub", kPositive),
    REAL(plant.pvdf.polarity, "", "sgn(z_c) of the film", kSign),
    REAL(plant.strain_gauge.station_m, "m", "r_g, gauge centre from the hub", kNonNegative),
    REAL(plant.strain_gauge.gauge_factor, "", "GF", kPositive),
    REAL(plant.strain_gauge.bridge_excitation_v, "V", "V_ex, bridge excitation", kPositive),
    REAL(plant.strain_gauge.bridge_factor, "",
         "bridge output per GF * strain * V_ex (quarter bridge 0.25)", above(0.0, 1.0)),
    REAL(plant.strain_gauge.amplifier_gain, "V / V", "instrumentation amplifier gain", kPositive),
    ENUM(plant.vibration_sensor, "sensor of the vibration CV", kSensorNames),
    REAL(plant.gear.backlash_rad, "rad", "total gear dead band (0 = off)", kNonNegative),
    REAL(plant.gear.coulomb_friction_nm, "N m", "Coulomb friction at the hub (0 = off)",
         kNonNegative),
    REAL(plant.gear.motor_inertia_kg_m2, "kg m^2", "motor-side inertia when backlash separates it",
         kPositive),
    REAL(plant.gear.contact_stiffness_nm_per_rad, "N m / rad", "gear mesh stiffness in contact",
         kPositive),

    REAL(amplifiers.motor.gain_v_per_v, "V / V", "motor volts per DAQ volt", kPositive),
    REAL(amplifiers.motor.limit_v, "V", "|motor voltage| limit", kPositive),
    REAL(amplifiers.pzt.gain_v_per_v, "V / V", "PZT volts per DAQ volt", kPositive),
    REAL(amplifiers.pzt.limit_v, "V", "|PZT voltage| limit", kPositive),

    FLEXCTL_STRING(Config, daq.backend, "DAQ backend (never chosen silently)", backend_choices,
                   false),
    INT(daq.resolution_bits, "bits", "ADC/DAC resolution", ints(1, 24)),
    BOOL(daq.ideal, "sim only: no codes, ranges or rails"),
    INT(daq.theta_in.channel, "", "potentiometer input channel", ints(0, 255)),
    REAL(daq.theta_in.min_v, "V", "potentiometer input range low end", kAnyReal),
    REAL(daq.theta_in.max_v, "V", "potentiometer input range high end", kAnyReal),
    INT(daq.strain_in.channel, "", "vibration sensor input channel", ints(0, 255)),
    REAL(daq.strain_in.min_v, "V", "vibration input range low end", kAnyReal),
    REAL(daq.strain_in.max_v, "V", "vibration input range high end", kAnyReal),
    INT(daq.motor_out.channel, "", "motor amplifier output channel", ints(0, 255)),
    REAL(daq.motor_out.min_v, "V", "motor output range low end", kAnyReal),
    REAL(daq.motor_out.max_v, "V", "motor output range high end", kAnyReal),
    INT(daq.pzt_out.channel, "", "PZT amplifier output channel", ints(0, 255)),
    REAL(daq.pzt_out.min_v, "V", "PZT output range low end", kAnyReal),
    REAL(daq.pzt_out.max_v, "V", "PZT output range high end", kAnyReal),
    FLEXCTL_STRING(Config, daq.device, "comedi device node", nullptr, false),
    FLEXCTL_STRING(Config, daq.calibration_file, "comedi softcal file (empty = default path)",
                   nullptr, true),

    REAL(sim.substep_ms, "ms", "plant integration step inside one period", above(0.0, 1000.0)),
    FLEXCTL_U64(Config, sim.seed, "noise generator seed"),
    REAL(sim.noise.theta_v, "V", "noise std dev on the potentiometer signal", kNonNegative),
    REAL(sim.noise.strain_v, "V", "noise std dev on the vibration signal", kNonNegative),
    REAL(sim.motor_disturbance_v, "V", "constant voltage added at the motor", kAnyReal),
    REAL(sim.motor_disturbance_start_s, "s", "time the motor disturbance starts", kNonNegative),
    ENUM(sim.fault.kind, "injected sim fault", kFaultKindNames),
    ENUM(sim.fault.channel, "input the fault hits", kFaultChannelNames),
    REAL(sim.fault.at_s, "s", "time from which the fault is active", kNonNegative),
    REAL(sim.fault.slow_read_ms, "ms", "extra read latency of slow_read (real-time runs)",
         closed(0.0, 10000.0)),

    REAL(loop.period_ms, "ms", "Ts, control period", above(0.0, 1000.0)),
    ENUM(loop.realtime, "without SCHED_FIFO / mlockall: refuse to start or warn", kRealtimeNames),
    INT(loop.priority, "", "SCHED_FIFO priority", ints(1, 99)),
    INT(loop.cpu, "", "CPU the RT thread is pinned to (-1 = no affinity)", ints(-1, 1023)),
    INT(loop.overrun_burst, "", "consecutive overruns that trip a fault", ints(1, 1000000)),

    REAL(motion.setpoint_deg, "deg", "theta_sp, joint angle setpoint", closed(-360.0, 360.0)),

    ENUM(controller.scheme, "control scheme (paper section 4, plus the centralised 2x2)",
         kSchemeNames),
    REAL(controller.model_length_s, "s", "Nm * Ts, step-response length kept", above(0.0, 600.0)),
    INT(controller.prediction_horizon.theta, "samples", "P for V_theta", ints(1, kMaxHorizon)),
    REAL(controller.prediction_horizon.theta_s, "s", "P for V_theta, instead of theta",
         above(0.0, 600.0)),
    INT(controller.prediction_horizon.vibration, "samples", "P for the vibration CV",
        ints(1, kMaxHorizon)),
    REAL(controller.prediction_horizon.vibration_s, "s",
         "P for the vibration CV, instead of vibration", above(0.0, 600.0)),
    INT(controller.move_horizon.motor, "samples", "nu for v_m", ints(1, kMaxHorizon)),
    REAL(controller.move_horizon.motor_s, "s", "nu for v_m, instead of motor", above(0.0, 600.0)),
    INT(controller.move_horizon.pzt, "samples", "nu for v_p", ints(1, kMaxHorizon)),
    REAL(controller.move_horizon.pzt_s, "s", "nu for v_p, instead of pzt", above(0.0, 600.0)),
    ENUM(controller.pdt.shape, "projected desired trajectory", kPdtShapeNames),
    REAL(controller.pdt.theta_tau_s, "s", "PDT time constant on V_theta (0 = setpoint step)",
         kNonNegative),
    REAL(controller.pdt.vibration_tau_s, "s", "PDT time constant on the vibration CV (0 = step)",
         kNonNegative),
    REAL(controller.output_weight.theta, "1 / V^2", "Q on V_theta rows", kNonNegative),
    REAL(controller.output_weight.vibration, "1 / V^2", "Q on vibration rows", kNonNegative),
    REAL(controller.move_suppression.motor, "", "rho_m: lambda_m = rho_m sum a_theta,m,k^2",
         kNonNegative),
    REAL(controller.move_suppression.pzt, "", "rho_p: lambda_p = rho_p sum a_vib,p,k^2",
         kNonNegative),
    ENUM(controller.correction, "disturbance correction (bias = Eqs. 30-31)", kCorrectionNames),
    REAL(controller.observer.disturbance_noise_v, "V",
         "observer: random-walk step of the v_m disturbance per sample", kPositive),
    REAL(controller.observer.input_noise_v, "V", "observer: unmodelled noise on every MV",
         kNonNegative),
    REAL(controller.observer.sensor_noise_v, "V", "observer: potentiometer noise std dev",
         kPositive),
    BOOL(controller.constraints.enabled, "false = the paper's unconstrained law"),
    REAL(controller.constraints.motor_rate_v, "V", "|du_m| per sample at the actuator", kPositive),
    REAL(controller.constraints.pzt_rate_v, "V", "|du_p| per sample at the actuator", kPositive),
    REAL(controller.constraints.theta_min_deg, "deg", "soft lower joint angle limit", kAnyReal),
    REAL(controller.constraints.theta_max_deg, "deg", "soft upper joint angle limit", kAnyReal),
    REAL(controller.constraints.vibration_limit_v, "V", "soft |vibration signal| limit", kPositive),
    REAL(controller.constraints.soft_penalty, "", "L1 penalty weight on soft-limit violations",
         kPositive),
    INT(controller.constraints.max_iterations, "", "active-set iteration cap per sample",
        ints(1, 100000)),

    REAL(supervisor.theta_limit_deg, "deg", "|theta| beyond this trips a fault", above(0.0, 360.0)),
    REAL(supervisor.vibration_limit_v, "V", "|vibration signal| beyond this trips a fault",
         kPositive),
    INT(supervisor.stuck_samples, "samples", "identical raw readings in a row that count as stuck",
        ints(2, 1000000)),
    INT(supervisor.qp_iteration_limit_burst, "samples",
        "QP iteration-limit samples in a row that trip a fault", ints(1, 1000000)),
    INT(supervisor.history_cycles, "cycles", "cycles kept for the fault report", ints(1, 1000000)),

    INT(telemetry.ring_capacity, "records",
        "SPSC ring size before records are dropped (and counted)", ints(16, 16777216)),
    INT(telemetry.keep_runs, "runs",
        "run directories the service keeps, oldest deleted first (0: no limit)", ints(0, 1000000)),
    FLEXCTL_U64(Config, telemetry.keep_bytes,
                "bytes of run directories the service keeps, oldest deleted first [bytes] "
                "(0: no limit)"),

    REAL(identification.motor_amplitude_v, "V", "v_m pulse amplitude at the actuator", kPositive),
    REAL(identification.pzt_amplitude_v, "V", "v_p step amplitude at the actuator", kPositive),
    REAL(identification.motor_pulse_s, "s", "v_m pulse width", kPositive),
    REAL(identification.hold_s, "s", "hold after each step", kPositive),
    REAL(identification.rest_s, "s", "rest before each step", kNonNegative),
    INT(identification.repeats, "", "repeats per MV", ints(1, 100)),
    REAL(identification.travel_limit_deg, "deg", "|theta| beyond this aborts the plan",
         above(0.0, 360.0)),
    BOOL(identification.prbs, "PRBS excitation instead of pulses"),
};

const SiteField kSiteFields[] = {
    FLEXCTL_REAL(hal::PztSite, start_m, "m", "r_s, distance from the hub", kNonNegative),
    FLEXCTL_REAL(hal::PztSite, length_m, "m", "r_e - r_s", kPositive),
    FLEXCTL_INT(hal::PztSite, films, "", "films at this site (1 = one side, 2 = both sides)",
                ints(1, 2)),
    FLEXCTL_REAL(hal::PztSite, polarity, "", "sgn(z_c) of the site as wired", kSign),
};

#undef REAL
#undef INT
#undef BOOL
#undef ENUM
#undef FLEXCTL_REAL
#undef FLEXCTL_INT
#undef FLEXCTL_U64
#undef FLEXCTL_BOOL
#undef FLEXCTL_STRING
#undef FLEXCTL_ENUM
#undef FLEXCTL_SITES
#undef FLEXCTL_REF

std::string join(Choices names) {
  std::string out;
  for (const std::string_view n : names) {
    if (!out.empty()) out += '|';
    out += n;
  }
  return out;
}

std::string lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

}  // namespace

std::span<const ConfigField> config_fields() { return kConfigFields; }
std::span<const SecondsAlternative> seconds_alternatives() { return kSecondsAlternatives; }

const SecondsAlternative* seconds_alternative_of(std::string_view path) {
  for (const SecondsAlternative& a : kSecondsAlternatives) {
    if (a.samples == path || a.seconds == path) return &a;
  }
  return nullptr;
}
std::span<const SiteField> site_fields() { return kSiteFields; }

const ConfigField* find_field(std::string_view path) {
  for (const ConfigField& f : kConfigFields) {
    if (f.path == path) return &f;
  }
  return nullptr;
}

const SiteField* find_site_field(std::string_view name) {
  for (const SiteField& s : kSiteFields) {
    if (s.path == name) return &s;
  }
  return nullptr;
}

std::string site_key_list() {
  std::string out;
  for (const SiteField& s : kSiteFields) {
    out += (out.empty() ? "" : ", ") + std::string(s.path);
  }
  return out;
}

bool is_section(std::string_view path) {
  if (path.empty()) return true;
  for (const ConfigField& f : kConfigFields) {
    if (f.path.size() > path.size() && f.path.starts_with(path) && f.path[path.size()] == '.') {
      return true;
    }
  }
  return false;
}

std::vector<std::string> children_of(std::string_view path) {
  std::vector<std::string> out;
  for (const ConfigField& f : kConfigFields) {
    std::string_view rest = f.path;
    if (!path.empty()) {
      if (!(rest.size() > path.size() && rest.starts_with(path) && rest[path.size()] == '.')) {
        continue;
      }
      rest.remove_prefix(path.size() + 1);
    }
    const std::string child(rest.substr(0, rest.find('.')));
    if (std::find(out.begin(), out.end(), child) == out.end()) out.push_back(child);
  }
  return out;
}

std::string join_path(std::string_view parent, std::string_view child) {
  if (parent.empty()) return std::string(child);
  return std::string(parent) + "." + std::string(child);
}

std::string list_of(const std::vector<std::string>& names) {
  std::string out;
  for (const std::string& n : names) out += (out.empty() ? "" : ", ") + n;
  return out;
}

std::string format_real(double v) {
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  std::string s(buf, r.ptr);
  // to_chars writes 5e-04 and 6.9e+10; 5e-4 and 6.9e10 read back to the same double.
  if (const std::size_t e = s.find('e'); e != std::string::npos) {
    std::size_t d = e + 1;
    if (s[d] == '+') {
      s.erase(d, 1);
    } else if (s[d] == '-') {
      ++d;
    }
    while (d + 1 < s.size() && s[d] == '0') s.erase(d, 1);
  }
  return s;
}

template <class Root>
std::string range_text(const Field<Root>& field) {
  return std::visit(
      Overload{
          [](const RealRef<Root>& r) -> std::string {
            const RealRange& g = r.range;
            if (g.sign_only) return "-1 or 1";
            const bool lo = std::isfinite(g.min);
            const bool hi = std::isfinite(g.max);
            if (lo && hi) {
              return std::string("in ") + (g.min_open ? "(" : "[") + format_real(g.min) + ", " +
                     format_real(g.max) + (g.max_open ? ")" : "]");
            }
            if (lo) return (g.min_open ? "> " : ">= ") + format_real(g.min);
            if (hi) return (g.max_open ? "< " : "<= ") + format_real(g.max);
            return "";
          },
          [](const IntRef<Root>& r) -> std::string {
            if (r.range.max == std::numeric_limits<int>::max()) {
              return ">= " + std::to_string(r.range.min);
            }
            return "in " + std::to_string(r.range.min) + ".." + std::to_string(r.range.max);
          },
          [](const U64Ref<Root>&) -> std::string {
            return "in 0.." + std::to_string(std::numeric_limits<std::uint64_t>::max());
          },
          [](const BoolRef<Root>&) -> std::string { return "true|false"; },
          [](const StringRef<Root>& r) -> std::string {
            return r.choices != nullptr ? join(r.choices()) : "";
          },
          [](const EnumRef<Root>& r) -> std::string { return join(r.names); },
          [](const SiteListRef<Root>& r) -> std::string {
            return "at most " + std::to_string(r.max_items) + " sites";
          },
      },
      field.ref);
}

template <class Root>
std::string expected(const Field<Root>& field) {
  const std::string unit = field.unit.empty() ? "" : " [" + std::string(field.unit) + "]";
  const std::string range = range_text(field);
  return std::visit(
      Overload{
          [&](const RealRef<Root>& r) -> std::string {
            if (r.range.sign_only) return "-1 or 1";
            return "a finite number" + (range.empty() ? "" : " " + range) + unit;
          },
          [&](const IntRef<Root>&) -> std::string { return "an integer " + range + unit; },
          [&](const U64Ref<Root>&) -> std::string { return "an integer " + range; },
          [&](const BoolRef<Root>&) -> std::string { return "true or false"; },
          [&](const StringRef<Root>& r) -> std::string {
            if (r.choices != nullptr) return "one of " + range;
            return r.allow_empty ? "a string" : "a non-empty string";
          },
          [&](const EnumRef<Root>&) -> std::string { return "one of " + range; },
          [&](const SiteListRef<Root>& r) -> std::string {
            return "a sequence of at most " + std::to_string(r.max_items) + " mappings {" +
                   site_key_list() + "}";
          },
      },
      field.ref);
}

template <class Root>
std::string format_value(Root& root, const Field<Root>& field) {
  return std::visit(
      Overload{
          [&](const RealRef<Root>& r) { return format_real(r.ref(root)); },
          [&](const IntRef<Root>& r) { return std::to_string(r.ref(root)); },
          [&](const U64Ref<Root>& r) { return std::to_string(r.ref(root)); },
          [&](const BoolRef<Root>& r) { return std::string(r.ref(root) ? "true" : "false"); },
          [&](const StringRef<Root>& r) {
            // Choices are identifiers and read back plain; free text is always quoted.
            return r.choices != nullptr ? r.ref(root) : quote(r.ref(root));
          },
          [&](const EnumRef<Root>& r) {
            const int v = r.get(root);
            return v >= 0 && static_cast<std::size_t>(v) < r.names.size()
                       ? std::string(r.names[static_cast<std::size_t>(v)])
                       : std::to_string(v);
          },
          [&](const SiteListRef<Root>& r) {
            std::string out = "[";
            for (hal::PztSite& site : r.ref(root)) {
              out += out.size() > 1 ? ", {" : "{";
              bool first = true;
              for (const SiteField& s : kSiteFields) {
                out += first ? "" : ", ";
                first = false;
                out += std::string(s.path) + ": " + format_value(site, s);
              }
              out += "}";
            }
            return out + "]";
          },
      },
      field.ref);
}

template <class Root>
bool same_value(Root& a, Root& b, const Field<Root>& field) {
  return std::visit(Overload{
                        [&](const RealRef<Root>& r) {
                          const double x = r.ref(a);
                          const double y = r.ref(b);
                          return x == y || (std::isnan(x) && std::isnan(y));
                        },
                        [&](const IntRef<Root>& r) { return r.ref(a) == r.ref(b); },
                        [&](const U64Ref<Root>& r) { return r.ref(a) == r.ref(b); },
                        [&](const BoolRef<Root>& r) { return r.ref(a) == r.ref(b); },
                        [&](const StringRef<Root>& r) { return r.ref(a) == r.ref(b); },
                        [&](const EnumRef<Root>& r) { return r.get(a) == r.get(b); },
                        [&](const SiteListRef<Root>& r) {
                          std::vector<hal::PztSite>& x = r.ref(a);
                          std::vector<hal::PztSite>& y = r.ref(b);
                          if (x.size() != y.size()) return false;
                          for (std::size_t i = 0; i < x.size(); ++i) {
                            for (const SiteField& s : kSiteFields) {
                              if (!same_value(x[i], y[i], s)) return false;
                            }
                          }
                          return true;
                        },
                    },
                    field.ref);
}

template std::string expected(const ConfigField&);
template std::string expected(const SiteField&);
template std::string range_text(const ConfigField&);
template std::string range_text(const SiteField&);
template std::string format_value(Config&, const ConfigField&);
template std::string format_value(hal::PztSite&, const SiteField&);
template bool same_value(Config&, Config&, const ConfigField&);
template bool same_value(hal::PztSite&, hal::PztSite&, const SiteField&);

std::size_t edit_distance(std::string_view a, std::string_view b) {
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diag = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (a[i - 1] == b[j - 1] ? 0u : 1u)});
      diag = up;
    }
  }
  return row[b.size()];
}

std::string closest(std::string_view word, std::span<const std::string> candidates) {
  // Typos are short; a long word is no typo and would make the distance quadratic in it.
  constexpr std::size_t kMaxWord = 64;
  if (word.empty() || word.size() > kMaxWord) return "";
  const std::string w = lower(word);
  std::string best;
  std::size_t best_d = std::numeric_limits<std::size_t>::max();
  for (const std::string& c : candidates) {
    const std::size_t d = edit_distance(w, lower(c));
    if (d < best_d) {
      best_d = d;
      best = c;
    }
  }
  const std::size_t threshold = std::max<std::size_t>(2, w.size() / 3);
  if (best_d <= threshold) return best;
  // An abbreviation (`paper` for `paper-simulation`) is a typo too, if it is unambiguous.
  std::string prefixed;
  for (const std::string& c : candidates) {
    if (lower(c).starts_with(w)) {
      if (!prefixed.empty()) return "";
      prefixed = c;
    }
  }
  return prefixed;
}

std::vector<std::string> differences(const Config& a, const Config& b) {
  Config x = a;
  Config y = b;
  std::vector<std::string> out;
  for (const ConfigField& f : kConfigFields) {
    if (const auto* list = std::get_if<SiteListRef<Config>>(&f.ref)) {
      std::vector<hal::PztSite>& sx = list->ref(x);
      std::vector<hal::PztSite>& sy = list->ref(y);
      if (sx.size() != sy.size()) {
        out.push_back(std::string(f.path) + " (" + std::to_string(sx.size()) + " vs " +
                      std::to_string(sy.size()) + " sites)");
        continue;
      }
      for (std::size_t i = 0; i < sx.size(); ++i) {
        for (const SiteField& s : kSiteFields) {
          if (!same_value(sx[i], sy[i], s)) {
            out.push_back(std::string(f.path) + "." + std::to_string(i) + "." +
                          std::string(s.path));
          }
        }
      }
    } else if (!same_value(x, y, f)) {
      out.push_back(std::string(f.path) + " (" + format_value(x, f) + " vs " + format_value(y, f) +
                    ")");
    }
  }
  return out;
}

}  // namespace flexctl::config::detail
