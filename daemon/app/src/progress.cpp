#include "flexctl/app/progress.hpp"

#include <cstdio>
#include <stdexcept>

#include "flexctl/mpc/units.hpp"

namespace flexctl::app {

namespace {

double number(const JsonValue& o, std::string_view name) {
  const JsonValue* m = o.find(name);
  if (m == nullptr)
    throw std::runtime_error("the service's status has no \"" + std::string(name) + "\"");
  return m->is_number() ? m->as_number() : 0.0;
}

std::string text(const JsonValue& o, std::string_view name) {
  const JsonValue* m = o.find(name);
  return m != nullptr && m->is_string() ? m->as_string() : std::string();
}

}  // namespace

Progress progress_of(const runtime::LiveStatus& s, double k_theta_v_per_rad) {
  Progress p;
  p.t_s = s.t_s;
  p.theta_deg = mpc::theta_deg_of(s.y[0], k_theta_v_per_rad);
  p.vibration_v = s.y[1];
  p.setpoint_deg = s.setpoint_deg;
  p.state = std::string(to_string(s.state));
  p.overruns = s.overruns;
  return p;
}

Progress progress_of(const JsonValue& job) {
  const JsonValue* pr = job.find("progress");
  if (pr == nullptr || !pr->is_object()) {
    throw std::runtime_error("the service's status has no job progress");
  }
  Progress p;
  p.identify = text(job, "kind") == "identify";
  p.name = text(job, "scheme");
  p.duration_s = number(job, "duration_s");
  p.t_s = number(*pr, "elapsed_s");
  p.plan_step = text(*pr, "plan_step");
  p.theta_deg = number(*pr, "theta_deg");
  p.vibration_v = number(*pr, "vibration_v");
  p.setpoint_deg = number(*pr, "setpoint_deg");
  p.state = text(*pr, "supervisor");
  p.overruns = static_cast<unsigned long long>(number(*pr, "overruns"));
  return p;
}

std::string format_progress(const Progress& p) {
  char time[48];
  if (p.duration_s > 0) {
    std::snprintf(time, sizeof time, "%7.1f / %.0f s", p.t_s, p.duration_s);
  } else {
    std::snprintf(time, sizeof time, "%7.1f s", p.t_s);
  }
  char buf[256];
  if (p.identify) {
    std::snprintf(buf, sizeof buf, "\r\033[Kidentify t %s  %-18s theta %7.2f deg  vib %8.4f V  %s",
                  time, p.plan_step.c_str(), p.theta_deg, p.vibration_v, p.state.c_str());
  } else {
    std::snprintf(buf, sizeof buf,
                  "\r\033[Krun %-4s t %s  theta %7.2f deg -> %g  vib %8.4f V  %-6s overruns %llu",
                  p.name.c_str(), time, p.theta_deg, p.setpoint_deg, p.vibration_v, p.state.c_str(),
                  p.overruns);
  }
  return buf;
}

const char* clear_progress() noexcept { return "\r\033[K"; }

}  // namespace flexctl::app
