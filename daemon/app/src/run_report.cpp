#include "flexctl/app/run_report.hpp"

#include <cstdio>
#include <limits>
#include <stdexcept>
#include <string_view>

#include "flexctl/app/run_json.hpp"

namespace flexctl::app {

void LawStatusCounter::push(const runtime::CycleRecord& rec) noexcept {
  if (!rec.controlled) return;
  if (rec.law_status < counts_.size()) ++counts_[rec.law_status];
  if (rec.law_iterations > max_iterations_) max_iterations_ = rec.law_iterations;
}

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// The one `runs` entry, shared by run --json and metrics.json.
void write_run_entry(JsonWriter& j, const RunReport& r, bool with_backend) {
  j.begin_object().key("scheme").value(r.scheme);
  if (with_backend) j.key("backend").value(r.backend);
  if (r.metrics) write_metrics_json(j, *r.metrics);
  write_qp_json(j, r.dmc_status_counts, r.max_qp_iterations);
  j.key("faulted").value(r.exit_code == 3);
  j.end_object();
}

// ---- reading a report back -------------------------------------------------------------------

[[noreturn]] void missing(std::string_view what) {
  throw std::runtime_error("the service's run report has no valid \"" + std::string(what) + "\"");
}

const JsonValue& member(const JsonValue& o, std::string_view name) {
  const JsonValue* m = o.find(name);
  if (m == nullptr) missing(name);
  return *m;
}

double number_or_nan(const JsonValue& o, std::string_view name) {
  const JsonValue& m = member(o, name);
  if (m.is_null()) return kNaN;  // the writer's NaN
  if (!m.is_number()) missing(name);
  return m.as_number();
}

std::optional<double> optional_number(const JsonValue& o, std::string_view name) {
  const JsonValue& m = member(o, name);
  if (m.is_null()) return std::nullopt;
  if (!m.is_number()) missing(name);
  return m.as_number();
}

std::uint64_t count(const JsonValue& o, std::string_view name) {
  const JsonValue& m = member(o, name);
  if (!m.is_number() || m.as_number() < 0) missing(name);
  return static_cast<std::uint64_t>(m.as_number());
}

const std::string& text(const JsonValue& o, std::string_view name) {
  const JsonValue& m = member(o, name);
  if (!m.is_string()) missing(name);
  return m.as_string();
}

bool flag(const JsonValue& o, std::string_view name) {
  const JsonValue& m = member(o, name);
  if (!m.is_bool()) missing(name);
  return m.as_bool();
}

runtime::Percentiles percentiles(const JsonValue& o, std::string_view name) {
  const JsonValue& p = member(o, name);
  if (!p.is_object()) missing(name);
  return {.p50 = number_or_nan(p, "p50"),
          .p99 = number_or_nan(p, "p99"),
          .max = number_or_nan(p, "max")};
}

template <class Enum, std::size_t N>
Enum parse_enum(const std::string& s, const Enum (&all)[N], std::string_view what) {
  for (const Enum e : all) {
    if (runtime::to_string(e) == s) return e;
  }
  missing(what);
}

constexpr runtime::LoopExit kExits[] = {
    runtime::LoopExit::kNotRun, runtime::LoopExit::kStopRequested,
    runtime::LoopExit::kSignal, runtime::LoopExit::kDurationElapsed,
    runtime::LoopExit::kFault,  runtime::LoopExit::kInternalError};

runtime::Fault parse_fault(const std::string& s) {
  for (int f = 0; f <= static_cast<int>(runtime::kLastFault); ++f) {
    if (runtime::to_string(static_cast<runtime::Fault>(f)) == s)
      return static_cast<runtime::Fault>(f);
  }
  missing("fault");
}

}  // namespace

std::string run_report_json(const RunReport& r) {
  JsonWriter j;
  j.begin_object().key("runs").begin_array();
  write_run_entry(j, r, true);
  j.end_array();
  write_loop_json(j, r.loop);
  j.key("exit").value(r.exit);
  j.key("fault");
  if (r.fault.empty()) {
    j.null();
  } else {
    j.value(r.fault);
  }
  j.key("outputs_zeroed").value(r.outputs_zeroed);
  j.key("run_dir").value(r.run_dir);
  j.key("telemetry").value(r.telemetry);
  j.key("model").value(r.model);
  j.end_object();
  return j.str();
}

std::string run_metrics_json(const RunReport& r) {
  JsonWriter j;
  j.begin_object().key("runs").begin_array();
  write_run_entry(j, r, false);
  j.end_array().end_object();
  return j.str();
}

RunReport run_report_from_json(const JsonValue& v) {
  if (!v.is_object()) missing("report");
  RunReport r;
  const JsonValue& runs = member(v, "runs");
  if (!runs.is_array() || runs.items().size() != 1) missing("runs");
  const JsonValue& run = runs.items()[0];
  r.scheme = text(run, "scheme");
  r.backend = text(run, "backend");
  if (run.find("theta_final_deg") != nullptr) {
    RunMetrics m;
    m.tip_max_14_15_mm = optional_number(run, "tip_max_14_15_mm");
    m.tip_max_after_rotation_mm = optional_number(run, "tip_max_after_rotation_mm");
    m.damping_ratio_pct = optional_number(run, "damping_ratio_pct");
    m.theta_final_deg = number_or_nan(run, "theta_final_deg");
    m.rotation_time_s = optional_number(run, "rotation_time_s");
    m.motor_v_peak = number_or_nan(run, "motor_v_peak");
    m.pzt_v_peak = number_or_nan(run, "pzt_v_peak");
    r.metrics = m;
  }
  const JsonValue& counts = member(run, "qp_status_counts");
  for (int s = 0; s < mpc::kDmcStatusCount; ++s) {
    r.dmc_status_counts[static_cast<std::size_t>(s)] =
        count(counts, mpc::to_string(static_cast<mpc::DmcStatus>(s)));
  }
  r.max_qp_iterations = static_cast<int>(count(run, "qp_max_iterations"));
  const JsonValue& loop = member(v, "loop");
  if (!loop.is_object()) missing("loop");
  r.loop.period_us = number_or_nan(loop, "period_us");
  r.loop.cycles = count(loop, "cycles");
  r.loop.overruns = count(loop, "overruns");
  r.loop.wake_latency_us = percentiles(loop, "wake_latency_us");
  r.loop.compute_us = percentiles(loop, "compute_us");
  r.loop.telemetry_dropped = count(loop, "telemetry_dropped");
  r.loop.exit = parse_enum(text(loop, "exit"), kExits, "exit");
  r.loop.fault = parse_fault(text(loop, "fault"));
  r.loop.rt.sched_fifo = flag(loop, "sched_fifo");
  r.loop.rt.memory_locked = flag(loop, "memory_locked");
  r.exit = text(v, "exit");
  r.exit_code = runtime::exit_code(r.loop.exit);
  if (const JsonValue& f = member(v, "fault"); f.is_string()) r.fault = f.as_string();
  r.outputs_zeroed = flag(v, "outputs_zeroed");
  r.run_dir = text(v, "run_dir");
  r.telemetry = text(v, "telemetry");
  r.model = text(v, "model");
  return r;
}

std::string format_run_report(const RunReport& r) {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "flexctl run %s on %s: %llu cycles, %llu overruns, wake latency p50 %.1f p99 %.1f "
                "max %.1f us, exit %s\n",
                r.scheme.c_str(), r.backend.c_str(), static_cast<unsigned long long>(r.loop.cycles),
                static_cast<unsigned long long>(r.loop.overruns), r.loop.wake_latency_us.p50,
                r.loop.wake_latency_us.p99, r.loop.wake_latency_us.max, r.exit.c_str());
  std::string out = buf;
  if (r.metrics) {
    const RunMetrics& m = *r.metrics;
    char tip[32] = "-";
    if (m.tip_max_14_15_mm) std::snprintf(tip, sizeof tip, "%.4f mm", *m.tip_max_14_15_mm);
    std::snprintf(buf, sizeof buf,
                  "  tip 14-15 s %s, theta final %.3f deg, |v_m| %.3g V, |v_p| %.3g V\n", tip,
                  m.theta_final_deg, m.motor_v_peak, m.pzt_v_peak);
    out += buf;
  }
  if (!r.fault.empty()) {
    out +=
        "  fault " + r.fault + (r.outputs_zeroed ? "; outputs at 0 V\n" : "; 0 V NOT confirmed\n");
  }
  out += "  run directory " + r.run_dir + "\n";
  return out;
}

}  // namespace flexctl::app
