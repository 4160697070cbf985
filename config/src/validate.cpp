#include "validate.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <initializer_list>
#include <numeric>
#include <string>
#include <string_view>
#include <utility>
#include <variant>
#include <vector>

#include "fields.hpp"
#include "flexctl/config/setpoint.hpp"

namespace flexctl::config::detail {
namespace {

/// Checks that involve more than one key. Each message names the keys and their values; the
/// location is that of the most recently layered key involved (the likely cause).
class Validator {
 public:
  Validator(const Config& c, const Origins& origins) : c_(c), origins_(origins) {}

  void run() const {
    const double period = c_.loop.period_ms;
    const double sub = c_.sim.substep_ms;
    if (sub > period) {
      fail({"sim.substep_ms", "loop.period_ms"},
           "sim.substep_ms (" + num(sub) + ") must be <= loop.period_ms (" + num(period) + ")");
    }
    // Decimal periods (0.1 ms) are not exact in binary: allow a relative rounding error.
    constexpr double kWholeTolerance = 1e-9;
    const double steps = period / sub;
    if (std::abs(steps - std::round(steps)) > kWholeTolerance * steps) {
      fail({"sim.substep_ms", "loop.period_ms"},
           "sim.substep_ms (" + num(sub) + ") must divide loop.period_ms (" + num(period) +
               ") into whole sub-steps (it gives " + derived(steps) + ")");
    }
    const double model_samples = c_.controller.model_length_s * 1000.0 / period;
    if (model_samples < 2.0) {
      fail({"controller.model_length_s", "loop.period_ms"},
           "controller.model_length_s (" + num(c_.controller.model_length_s) +
               ") must hold at least 2 samples of loop.period_ms (" + num(period) + ")");
    }

    check_geometry();
    check_daq();

    const auto& mh = c_.controller.move_horizon;
    const auto& ph = c_.controller.prediction_horizon;
    le_int("controller.move_horizon.motor", mh.motor, "controller.prediction_horizon.theta",
           ph.theta);
    le_int("controller.move_horizon.pzt", mh.pzt, "controller.prediction_horizon.vibration",
           ph.vibration);

    const auto& k = c_.controller.constraints;
    if (!(k.theta_min_deg < k.theta_max_deg)) {
      fail({"controller.constraints.theta_min_deg", "controller.constraints.theta_max_deg"},
           "controller.constraints.theta_min_deg (" + num(k.theta_min_deg) +
               ") must be < controller.constraints.theta_max_deg (" + num(k.theta_max_deg) + ")");
    }
    const double sp = c_.motion.setpoint_deg;
    const SetpointCheck setpoint = check_setpoint(c_, sp);
    if (setpoint.outside_constraints) {
      fail({"motion.setpoint_deg", "controller.constraints.theta_min_deg",
            "controller.constraints.theta_max_deg", "controller.constraints.enabled"},
           "motion.setpoint_deg (" + num(sp) +
               ") must lie within controller.constraints.theta_min_deg..theta_max_deg (" +
               num(k.theta_min_deg) + ".." + num(k.theta_max_deg) +
               ") while controller.constraints.enabled is true");
    }
    const double theta_limit = c_.supervisor.theta_limit_deg;
    if (setpoint.beyond_theta_limit) {
      fail({"motion.setpoint_deg", "supervisor.theta_limit_deg"},
           "|motion.setpoint_deg| (" + num(std::abs(sp)) +
               ") must be < supervisor.theta_limit_deg (" + num(theta_limit) + ")");
    }
    const auto& id = c_.identification;
    le_real("identification.travel_limit_deg", id.travel_limit_deg, "supervisor.theta_limit_deg",
            theta_limit);
    le_real("identification.motor_amplitude_v", id.motor_amplitude_v, "amplifiers.motor.limit_v",
            c_.amplifiers.motor.limit_v);
    le_real("identification.pzt_amplitude_v", id.pzt_amplitude_v, "amplifiers.pzt.limit_v",
            c_.amplifiers.pzt.limit_v);
  }

 private:
  /// A value as the user wrote it (exact).
  static std::string num(double v) { return format_real(v); }
  /// A computed value (a sum, a ratio): 15 digits hide the rounding of the arithmetic.
  static std::string derived(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.15g", v);
    return buf;
  }

  [[noreturn]] void fail(std::initializer_list<std::string_view> keys,
                         const std::string& message) const {
    Origin blamed;
    bool first = true;
    for (const std::string_view key : keys) {
      Origin o = origins_.of(key);
      if (first || o.layer > blamed.layer) blamed = std::move(o);
      first = false;
    }
    throw ConfigError(message + " (" + (blamed.where.empty() ? "built-in default" : blamed.where) +
                      ")");
  }

  void le_int(std::string_view a, int va, std::string_view b, int vb) const {
    if (va > vb) {
      fail({a, b}, std::string(a) + " (" + std::to_string(va) + ") must be <= " + std::string(b) +
                       " (" + std::to_string(vb) + ")");
    }
  }

  void le_real(std::string_view a, double va, std::string_view b, double vb) const {
    if (va > vb) {
      fail({a, b}, std::string(a) + " (" + num(va) + ") must be <= " + std::string(b) + " (" +
                       num(vb) + ")");
    }
  }

  void check_geometry() const {
    const double length = c_.plant.beam.length_m;
    const auto& sites = c_.plant.pzt.sites;
    for (std::size_t i = 0; i < sites.size(); ++i) {
      const std::string key = "plant.pzt.sites." + std::to_string(i);
      const double end = sites[i].start_m + sites[i].length_m;
      if (end > length) {
        fail({key + ".start_m", key + ".length_m", "plant.beam.length_m"},
             key + ".start_m + length_m (" + derived(end) + ") must be <= plant.beam.length_m (" +
                 num(length) + ")");
      }
    }
    // Films of different sites cannot occupy the same stretch of beam.
    std::vector<std::size_t> order(sites.size());
    std::iota(order.begin(), order.end(), std::size_t{0});
    std::sort(order.begin(), order.end(),
              [&](std::size_t a, std::size_t b) { return sites[a].start_m < sites[b].start_m; });
    for (std::size_t n = 1; n < order.size(); ++n) {
      const hal::PztSite& prev = sites[order[n - 1]];
      const hal::PztSite& next = sites[order[n]];
      if (next.start_m < prev.start_m + prev.length_m) {
        const std::string a = "plant.pzt.sites." + std::to_string(order[n]);
        const std::string b = "plant.pzt.sites." + std::to_string(order[n - 1]);
        fail({a + ".start_m", b + ".start_m", b + ".length_m"},
             a + " ([" + num(next.start_m) + ", " + derived(next.start_m + next.length_m) +
                 "] m) overlaps " + b + " ([" + num(prev.start_m) + ", " +
                 derived(prev.start_m + prev.length_m) + "] m)");
      }
    }
    // The sensor not selected is one --set plant.vibration_sensor away: keep it valid too.
    const auto& f = c_.plant.pvdf;
    if (!(f.start_m < f.end_m)) {
      const std::string message = "plant.pvdf.start_m (" + num(f.start_m) +
                                  ") must be < plant.pvdf.end_m (" + num(f.end_m) + ")";
      fail({"plant.pvdf.start_m", "plant.pvdf.end_m"}, message);
    }
    le_real("plant.pvdf.end_m", f.end_m, "plant.beam.length_m", length);
    le_real("plant.strain_gauge.station_m", c_.plant.strain_gauge.station_m, "plant.beam.length_m",
            length);
  }

  void check_daq() const {
    const std::pair<std::string_view, const hal::AnalogChannel*> channels[] = {
        {"daq.theta_in", &c_.daq.theta_in},
        {"daq.strain_in", &c_.daq.strain_in},
        {"daq.motor_out", &c_.daq.motor_out},
        {"daq.pzt_out", &c_.daq.pzt_out},
    };
    for (const auto& [name, ch] : channels) {
      if (!(ch->min_v < ch->max_v)) {
        const std::string lo = std::string(name) + ".min_v";
        const std::string hi = std::string(name) + ".max_v";
        fail({lo, hi},
             lo + " (" + num(ch->min_v) + ") must be < " + hi + " (" + num(ch->max_v) + ")");
      }
    }
    // Inputs share the analog-input subdevice and outputs the analog-output one.
    for (const auto& [a, b] : {std::pair{0, 1}, std::pair{2, 3}}) {
      if (channels[a].second->channel == channels[b].second->channel) {
        const std::string ka = std::string(channels[b].first) + ".channel";
        const std::string kb = std::string(channels[a].first) + ".channel";
        fail({ka, kb}, ka + " (" + std::to_string(channels[b].second->channel) +
                           ") must differ from " + kb + " (" +
                           std::to_string(channels[a].second->channel) + ")");
      }
    }
    if (c_.daq.ideal && c_.daq.backend != "sim") {
      fail({"daq.ideal", "daq.backend"},
           "daq.ideal (true) is a sim-only model and requires daq.backend sim, not " +
               c_.daq.backend);
    }
  }

  const Config& c_;
  const Origins& origins_;
};

}  // namespace

void resolve_seconds(Config& config, const Origins& origins) {
  const double period_ms = config.loop.period_ms;
  for (const SecondsAlternative& alt : seconds_alternatives()) {
    const auto& seconds = std::get<RealRef<Config>>(find_field(alt.seconds)->ref);
    const auto& samples = std::get<IntRef<Config>>(find_field(alt.samples)->ref);
    const double s = seconds.ref(config);
    if (s <= 0.0) continue;
    const double n = std::round(s * 1000.0 / period_ms);
    if (n < samples.range.min || n > samples.range.max) {
      const Origin o = origins.of(alt.seconds);
      throw ConfigError(std::string(alt.seconds) + " (" + format_real(s) + " s) is " +
                        format_real(n) + " samples of loop.period_ms (" + format_real(period_ms) +
                        "); " + std::string(alt.samples) + " must be in " +
                        std::to_string(samples.range.min) + ".." +
                        std::to_string(samples.range.max) + " (" +
                        (o.where.empty() ? "built-in default" : o.where) + ")");
    }
    samples.ref(config) = static_cast<int>(n);
  }
}

void validate(const Config& config, const Origins& origins) { Validator(config, origins).run(); }

}  // namespace flexctl::config::detail
