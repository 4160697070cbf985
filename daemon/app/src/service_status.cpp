#include "flexctl/app/service_status.hpp"

#include <cstdio>
#include <string_view>

#include "flexctl/app/json.hpp"
#include "flexctl/app/run_json.hpp"
#include "flexctl/mpc/units.hpp"

namespace flexctl::app {

namespace {

/// The state as the service names it: a stopping job is still "running" to its clients.
std::string_view state_name(const RunSlot& slot) noexcept {
  const SlotState s = slot.state();
  return s == SlotState::kStopping ? to_string(SlotState::kRunning) : to_string(s);
}

std::string_view law_status_name(const RunSlot& slot, std::uint8_t status) noexcept {
  const auto names = slot.law_status_names();
  return status < names.size() ? names[status] : std::string_view("unknown");
}

}  // namespace

std::string status_json(const RunSlot& slot, const config::Config& cfg) {
  const double k_theta = cfg.plant.potentiometer.gain_v_per_rad;
  JsonWriter j;
  j.begin_object();
  j.key("state").value(state_name(slot));
  j.key("backend").value(cfg.daq.backend);
  if (const runtime::RtLoop* l = slot.loop(); l != nullptr && slot.job()) {
    const JobInfo& job = *slot.job();
    const runtime::LiveStatus s = l->live_status();
    j.key("scheme").value(job_name(job));
    j.key("setpoint_deg").value(job.setpoint_deg);
    j.key("duration_s").value(job.duration_s);
    j.key("live").begin_object();
    j.key("running").value(s.running);
    j.key("cycles").value(static_cast<unsigned long long>(s.cycles));
    j.key("sample").value(static_cast<unsigned long long>(s.sample));
    j.key("t_s").value(s.t_s);
    j.key("theta_deg").value(mpc::theta_deg_of(s.y[0], k_theta));
    j.key("y_v").begin_array().value(s.y[0]).value(s.y[1]).end_array();
    j.key("u_applied_v").begin_array().value(s.u_applied[0]).value(s.u_applied[1]).end_array();
    j.key("supervisor").value(to_string(s.state));
    j.key("fault").value(to_string(s.fault));
    j.key("controlled").value(s.controlled);
    j.key("dmc_status").value(law_status_name(slot, s.law_status));
    j.key("overruns").value(static_cast<unsigned long long>(s.overruns));
    j.key("telemetry_dropped").value(static_cast<unsigned long long>(s.telemetry_dropped));
    j.key("wake_late_max_us").value(s.wake_late_max_us);
    j.key("compute_max_us").value(s.compute_max_us);
    j.end_object();
  }
  const std::optional<JobSummary>& last = slot.last();
  if (last) {
    j.key("last_run").begin_object();
    j.key("scheme").value(job_name(last->job));
    j.key("setpoint_deg").value(last->job.setpoint_deg);
    write_loop_json(j, last->stats);
    if (!last->telemetry.empty()) j.key("telemetry").value(last->telemetry.string());
    if (last->model_written) j.key("model").value(last->job.model_path.string());
    j.end_object();
  }
  j.key("last_fault");
  if (!last || last->fault.empty()) {
    j.null();
  } else {
    j.value(last->fault);
  }
  j.end_object();
  return j.str();
}

std::string status_text(const RunSlot& slot, const config::Config& cfg) {
  const double k_theta = cfg.plant.potentiometer.gain_v_per_rad;
  std::string t = "ok " + std::string(state_name(slot)) + " (" + cfg.daq.backend + ")";
  if (const runtime::RtLoop* l = slot.loop(); l != nullptr && slot.job()) {
    const JobInfo& job = *slot.job();
    const runtime::LiveStatus s = l->live_status();
    char buf[200];
    if (job.kind == JobKind::kIdentify) {
      std::snprintf(buf, sizeof buf, ": identify, t %.2f of %.0f s, theta %.2f deg, overruns %llu",
                    s.t_s, job.duration_s, mpc::theta_deg_of(s.y[0], k_theta),
                    static_cast<unsigned long long>(s.overruns));
    } else {
      std::snprintf(buf, sizeof buf, ": %s to %g deg, t %.2f s, theta %.2f deg, overruns %llu",
                    job_name(job).c_str(), job.setpoint_deg, s.t_s,
                    mpc::theta_deg_of(s.y[0], k_theta),
                    static_cast<unsigned long long>(s.overruns));
    }
    t += buf;
  }
  const std::optional<JobSummary>& last = slot.last();
  if (last) {
    char buf[200];
    std::snprintf(
        buf, sizeof buf, "; last run %s: %llu cycles, %llu overruns, wake p99 %.1f us, exit %s",
        job_name(last->job).c_str(), static_cast<unsigned long long>(last->stats.cycles),
        static_cast<unsigned long long>(last->stats.overruns), last->stats.wake_latency_us.p99,
        std::string(to_string(last->stats.exit)).c_str());
    t += buf;
    if (last->model_written) t += "; model " + last->job.model_path.string();
    if (!last->fault.empty()) t += "; fault " + last->fault;
  }
  return t;
}

}  // namespace flexctl::app
