// flexctl sweep as a library: the --vary and --shard languages, the grid, the check of every
// point before a run, faults as results, and results that depend neither on the threads nor on
// the shards (merged back byte for byte), each run equal to a simulate run of its configuration.

#include "flexctl/app/sweep.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "flexctl/app/setup.hpp"
#include "flexctl/app/simulate.hpp"
#include "flexctl/app/sweep_json.hpp"
#include "flexctl/hal/beam_model.hpp"

namespace flexctl::app {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

/// Message of the std::exception that `f` throws, or "" if it throws none.
template <class F>
std::string message_of(F&& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return {};
}

SweepSpec spec_of(std::string preset, std::vector<std::string> vary,
                  std::vector<mpc::SchemeKind> schemes, int seeds, double duration_s,
                  std::vector<std::string> set = {}) {
  SweepSpec s;
  s.base.preset = std::move(preset);
  s.base.overrides = std::move(set);
  for (const std::string& v : vary) s.axes.push_back(parse_axis(v));
  s.schemes = std::move(schemes);
  s.seeds = seeds;
  s.duration_s = duration_s;
  return s;
}

// ---- --vary and --shard ------------------------------------------------------------------------

TEST(SweepAxis, LinearRangesEndOnTheirBoundsWithoutRoundOff) {
  EXPECT_THAT(parse_axis("loop.period_ms=0:1:5").values,
              ElementsAre("0", "0.25", "0.5", "0.75", "1"));
  // 0.1 + 2 x 0.1 is 0.30000000000000004 in doubles; 12 digits show 0.3.
  EXPECT_THAT(parse_axis("a.b=0.1:0.3:3").values, ElementsAre("0.1", "0.2", "0.3"));
  EXPECT_THAT(parse_axis("a.b=50:-50:3").values, ElementsAre("50", "0", "-50"));
  EXPECT_EQ(parse_axis(" motion.setpoint_deg =1:2:2").key, "motion.setpoint_deg");
}

TEST(SweepAxis, ListsSplitAtTheCommasOutsideBracketsAndQuotes) {
  EXPECT_THAT(parse_axis("controller.scheme=NC, MC ,PC").values, ElementsAre("NC", "MC", "PC"));
  EXPECT_THAT(parse_axis("plant.pzt.sites=[{start_m: 0.1, length_m: 0.02}],[]").values,
              ElementsAre("[{start_m: 0.1, length_m: 0.02}]", "[]"));
  EXPECT_THAT(parse_axis(R"(rig_name="a, \"b\"",'c,d',e)").values,
              ElementsAre(R"("a, \"b\"")", "'c,d'", "e"));
  // Not three numbers: a list of one value, which the configuration then judges.
  EXPECT_THAT(parse_axis("rig_name=a:b:c").values, ElementsAre("a:b:c"));
  EXPECT_THAT(parse_axis("loop.period_ms=10").values, ElementsAre("10"));
}

TEST(SweepAxis, MalformedTextIsRefusedWithTheArgument) {
  EXPECT_THAT(message_of([] { (void)parse_axis("loop.period_ms"); }),
              HasSubstr("--vary loop.period_ms: expected key.path=a:b:n"));
  EXPECT_THAT(message_of([] { (void)parse_axis("=1,2"); }), HasSubstr("key before '=' is empty"));
  EXPECT_THAT(message_of([] { (void)parse_axis("a.b=1,,2"); }), HasSubstr("value 2 is empty"));
  EXPECT_THAT(message_of([] { (void)parse_axis("a.b=0:1:1"); }), HasSubstr("n in [2, 10000]"));
  EXPECT_THAT(message_of([] { (void)parse_axis("a.b=0:1:20000"); }), HasSubstr("got 20000"));
  EXPECT_THAT(message_of([] { (void)parse_axis("a.b=1,2,1"); }), HasSubstr("1 is given twice"));
  EXPECT_THAT(message_of([] { (void)parse_axis("a.b=\"x,y"); }), HasSubstr("quote is not closed"));
}

TEST(SweepShard, ShardTextAndSlurmArrays) {
  EXPECT_EQ(parse_shard("3/8"), (Shard{3, 8}));
  EXPECT_EQ(parse_shard("0/1"), (Shard{0, 1}));
  EXPECT_THAT(message_of([] { (void)parse_shard("8/8"); }), HasSubstr("i must be in [0, 7]"));
  EXPECT_THAT(message_of([] { (void)parse_shard("1/0"); }), HasSubstr("n must be in"));
  EXPECT_THAT(message_of([] { (void)parse_shard("one/2"); }), HasSubstr("expected i/n"));

  std::map<std::string, std::string> vars;
  const EnvLookup env = [&vars](const char* name) -> const char* {
    const auto it = vars.find(name);
    return it == vars.end() ? nullptr : it->second.c_str();
  };
  EXPECT_FALSE(shard_from_slurm(env).has_value());
  vars = {{"SLURM_ARRAY_TASK_ID", "2"}, {"SLURM_ARRAY_TASK_COUNT", "4"}};
  EXPECT_EQ(shard_from_slurm(env), (Shard{2, 4}));
  vars.insert({{"SLURM_ARRAY_TASK_MIN", "0"},
               {"SLURM_ARRAY_TASK_MAX", "3"},
               {"SLURM_ARRAY_TASK_STEP", "1"}});
  EXPECT_EQ(shard_from_slurm(env), (Shard{2, 4}));
  // Sparse arrays: the task id is no shard index.
  const std::map<std::string, std::string> dense = vars;
  for (const auto& [name, value] :
       std::map<std::string, std::string>{{"SLURM_ARRAY_TASK_MIN", "1"},
                                          {"SLURM_ARRAY_TASK_STEP", "2"},
                                          {"SLURM_ARRAY_TASK_MAX", "6"}}) {
    vars = dense;
    vars[name] = value;
    EXPECT_THAT(message_of([&] { (void)shard_from_slurm(env); }),
                HasSubstr(name + "=" + value + ": the task ids are shard indices only"))
        << name;
  }
  vars = {{"SLURM_ARRAY_TASK_ID", "4"}, {"SLURM_ARRAY_TASK_COUNT", "4"}};
  EXPECT_THAT(message_of([&] { (void)shard_from_slurm(env); }), HasSubstr("i must be in [0, 3]"));
  vars = {{"SLURM_ARRAY_TASK_ID", "1"}};
  EXPECT_THAT(message_of([&] { (void)shard_from_slurm(env); }), HasSubstr("must be set together"));
  vars = {{"SLURM_ARRAY_TASK_ID", "x"}, {"SLURM_ARRAY_TASK_COUNT", "4"}};
  EXPECT_THAT(message_of([&] { (void)shard_from_slurm(env); }),
              HasSubstr("SLURM_ARRAY_TASK_ID=x: not a non-negative integer"));
}

// ---- the grid ----------------------------------------------------------------------------------

TEST(SweepGrid, ProductWithTheFirstAxisSlowestAndSchemesInnermost) {
  const std::vector<SweepAxis> axes{parse_axis("a=1,2"), parse_axis("b=x,y,z")};
  const std::vector<SweepPoint> g = expand_grid(axes, {mpc::SchemeKind::kNC, mpc::SchemeKind::kMP});
  ASSERT_EQ(g.size(), 12U);
  const std::vector<std::vector<std::string>> values{{"1", "x"}, {"1", "y"}, {"1", "z"},
                                                     {"2", "x"}, {"2", "y"}, {"2", "z"}};
  for (std::size_t i = 0; i < g.size(); ++i) {
    EXPECT_EQ(g[i].index, i);
    EXPECT_EQ(g[i].setting, i / 2);
    EXPECT_EQ(g[i].values, values[i / 2]) << i;
    EXPECT_EQ(g[i].scheme, i % 2 == 0 ? mpc::SchemeKind::kNC : mpc::SchemeKind::kMP) << i;
  }
  EXPECT_THAT(point_overrides(axes, g[7]), ElementsAre("a=2", "b=x"));
  // No axes: the base configuration once per scheme.
  const std::vector<SweepPoint> one = expand_grid({}, {mpc::SchemeKind::kPC});
  ASSERT_EQ(one.size(), 1U);
  EXPECT_TRUE(one[0].values.empty());
}

TEST(SweepSummary, MeanAndSampleStdOverTheRunsThatDefineTheMetric) {
  std::vector<SweepRun> runs(5);
  const double tips[] = {1.0, 2.0, 3.0, 4.0};
  for (int i = 0; i < 4; ++i) {
    runs[static_cast<std::size_t>(i)].metrics = RunMetrics{};
    runs[static_cast<std::size_t>(i)].metrics->tip_max_14_15_mm = tips[i];
  }
  runs[0].metrics->damping_ratio_pct = 2.0;
  runs[4].status = RunStatus::kFault;  // no metrics: counts for none
  std::vector<const SweepRun*> ptrs;
  for (const SweepRun& r : runs) ptrs.push_back(&r);
  const std::vector<MetricSummary> s = summarize(ptrs);
  const auto at = [&s](std::string_view name) {
    return s[static_cast<std::size_t>(find_metric(name) - kMetricFields.data())];
  };
  EXPECT_EQ(at("tip_max_14_15_mm").n, 4U);
  EXPECT_DOUBLE_EQ(*at("tip_max_14_15_mm").mean, 2.5);
  EXPECT_DOUBLE_EQ(*at("tip_max_14_15_mm").std, std::sqrt(5.0 / 3.0));
  EXPECT_EQ(at("damping_ratio_pct").n, 1U);  // one value: a mean, no spread
  EXPECT_DOUBLE_EQ(*at("damping_ratio_pct").mean, 2.0);
  EXPECT_FALSE(at("damping_ratio_pct").std.has_value());
  EXPECT_EQ(at("rotation_time_s").n, 0U);
  EXPECT_FALSE(at("rotation_time_s").mean.has_value());
}

// ---- the plan: every point checked before any run ----------------------------------------------

TEST(SweepPlan, EveryPointIsCheckedBeforeAnyRunAndTheMessageNamesIt) {
  // The bad value is the last point's: the plan refuses the whole sweep, naming the point and,
  // as --set would, the key and the value.
  const std::string bad = message_of([] {
    const SweepPlan plan(
        spec_of("paper-simulation", {"loop.period_ms=10,20,0"}, {mpc::SchemeKind::kMP}, 1, 1.0));
  });
  EXPECT_THAT(bad, HasSubstr("sweep point loop.period_ms=0 (3 of 3)"));
  EXPECT_THAT(bad, HasSubstr("loop.period_ms (0) must be in (0, 1000] [ms]"));
  EXPECT_THAT(bad, HasSubstr("(--set loop.period_ms=0)"));
  EXPECT_THROW(SweepPlan(spec_of("paper-simulation", {"loop.period_ms=10,20,0"},
                                 {mpc::SchemeKind::kMP}, 1, 1.0)),
               config::ConfigError);
  const std::string unknown = message_of([] {
    const SweepPlan plan(spec_of("lab-rig", {"motion.setpoint_deg=10,20", "loop.perod_ms=5,10"},
                                 {mpc::SchemeKind::kMP}, 1, 1.0));
  });
  EXPECT_THAT(unknown, HasSubstr("sweep point motion.setpoint_deg=10, loop.perod_ms=5 (1 of 4)"));
  EXPECT_THAT(unknown, HasSubstr("did you mean loop.period_ms?"));
  // A cross-check between keys names the point too.
  EXPECT_THAT(message_of([] {
                const SweepPlan plan(spec_of("lab-rig", {"controller.move_horizon.motor=3,50"},
                                             {mpc::SchemeKind::kMP}, 1, 1.0));
              }),
              HasSubstr("sweep point controller.move_horizon.motor=50 (2 of 2): "
                        "controller.move_horizon.motor (50) must be <="));
}

TEST(SweepPlan, MisuseIsRefusedBeforeAnything) {
  const auto refused = [](SweepSpec s) { return message_of([&] { const SweepPlan p(s); }); };
  EXPECT_THAT(refused(spec_of("lab-rig", {}, {}, 1, 1.0)), HasSubstr("no scheme"));
  EXPECT_THAT(refused(spec_of("lab-rig", {}, {mpc::SchemeKind::kMP, mpc::SchemeKind::kMP}, 1, 1)),
              HasSubstr("MP is given twice"));
  EXPECT_THAT(refused(spec_of("lab-rig", {}, {mpc::SchemeKind::kMP}, 0, 1.0)),
              HasSubstr("--seeds 0 must be in [1, 10000]"));
  EXPECT_THAT(refused(spec_of("lab-rig", {}, {mpc::SchemeKind::kMP}, 1, 0.0)),
              HasSubstr("--duration"));
  EXPECT_THAT(refused(spec_of("lab-rig", {"a.b=1,2", "a.b=3"}, {mpc::SchemeKind::kMP}, 1, 1.0)),
              HasSubstr("--vary a.b is given twice"));
  EXPECT_THAT(refused(spec_of("lab-rig", {"loop.period_ms=5,10"}, {mpc::SchemeKind::kMP}, 1, 1.0,
                              {"loop.period_ms=20"})),
              HasSubstr("also set by --set loop.period_ms=20"));
  EXPECT_THAT(
      refused(spec_of("lab-rig", {"a.b=0:1:1000", "c.d=0:1:1000"}, {mpc::SchemeKind::kMP}, 2, 1.0)),
      HasSubstr("more than 1000000 runs"));
}

// ---- running -----------------------------------------------------------------------------------

// A run that faults is a result with its status and no metrics; the sweep goes on.
TEST(SweepRun, AFaultingPointIsRecordedAsAResult) {
  const SweepPlan plan(spec_of("lab-rig", {"sim.fault.kind=none,rail"}, {mpc::SchemeKind::kMP}, 2,
                               3.0, {"sim.fault.at_s=1"}));
  const SweepResult r = plan.run({}, 2);
  ASSERT_EQ(r.runs.size(), 4U);
  for (const SweepRun& run : r.runs) {
    if (run.point == 0) {
      EXPECT_EQ(run.status, RunStatus::kOk);
      EXPECT_TRUE(run.metrics.has_value());
      EXPECT_TRUE(run.fault.empty());
    } else {
      EXPECT_EQ(run.status, RunStatus::kFault);
      EXPECT_FALSE(run.metrics.has_value());
      EXPECT_THAT(run.fault, HasSubstr("sensor_rail at t = 1"));
    }
  }
  const std::string doc = sweep_json(r);
  EXPECT_THAT(doc, HasSubstr("\"status\":\"fault\",\"fault\":\"sensor_rail at t = 1"));
  EXPECT_THAT(doc, HasSubstr("\"metrics\":null"));
}

// Seeds: run s of a point uses the point's sim.seed + s, and is exactly the simulate run of its
// configuration (the base, the point's values, that seed): an independent path to each result.
TEST(SweepRun, EachRunIsTheSimulateRunOfItsConfigurationAndSeed) {
  const SweepPlan plan(spec_of("lab-rig", {"motion.setpoint_deg=30,45"},
                               {mpc::SchemeKind::kNC, mpc::SchemeKind::kMP}, 3, 16.0));
  const SweepResult r = plan.run({}, 2);
  ASSERT_EQ(r.runs.size(), 12U);
  config::LoadRequest base;
  base.preset = "lab-rig";
  const std::uint64_t seed = config::load(base).sim.seed;
  for (const SweepRun& run : r.runs) {
    const SweepPoint& p = plan.points()[run.point];
    config::LoadRequest req = base;
    req.overrides = point_overrides(plan.header().axes, p);
    req.overrides.push_back("sim.seed=" +
                            std::to_string(seed + static_cast<std::uint64_t>(run.seed_index)));
    const config::Config cfg = config::load(req);
    const hal::BeamModel plant(cfg.plant);
    const SimulationResult direct =
        simulate(cfg, plant, exact_step_models(plant, period_s(cfg), model_length_samples(cfg)),
                 p.scheme, 16.0, {}, {}, nullptr, {.samples = false, .trace = false});
    EXPECT_EQ(run.seed, cfg.sim.seed);
    ASSERT_EQ(run.status, RunStatus::kOk);
    for (const MetricField& f : kMetricFields) {
      EXPECT_EQ(f.get(*run.metrics), f.get(direct.metrics)) << f.name << " run " << run.point;
    }
  }
  // The noise differs between seeds, so the spread is real.
  EXPECT_NE(r.runs[0].metrics->tip_max_14_15_mm, r.runs[1].metrics->tip_max_14_15_mm);
}

class SweepDeterminism : public ::testing::Test {
 protected:
  // Noise (lab-rig), two axes, three schemes and three seeds: 36 runs of 15 s.
  SweepDeterminism()
      : plan_(spec_of("lab-rig", {"motion.setpoint_deg=30,60", "controller.pdt.theta_tau_s=0.5,2"},
                      {mpc::SchemeKind::kNC, mpc::SchemeKind::kPC, mpc::SchemeKind::kMP}, 3,
                      15.0)) {}
  SweepPlan plan_;
};

TEST_F(SweepDeterminism, ResultsDoNotDependOnTheNumberOfThreads) {
  const std::string one = sweep_json(plan_.run({}, 1));
  EXPECT_EQ(sweep_json(plan_.run({}, 2)), one);
  EXPECT_EQ(sweep_json(plan_.run({}, 5)), one);
}

TEST_F(SweepDeterminism, ShardsMergeToTheWholeRunByteForByte) {
  const SweepResult whole = plan_.run({}, 2);
  const std::string whole_json = sweep_json(whole);
  std::ostringstream whole_csv;
  write_sweep_csv(whole_csv, whole);
  // What the command does: each shard's JSON, read back, merged in any order.
  for (const int n : {2, 5, 36, 40}) {
    std::vector<SweepResult> parts;
    std::vector<std::string> names;
    for (int i = n - 1; i >= 0; --i) {
      const SweepResult shard = plan_.run({i, n}, 1 + i % 2);
      EXPECT_EQ(shard.runs.size(), plan_.run_count({i, n}));
      names.push_back("shard" + std::to_string(i) + ".json");
      parts.push_back(parse_sweep_json(sweep_json(shard), names.back()));
    }
    const SweepResult merged = merge_sweep_results(std::move(parts), names);
    EXPECT_EQ(sweep_json(merged), whole_json) << n << " shards";
    std::ostringstream merged_csv;
    write_sweep_csv(merged_csv, merged);
    EXPECT_EQ(merged_csv.str(), whole_csv.str()) << n << " shards";
  }
  // The whole run's file reads back to the same bytes.
  EXPECT_EQ(sweep_json(parse_sweep_json(whole_json, "whole.json")), whole_json);
}

TEST_F(SweepDeterminism, MergeRefusesWhatIsNotTheWholeSweep) {
  std::vector<std::string> docs;
  for (int i = 0; i < 3; ++i) docs.push_back(sweep_json(plan_.run({i, 3}, 2)));
  const auto merge = [](const std::vector<std::string>& texts) {
    std::vector<SweepResult> parts;
    std::vector<std::string> names;
    for (std::size_t i = 0; i < texts.size(); ++i) {
      names.push_back("part" + std::to_string(i));
      parts.push_back(parse_sweep_json(texts[i], names.back()));
    }
    return message_of([&] { (void)merge_sweep_results(std::move(parts), names); });
  };
  EXPECT_THAT(merge({docs[0], docs[2]}), HasSubstr("shards 1 of 3 are missing"));
  EXPECT_THAT(merge({docs[0], docs[1], docs[1], docs[2]}),
              HasSubstr("part2 and part1 both hold shard 1/3"));
  // A shard of another split, and one of another sweep.
  const std::string half = sweep_json(plan_.run({1, 2}, 2));
  EXPECT_THAT(merge({docs[0], half}), HasSubstr("part1: shard 1/2 of another split"));
  const SweepPlan other(
      spec_of("lab-rig", {"motion.setpoint_deg=30,60", "controller.pdt.theta_tau_s=0.5,2"},
              {mpc::SchemeKind::kNC, mpc::SchemeKind::kPC, mpc::SchemeKind::kMP}, 3, 10.0));
  EXPECT_THAT(merge({docs[0], docs[1], sweep_json(other.run({2, 3}, 2))}),
              HasSubstr("part2: not a shard of the sweep of part0 (duration_s)"));
  // A file that lost a run (the first of shard 0/2, whose points hold two runs each), or is
  // not a sweep's at all, is refused when read.
  std::string cut = sweep_json(plan_.run({0, 2}, 2));
  const std::size_t run = cut.find("{\"seed_index\"");
  cut.erase(run, cut.find("}},", run) + 3 - run);
  EXPECT_THAT(message_of([&] { (void)parse_sweep_json(cut, "cut.json"); }),
              HasSubstr("cut.json: the runs are not those of shard 0/2 (run 0 is missing)"));
  EXPECT_THAT(message_of([] { (void)parse_sweep_json("{\"runs\":[]}", "x.json"); }),
              HasSubstr("x.json: not a flexctl sweep result"));
  EXPECT_THAT(message_of([] { (void)parse_sweep_json("{\"sweep\":", "y.json"); }),
              HasSubstr("y.json: not a flexctl sweep result"));
}

TEST(SweepJson, CsvHasOneRowPerRunWithItsValuesAndNullsEmpty) {
  const SweepPlan plan(spec_of("lab-rig", {"sim.fault.kind=none,rail"}, {mpc::SchemeKind::kNC}, 1,
                               2.0, {"sim.fault.at_s=1"}));
  std::ostringstream csv;
  write_sweep_csv(csv, plan.run({}, 1));
  std::istringstream in(csv.str());
  std::vector<std::string> lines;
  for (std::string l; std::getline(in, l);) {
    if (!l.starts_with("#")) lines.push_back(l);
  }
  ASSERT_EQ(lines.size(), 3U);
  EXPECT_EQ(lines[0],
            "point,scheme,sim.fault.kind,seed_index,seed,status,tip_max_14_15_mm,"
            "tip_max_after_rotation_mm,damping_ratio_pct,theta_final_deg,rotation_time_s,"
            "motor_v_peak,pzt_v_peak,mean_angular_velocity_deg_s,fault");
  EXPECT_THAT(lines[1], ::testing::StartsWith("0,NC,none,0,42,ok,,,"));  // a 2 s run: no windows
  EXPECT_THAT(lines[2], ::testing::StartsWith("1,NC,rail,0,42,fault,,,,,,,,,sensor_rail at t = 1"));
}

}  // namespace
}  // namespace flexctl::app
