#include "flexctl/app/run_json.hpp"

#include <optional>
#include <string_view>

#include "flexctl/app/metrics.hpp"

namespace flexctl::app {

void write_loop_json(JsonWriter& w, const runtime::LoopStats& s) {
  const auto pct = [&w](std::string_view name, const runtime::Percentiles& p) {
    w.key(name).begin_object();
    w.key("p50").value(p.p50);
    w.key("p99").value(p.p99);
    w.key("max").value(p.max);
    w.end_object();
  };
  w.key("loop").begin_object();
  w.key("period_us").value(s.period_us);
  w.key("cycles").value(static_cast<unsigned long long>(s.cycles));
  w.key("overruns").value(static_cast<unsigned long long>(s.overruns));
  pct("wake_latency_us", s.wake_latency_us);
  pct("compute_us", s.compute_us);
  w.key("telemetry_dropped").value(static_cast<unsigned long long>(s.telemetry_dropped));
  w.key("exit").value(to_string(s.exit));
  w.key("fault").value(to_string(s.fault));
  w.key("sched_fifo").value(s.rt.sched_fifo);
  w.key("memory_locked").value(s.rt.memory_locked);
  w.key("helpers_off_cpu").value(s.rt.helpers_off_cpu);
  w.end_object();
}

void write_metrics_json(JsonWriter& w, const RunMetrics& m) {
  for (const MetricField& f : kMetricFields) {
    w.key(f.name);
    if (const std::optional<double> v = f.get(m)) {
      w.value(*v);
    } else {
      w.null();
    }
  }
}

void write_qp_json(JsonWriter& w, const std::array<std::uint64_t, mpc::kDmcStatusCount>& counts,
                   int max_iterations) {
  w.key("qp_status_counts").begin_object();
  for (int s = 0; s < mpc::kDmcStatusCount; ++s) {
    w.key(mpc::to_string(static_cast<mpc::DmcStatus>(s)))
        .value(static_cast<unsigned long long>(counts[static_cast<std::size_t>(s)]));
  }
  w.end_object();
  w.key("qp_max_iterations").value(static_cast<long long>(max_iterations));
}

}  // namespace flexctl::app
