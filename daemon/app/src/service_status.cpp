#include "flexctl/app/service_status.hpp"

#include <cstdio>
#include <string_view>

#include "flexctl/app/json.hpp"
#include "flexctl/app/run_json.hpp"
#include "flexctl/app/service_protocol.hpp"
#include "flexctl/mpc/units.hpp"
#include "flexctl/version.hpp"

namespace flexctl::app {

namespace {

std::string_view law_status_name(const RunSlot& slot, std::uint8_t status) noexcept {
  const auto names = slot.law_status_names();
  return status < names.size() ? names[status] : std::string_view("unknown");
}

std::string_view kind_name(JobKind k) noexcept {
  return k == JobKind::kIdentify ? "identify" : "run";
}

void write_progress(JsonWriter& j, const RunSlot& slot, const config::Config& cfg) {
  const runtime::RtLoop* l = slot.loop();
  const JobInfo& job = *slot.job();
  const runtime::LiveStatus s = l->live_status();
  j.key("progress").begin_object();
  j.key("running").value(s.running);
  j.key("sample").value(static_cast<unsigned long long>(s.sample));
  j.key("cycles").value(static_cast<unsigned long long>(s.cycles));
  j.key("elapsed_s").value(s.t_s);
  j.key("remaining_s");
  if (job.duration_s > 0) {
    j.value(std::max(0.0, job.duration_s - s.t_s));
  } else {
    j.null();  // until stopped
  }
  j.key("theta_deg").value(mpc::theta_deg_of(s.y[0], cfg.plant.potentiometer.gain_v_per_rad));
  j.key("vibration_v").value(s.y[1]);
  j.key("tip_mm").value(s.tip_mm);  // null (NaN) on hardware
  j.key("y_v").begin_array().value(s.y[0]).value(s.y[1]).end_array();
  j.key("u_applied_v").begin_array().value(s.u_applied[0]).value(s.u_applied[1]).end_array();
  j.key("setpoint_deg").value(s.setpoint_deg);
  j.key("supervisor").value(to_string(s.state));
  j.key("fault").value(to_string(s.fault));
  j.key("controlled").value(s.controlled);
  j.key("law_status").value(law_status_name(slot, s.law_status));
  if (const IdentificationRun* id = slot.identification()) {
    j.key("plan_step").value(describe_sample(id->plan(), static_cast<std::int64_t>(s.sample)));
  }
  j.key("overruns").value(static_cast<unsigned long long>(s.overruns));
  j.key("telemetry_dropped").value(static_cast<unsigned long long>(s.telemetry_dropped));
  j.key("wake_late_max_us").value(s.wake_late_max_us);
  j.key("compute_max_us").value(s.compute_max_us);
  j.end_object();
}

void write_last_fault(JsonWriter& j, const std::optional<JobSummary>& last) {
  j.key("last_fault");
  if (!last || last->fault.empty()) {
    j.null();
  } else {
    j.value(last->fault);
  }
}

}  // namespace

void write_job_json(JsonWriter& j, std::string_view key, const JobInfo& job) {
  j.key(key).begin_object();
  j.key("id").value(static_cast<unsigned long long>(job.id));
  j.key("kind").value(kind_name(job.kind));
  j.key("scheme").value(job_name(job));
  if (job.kind == JobKind::kRun) j.key("setpoint_deg").value(job.setpoint_deg);
  j.key("duration_s").value(job.duration_s);
  j.key("run_dir").value(job.dir.string());
  j.key(job.kind == JobKind::kIdentify ? "model_path" : "model")
      .value(job.model_path.empty() ? std::string("exact") : job.model_path.string());
}

std::string status_answer(const RunSlot& slot, const config::Config& cfg, bool text) {
  JsonWriter j;
  j.begin_object();
  j.key("ok").value(true).key("protocol").value(kProtocolVersion);
  j.key("state").value(to_string(slot.state()));
  j.key("backend").value(cfg.daq.backend);
  if (slot.job() && slot.loop() != nullptr) {
    write_job_json(j, "job", *slot.job());
    write_progress(j, slot, cfg);
    j.end_object();
  }
  const std::optional<JobSummary>& last = slot.last();
  if (last) {
    write_job_json(j, "last_run", last->job);
    j.key("exit").value(to_string(last->exit));
    j.key("faulted").value(last->faulted);
    j.key("outputs_zeroed").value(last->outputs_zeroed);
    if (last->job.kind == JobKind::kIdentify) j.key("model_written").value(last->model_written);
    write_loop_json(j, last->stats);
    if (last->run) {
      j.key("report").raw(run_report_json(*last->run));
    } else if (last->identify) {
      j.key("report").raw(last->identify->json);
      j.key("report_text").value(last->identify->text);
      j.key("exit_code").value(last->identify->exit_code);
    }
    j.end_object();
  }
  j.key("interrupted_runs").begin_array();
  for (const std::filesystem::path& d : slot.interrupted()) j.value(d.string());
  j.end_array();
  write_last_fault(j, last);
  if (text) j.key("text").value(status_line(slot, cfg));
  j.end_object();
  return j.str();
}

std::string subscribe_answer(const config::Config& cfg, double rate_hz) {
  JsonWriter j;
  j.begin_object().key("ok").value(true).key("subscribed").value(true);
  j.key("rate_hz").value(rate_hz);
  j.key("limits").begin_object();
  j.key("v_m_v").value(cfg.amplifiers.motor.limit_v);
  j.key("v_p_v").value(cfg.amplifiers.pzt.limit_v);
  j.key("theta_deg").value(cfg.supervisor.theta_limit_deg);
  j.end_object().end_object();
  return j.str();
}

std::string stream_event(const RunSlot& slot, const config::Config& cfg, std::uint64_t dropped) {
  JsonWriter j;
  j.begin_object().key("event").value("sample");
  j.key("state").value(to_string(slot.state()));
  if (slot.job() && slot.loop() != nullptr) {
    write_job_json(j, "job", *slot.job());
    write_progress(j, slot, cfg);
    j.end_object();
  } else {
    j.key("job").null();
  }
  write_last_fault(j, slot.last());
  j.key("dropped").value(static_cast<unsigned long long>(dropped));
  j.end_object();
  return j.str();
}

std::string hello_answer(const RunSlot& slot, const config::Config& cfg) {
  JsonWriter j;
  j.begin_object();
  j.key("ok").value(true).key("protocol").value(kProtocolVersion);
  j.key("server").value(std::string("flexctl ") + kVersion + " (" + kGitRevision + ")");
  j.key("backend").value(cfg.daq.backend);
  j.key("state").value(to_string(slot.state()));
  j.end_object();
  return j.str();
}

std::string status_line(const RunSlot& slot, const config::Config& cfg) {
  const double k_theta = cfg.plant.potentiometer.gain_v_per_rad;
  std::string t = "ok " + std::string(to_string(slot.state())) + " (" + cfg.daq.backend + ")";
  if (const runtime::RtLoop* l = slot.loop(); l != nullptr && slot.job()) {
    const JobInfo& job = *slot.job();
    const runtime::LiveStatus s = l->live_status();
    char buf[256];
    if (const IdentificationRun* id = slot.identification()) {
      std::snprintf(buf, sizeof buf,
                    ": identify, t %.2f of %.0f s (%s), theta %.2f deg, vibration %.4f V, "
                    "overruns %llu",
                    s.t_s, job.duration_s,
                    describe_sample(id->plan(), static_cast<std::int64_t>(s.sample)).c_str(),
                    mpc::theta_deg_of(s.y[0], k_theta), s.y[1],
                    static_cast<unsigned long long>(s.overruns));
    } else {
      std::snprintf(buf, sizeof buf,
                    ": %s to %g deg, t %.2f s, theta %.2f deg, vibration %.4f V, overruns %llu",
                    job_name(job).c_str(), job.setpoint_deg, s.t_s,
                    mpc::theta_deg_of(s.y[0], k_theta), s.y[1],
                    static_cast<unsigned long long>(s.overruns));
    }
    t += buf;
  }
  if (const std::optional<JobSummary>& last = slot.last()) {
    char buf[256];
    std::snprintf(buf, sizeof buf,
                  "; last run %s: %llu cycles, %llu overruns, wake p99 %.1f us, exit %s",
                  job_name(last->job).c_str(), static_cast<unsigned long long>(last->stats.cycles),
                  static_cast<unsigned long long>(last->stats.overruns),
                  last->stats.wake_latency_us.p99, std::string(to_string(last->exit)).c_str());
    t += buf;
    if (last->model_written) t += "; model " + last->job.model_path.string();
    if (!last->fault.empty()) t += "; fault " + last->fault;
  }
  return t;
}

}  // namespace flexctl::app
