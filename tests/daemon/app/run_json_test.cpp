// The JSON form of a run's loop statistics: the object scripts read from `run --json` and
// `status` (`loop` with its fixed keys and units).

#include "flexctl/app/run_json.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <limits>

namespace flexctl::app {
namespace {

TEST(RunJson, LoopObjectCarriesEveryStatisticUnderItsKey) {
  runtime::LoopStats s;
  s.period_us = 2000.0;
  s.cycles = 50;
  s.overruns = 1;
  s.wake_latency_us = {.p50 = 12.0, .p99 = 40.0, .max = 55.0};
  s.compute_us = {.p50 = 3.0, .p99 = 7.0, .max = 9.0};
  s.telemetry_dropped = 0;
  s.exit = runtime::LoopExit::kDurationElapsed;
  s.fault = runtime::Fault::kNone;
  s.rt.sched_fifo = true;
  s.rt.memory_locked = false;
  s.rt.helpers_off_cpu = true;
  JsonWriter w;
  w.begin_object();
  write_loop_json(w, s);
  w.end_object();
  EXPECT_EQ(w.str(),
            "{\"loop\":{\"period_us\":2000,\"cycles\":50,\"overruns\":1,"
            "\"wake_latency_us\":{\"p50\":12,\"p99\":40,\"max\":55},"
            "\"compute_us\":{\"p50\":3,\"p99\":7,\"max\":9},\"telemetry_dropped\":0,"
            "\"exit\":\"duration_elapsed\",\"fault\":\"none\",\"sched_fifo\":true,"
            "\"memory_locked\":false,\"helpers_off_cpu\":true}}");
}

TEST(RunJson, PercentilesOfAnEmptyRunAreNull) {
  runtime::LoopStats s;  // nothing recorded: NaN percentiles
  JsonWriter w;
  w.begin_object();
  write_loop_json(w, s);
  w.end_object();
  EXPECT_NE(w.str().find("\"wake_latency_us\":{\"p50\":null,\"p99\":null,\"max\":null}"),
            std::string::npos)
      << w.str();
}

// The metrics object: every metric under its key in a fixed order, null where the run does not
// define it (the keys before mean_angular_velocity_deg_s are those simulate --json always had).
TEST(RunJson, MetricsObjectKeepsItsKeysInOrderAndUndefinedAsNull) {
  RunMetrics m;
  m.tip_max_14_15_mm = 0.25;
  m.damping_ratio_pct = 3.5;
  m.theta_final_deg = 45.0;
  m.motor_v_peak = 9.0;
  m.pzt_v_peak = 200.0;
  m.mean_angular_velocity_deg_s = 12.5;
  JsonWriter w;
  w.begin_object();
  write_metrics_json(w, m);
  w.end_object();
  EXPECT_EQ(w.str(),
            "{\"tip_max_14_15_mm\":0.25,\"tip_max_after_rotation_mm\":null,"
            "\"damping_ratio_pct\":3.5,\"theta_final_deg\":45,\"rotation_time_s\":null,"
            "\"motor_v_peak\":9,\"pzt_v_peak\":200,\"mean_angular_velocity_deg_s\":12.5}");
}

// Round-trip numbers read back to the same double (what lets a sweep's shards merge to the
// bytes of the whole run); the default keeps ten digits.
TEST(RunJson, RoundTripNumbersReadBackExactly) {
  const double values[] = {0.1, 1.0 / 3.0, 7.2012345678901234, -2.5e-300, 6.02214076e23, 45.0};
  for (const double v : values) {
    JsonWriter exact(JsonNumbers::kRoundTrip);
    exact.value(v);
    EXPECT_EQ(std::strtod(exact.str().c_str(), nullptr), v) << exact.str();
  }
  JsonWriter exact(JsonNumbers::kRoundTrip);
  exact.begin_array().value(0.1).value(45.0).value(std::nan("")).end_array();
  EXPECT_EQ(exact.str(), "[0.1,45,null]");
  JsonWriter ten;
  ten.value(1.0 / 3.0);
  EXPECT_EQ(ten.str(), "0.3333333333");
}

}  // namespace
}  // namespace flexctl::app
