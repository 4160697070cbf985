// Sweep benchmark (issue 18).
// - BM_Sweep/MP/jobs:<n> 200 runs of MP, 20 s each, on paper-simulation (50 setpoints from 20 to
//   70 deg x 4 seeds) the way `flexctl sweep --jobs n` runs them: the plan (every point loaded and
//   checked) and then the runs on n threads. Each repetition times one sweep and, just before it,
//   the single-thread baseline: kBaselineRuns of BM_Simulate/MP's 20 s run (the same call) one
//   after the other. Counters, reported as the median over the repetitions:
//   - x_real_time: simulated seconds per wall second of the whole sweep, plan included;
//   - x_single: that over the baseline's simulated seconds per wall second, both measured in the
//     same repetition, so that the load of a shared machine weighs on both;
//   - x_ideal: what n plain threads running the baseline's runs between them (no sweep at all)
//     reach over the baseline: the parallelism the machine gives at that moment. On a machine
//     whose other core is busy it is near 1, and x_single cannot exceed it;
//   - plan_ms: the plan's share of the sweep's wall time;
//   - rss_start_mb, rss_end_mb: the resident set when the 20th run ends and when the last does;
//     rss_growth_mb their difference (a sweep that kept something per run would grow with it).

#include <benchmark/benchmark.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "bench_clock.hpp"
#include "bench_setup.hpp"
#include "flexctl/app/sweep.hpp"
#include "flexctl/mpc/scheme.hpp"
#include "flexctl/runtime/rt.hpp"

namespace {

using flexctl::bench::Clock;

constexpr int kBaselineRuns = 50;
constexpr double kRunS = 20.0;
constexpr std::size_t kRssFirstMark = 20;  // runs done when rss_start_mb is taken

/// Resident set [MB] (/proc/self/statm).
double rss_mb() {
  long pages = 0;
  long resident = 0;
  if (FILE* f = std::fopen("/proc/self/statm", "r")) {
    if (std::fscanf(f, "%ld %ld", &pages, &resident) != 2) resident = 0;
    std::fclose(f);
  }
  return static_cast<double>(resident) * static_cast<double>(::sysconf(_SC_PAGESIZE)) / 1e6;
}

flexctl::app::SweepSpec mp_sweep() {
  flexctl::app::SweepSpec spec;
  spec.base.preset = "paper-simulation";
  spec.axes.push_back(flexctl::app::parse_axis("motion.setpoint_deg=20:70:50"));
  spec.schemes = {flexctl::mpc::SchemeKind::kMP};
  spec.seeds = 4;
  spec.duration_s = kRunS;
  return spec;
}

void sweep(benchmark::State& state, int jobs) {
  // As the command does: freed blocks stay mapped for the next run.
  flexctl::runtime::rt::retain_freed_heap();
  const flexctl::bench::Setup& s = flexctl::bench::setup_of("paper-simulation");
  double runs = 0.0;
  for (auto _ : state) {
    const auto b0 = Clock::now();
    for (int i = 0; i < kBaselineRuns; ++i) {
      auto r = flexctl::bench::simulate_20s(s, flexctl::mpc::SchemeKind::kMP);
      benchmark::DoNotOptimize(r.metrics.tip_max_14_15_mm);
    }
    const double baseline_s = std::chrono::duration<double>(Clock::now() - b0).count();
    const auto p0 = Clock::now();
    {
      std::vector<std::jthread> threads;
      for (int t = 0; t < jobs; ++t) {
        threads.emplace_back([&s, t, jobs] {
          for (int i = t; i < kBaselineRuns; i += jobs) {
            auto r = flexctl::bench::simulate_20s(s, flexctl::mpc::SchemeKind::kMP);
            benchmark::DoNotOptimize(r.metrics.tip_max_14_15_mm);
          }
        });
      }
    }
    const double ideal_s = std::chrono::duration<double>(Clock::now() - p0).count();

    double rss_start = 0.0;
    double rss_end = 0.0;
    const auto t0 = Clock::now();
    const flexctl::app::SweepPlan plan(mp_sweep());
    const auto t1 = Clock::now();
    const flexctl::app::SweepResult result =
        plan.run({}, jobs, [&](std::size_t done, std::size_t total, std::size_t) {
          if (done == kRssFirstMark) rss_start = rss_mb();
          if (done == total) rss_end = rss_mb();
        });
    const double sweep_s = std::chrono::duration<double>(Clock::now() - t0).count();
    state.SetIterationTime(sweep_s);
    benchmark::DoNotOptimize(result.runs.data());

    runs = static_cast<double>(result.runs.size());
    const double rate = runs * kRunS / sweep_s;
    state.counters["x_real_time"] = rate;
    state.counters["x_single"] = rate / (kBaselineRuns * kRunS / baseline_s);
    state.counters["x_ideal"] = baseline_s / ideal_s;
    state.counters["plan_ms"] = 1e3 * std::chrono::duration<double>(t1 - t0).count();
    state.counters["rss_start_mb"] = rss_start;
    state.counters["rss_end_mb"] = rss_end;
    state.counters["rss_growth_mb"] = rss_end - rss_start;
  }
  state.counters["runs"] = runs;
}

const bool kRegistered = [] {
  for (const int jobs : {1, 2}) {
    benchmark::RegisterBenchmark(("BM_Sweep/MP/jobs:" + std::to_string(jobs)).c_str(), sweep, jobs)
        ->Iterations(1)
        ->Repetitions(7)
        ->ReportAggregatesOnly(true)
        ->UseManualTime()
        ->Unit(benchmark::kMillisecond);
  }
  return true;
}();

}  // namespace
