// The JSON form of a run's loop statistics: the object scripts read from `run --json` and
// `status` (`loop` with its fixed keys and units).

#include "flexctl/app/run_json.hpp"

#include <gtest/gtest.h>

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

}  // namespace
}  // namespace flexctl::app
