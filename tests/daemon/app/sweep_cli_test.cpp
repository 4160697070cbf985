// flexctl sweep through the real binary (FLEXCTL_BINARY): a Slurm job array's shards merged by
// `sweep merge` into the bytes of the whole run, --jobs changing nothing, a bad point refused
// with exit code 2 before any run, sparse arrays refused, and the table, CSV and figure written.

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <utility>

#include "support/command.hpp"

namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::Not;

struct Result {
  int code = -1;
  std::string out;  // stdout
  std::string err;  // stderr
};

std::string read_text(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

class SweepCli : public ::testing::Test {
 protected:
  void SetUp() override {
    // The tests choose the shard themselves: a job array around ctest must not.
    for (const char* v : {"SLURM_ARRAY_TASK_ID", "SLURM_ARRAY_TASK_COUNT", "SLURM_ARRAY_TASK_MIN",
                          "SLURM_ARRAY_TASK_MAX", "SLURM_ARRAY_TASK_STEP"}) {
      ::unsetenv(v);
    }
    dir_ = fs::path(::testing::TempDir()) /
           ("flexctl_sweep_cli_test." + std::to_string(::getpid()) + "." +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  /// Runs flexctl with `args` (and `env` assignments before it), stdout and stderr apart.
  Result flexctl(const std::string& args, const std::string& env = {}) const {
    const fs::path err = dir_ / "stderr.txt";
    const std::string cmd =
        env + " " + std::string(FLEXCTL_BINARY) + " " + args + " 2>" + err.string();
    flexctl::test::CommandResult c = flexctl::test::run_command(cmd);
    return Result{c.code, std::move(c.out), read_text(err)};
  }

  fs::path dir_;
};

// Noise (lab-rig), two schemes, two values, two seeds: 8 runs of 15 s.
constexpr const char* kSweep =
    "sweep --scheme NC,MP --vary controller.pdt.theta_tau_s=0.5,2.5 --seeds 2 --duration 15";

TEST_F(SweepCli, SlurmArrayShardsMergeToTheWholeRunByteForByte) {
  const Result whole =
      flexctl(std::string(kSweep) + " --json --csv " + (dir_ / "whole.csv").string());
  ASSERT_EQ(whole.code, 0) << whole.err;
  std::string files;
  for (int i = 0; i < 3; ++i) {
    const std::string env = "SLURM_ARRAY_TASK_ID=" + std::to_string(i) +
                            " SLURM_ARRAY_TASK_COUNT=3 SLURM_ARRAY_TASK_MIN=0 "
                            "SLURM_ARRAY_TASK_MAX=2 SLURM_ARRAY_TASK_STEP=1";
    const Result part = flexctl(std::string(kSweep) + " --json", env);
    ASSERT_EQ(part.code, 0) << part.err;
    EXPECT_THAT(part.err, HasSubstr("shard " + std::to_string(i) + "/3 from SLURM_ARRAY_TASK_ID"));
    EXPECT_THAT(part.out, HasSubstr("\"shard\":{\"index\":" + std::to_string(i) + ",\"count\":3}"));
    const fs::path f = dir_ / ("part" + std::to_string(i) + ".json");
    std::ofstream(f) << part.out;
    files = f.string() + " " + files;  // in reverse: the order of the files does not matter
  }
  const Result merged =
      flexctl("sweep merge " + files + "--json --csv " + (dir_ / "merged.csv").string());
  ASSERT_EQ(merged.code, 0) << merged.err;
  EXPECT_EQ(merged.out, whole.out);
  EXPECT_EQ(read_text(dir_ / "merged.csv"), read_text(dir_ / "whole.csv"));
  EXPECT_THAT(whole.out, Not(HasSubstr("\"shard\"")));

  // --shard i/n is the same slice as the array's task i of n.
  const Result explicit_shard = flexctl(std::string(kSweep) + " --json --shard 1/3");
  EXPECT_EQ(explicit_shard.out, read_text(dir_ / "part1.json"));
  // A shard missing, or a run option given to merge, is a usage error.
  const Result missing = flexctl("sweep merge " + (dir_ / "part0.json").string());
  EXPECT_EQ(missing.code, 2);
  EXPECT_THAT(missing.err, HasSubstr("shards 1, 2 of 3 are missing"));
  const Result stray = flexctl("sweep merge " + (dir_ / "part0.json").string() + " --seeds 3");
  EXPECT_EQ(stray.code, 2);
  EXPECT_THAT(stray.err, HasSubstr("--seeds belongs to sweep"));
}

TEST_F(SweepCli, ResultsDoNotDependOnJobs) {
  const Result one = flexctl(std::string(kSweep) + " --json --jobs 1");
  const Result three = flexctl(std::string(kSweep) + " --json --jobs 3");
  ASSERT_EQ(one.code, 0) << one.err;
  ASSERT_EQ(three.code, 0) << three.err;
  EXPECT_EQ(one.out, three.out);
  EXPECT_THAT(three.err, HasSubstr("on 3 thread(s)"));
}

TEST_F(SweepCli, ABadPointIsRefusedBeforeAnyRun) {
  const fs::path csv = dir_ / "runs.csv";
  const Result r =
      flexctl("--preset paper-simulation sweep --scheme MP --vary loop.period_ms=10,20,0 --csv " +
              csv.string());
  EXPECT_EQ(r.code, 2);
  EXPECT_THAT(r.err, HasSubstr("sweep point loop.period_ms=0 (3 of 3): loop.period_ms (0) must "
                               "be in (0, 1000] [ms] (--set loop.period_ms=0)"));
  EXPECT_THAT(r.err, Not(HasSubstr("swept")));  // no run started
  EXPECT_FALSE(fs::exists(csv));
  const Result sparse = flexctl(kSweep,
                                "SLURM_ARRAY_TASK_ID=1 SLURM_ARRAY_TASK_COUNT=4 "
                                "SLURM_ARRAY_TASK_MIN=1 SLURM_ARRAY_TASK_MAX=4");
  EXPECT_EQ(sparse.code, 2);
  EXPECT_THAT(sparse.err, HasSubstr("SLURM_ARRAY_TASK_MIN=1: the task ids are shard indices only "
                                    "in a job array from 0 with step 1 (sbatch --array=0-3)"));
  const Result vary = flexctl("sweep --vary loop.period_ms");
  EXPECT_EQ(vary.code, 2);
  EXPECT_THAT(vary.err, HasSubstr("--vary loop.period_ms: expected key.path=a:b:n"));
  const Result x = flexctl("sweep --scheme MP --duration 1 --plot " + dir_.string() + " --x tip");
  EXPECT_EQ(x.code, 2);
  EXPECT_THAT(x.err, HasSubstr("--x tip: neither a varied key nor a metric"));
}

TEST_F(SweepCli, FaultsAreResultsInTheTableAndTheFigureIsWritten) {
  const fs::path plot = dir_ / "plot";
  const Result r = flexctl(
      "sweep --scheme NC,MP --vary sim.fault.kind=none,rail --set sim.fault.at_s=1 --duration 3 "
      "--plot " +
      plot.string() + " --metric motor_v_peak");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("runs that did not finish"));
  EXPECT_THAT(r.out, HasSubstr("point 2 NC, seed 42: fault: sensor_rail at t = 1"));
  EXPECT_THAT(r.err, HasSubstr("2 of 4 run(s) ended in a fault or a refused setup"));
  EXPECT_TRUE(fs::exists(plot / "sweep.json"));
  EXPECT_GT(fs::file_size(plot / "motor_v_peak_vs_sim.fault.kind.png"), 1000U);
  EXPECT_THAT(read_text(plot / "motor_v_peak_vs_sim.fault.kind.md"), HasSubstr("| NC | none |"));
}

}  // namespace
