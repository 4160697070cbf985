// The model file's round trip through the flexctl binary: identify on the simulated rig, then
// simulate --model with it, and every way a model file can be unfit (corrupted digit,
// truncation, another Ts, a missing pair, too short) refused with exit code 2 and a message
// that names the problem; identify's travel-limit abort exits 3 with 0 V outputs. A model
// identified with another sensor or other amplifier gains is refused by every command that
// takes --model unless --force, which names the settings in a warning; another rig name only
// warns.

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "support/command.hpp"

namespace {

namespace fs = std::filesystem;

using Result = flexctl::test::CommandResult;  // out: stdout and stderr

Result flexctl(const std::string& args) {
  return flexctl::test::run_command(std::string(FLEXCTL_BINARY) + " " + args + " 2>&1");
}

std::string read_text(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

void write_text(const fs::path& p, const std::string& s) { std::ofstream(p) << s; }

bool contains(const std::string& s, const std::string& what) {
  return s.find(what) != std::string::npos;
}

class IdentifyCli : public ::testing::Test {
 protected:
  /// One identification on the sim per test process (ctest runs each test in a process of its
  /// own, in parallel: hence a directory per process). The plan is ~390 s of stepped time.
  static void SetUpTestSuite() {
    dir_ = fs::path(::testing::TempDir()) /
           ("flexctl_identify_cli_test." + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    identify_ = flexctl("identify --backend sim --out " + model().string());
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }
  static fs::path model() { return dir_ / "model.yaml"; }
  /// A copy of the identified file with `edit` applied to its text.
  static fs::path edited(const std::string& name, std::string (*edit)(std::string)) {
    const fs::path p = dir_ / name;
    write_text(p, edit(read_text(model())));
    return p;
  }
  static Result simulate_with(const fs::path& file, const std::string& extra = {}) {
    return flexctl("simulate --scheme MP --duration 1 --json --model " + file.string() + " " +
                   extra);
  }

  static fs::path dir_;
  static Result identify_;
};

fs::path IdentifyCli::dir_;
Result IdentifyCli::identify_;

TEST_F(IdentifyCli, IdentifyWritesAModelThatSimulateUses) {
  ASSERT_EQ(identify_.code, 0) << identify_.out;
  EXPECT_TRUE(contains(identify_.out, "V_theta <- v_m")) << identify_.out;
  EXPECT_TRUE(contains(identify_.out, "suggested prediction horizon")) << identify_.out;
  EXPECT_TRUE(fs::is_regular_file(model()));
  const Result r = simulate_with(model());
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(contains(r.out, "\"scheme\":\"MP\"")) << r.out;
  EXPECT_TRUE(contains(r.out, "identified")) << r.out;
}

TEST_F(IdentifyCli, PlotWritesIdentifiedAndExactStepResponses) {
  const fs::path plot = dir_ / "plot";
  const Result r = flexctl("identify --json --out " + (dir_ / "plotted.yaml").string() +
                           " --plot " + plot.string());
  EXPECT_TRUE(fs::is_regular_file(plot / "identified.csv")) << r.out;
  EXPECT_TRUE(fs::is_regular_file(plot / "exact.csv")) << r.out;
  EXPECT_TRUE(contains(r.out, "\"identify\":{")) << r.out;
  // tools/install-deps installs python3-matplotlib for the interpreter flexctl runs the
  // plotting scripts with (plots.cpp): the figure is part of the command's contract.
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(fs::is_regular_file(plot / "step_responses.png")) << r.out;
}

TEST_F(IdentifyCli, ALongerModelIsTruncatedAShorterOneRefused) {
  ASSERT_EQ(identify_.code, 0) << identify_.out;
  const Result shorter = simulate_with(model(), "--set controller.model_length_s=20");
  EXPECT_EQ(shorter.code, 0) << shorter.out;
  EXPECT_TRUE(contains(shorter.out, "using the first 2000 of 3000")) << shorter.out;
  const Result longer = simulate_with(model(), "--set controller.model_length_s=40");
  EXPECT_EQ(longer.code, 2) << longer.out;
  EXPECT_TRUE(contains(longer.out, model().string())) << longer.out;
  EXPECT_TRUE(contains(longer.out, "has 3000 coefficients")) << longer.out;
}

TEST_F(IdentifyCli, ACorruptedDigitIsRefusedByTheChecksum) {
  ASSERT_EQ(identify_.code, 0) << identify_.out;
  const fs::path p = edited("corrupted.yaml", [](std::string s) {
    // One digit of the first coefficient list, well inside the numbers.
    std::size_t at = s.find("coefficients:");
    at = s.find_first_of("123456789", s.find(',', at) + 1);
    s[at] = s[at] == '9' ? '8' : static_cast<char>(s[at] + 1);
    return s;
  });
  const Result r = simulate_with(p);
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_TRUE(contains(r.out, p.string())) << r.out;
  EXPECT_TRUE(contains(r.out, "checksum")) << r.out;
}

TEST_F(IdentifyCli, ATruncatedFileIsRefused) {
  ASSERT_EQ(identify_.code, 0) << identify_.out;
  // Cut inside the numbers, like an interrupted copy: no longer YAML.
  const fs::path cut =
      edited("truncated.yaml", [](std::string s) { return s.substr(0, s.size() * 3 / 4); });
  // Cut after a whole pair: still valid YAML with every key, only the final mark is missing.
  const fs::path no_end =
      edited("truncated_end.yaml", [](std::string s) { return s.substr(0, s.rfind("end: true")); });
  const Result r1 = simulate_with(cut);
  EXPECT_EQ(r1.code, 2) << r1.out;
  EXPECT_TRUE(contains(r1.out, cut.string())) << r1.out;
  const Result r2 = simulate_with(no_end);
  EXPECT_EQ(r2.code, 2) << r2.out;
  EXPECT_TRUE(contains(r2.out, no_end.string())) << r2.out;
  EXPECT_TRUE(contains(r2.out, "truncated")) << r2.out;
}

TEST_F(IdentifyCli, AnotherSamplePeriodIsRefusedNamingBoth) {
  ASSERT_EQ(identify_.code, 0) << identify_.out;
  const Result r = simulate_with(model(), "--set loop.period_ms=5");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_TRUE(contains(r.out, model().string())) << r.out;
  EXPECT_TRUE(contains(r.out, "ts_s = 0.01")) << r.out;
  EXPECT_TRUE(contains(r.out, "loop.period_ms is 5")) << r.out;
}

TEST_F(IdentifyCli, AMissingPairIsRefusedNamingIt) {
  ASSERT_EQ(identify_.code, 0) << identify_.out;
  const fs::path p = edited("missing_pair.yaml", [](std::string s) {
    // Drop the vibration_pzt block: from its key to the next top-level key.
    const std::size_t begin = s.find("\nvibration_pzt:");
    const std::size_t end = s.find("\nchecksum:", begin);
    return s.erase(begin, end - begin);
  });
  const Result r = simulate_with(p);
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_TRUE(contains(r.out, p.string())) << r.out;
  EXPECT_TRUE(contains(r.out, "vibration_pzt")) << r.out;
}

TEST_F(IdentifyCli, RunRefusesAMissingModelFileBeforeTouchingTheDaq) {
  const Result r =
      flexctl("run --scheme MP --duration 0.1 --model " + (dir_ / "no-such-model.yaml").string());
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_TRUE(contains(r.out, "no-such-model.yaml")) << r.out;
}

TEST_F(IdentifyCli, APvdfModelOnTheStrainGaugeRigIsRefusedUnlessForced) {
  const fs::path pvdf = dir_ / "pvdf.yaml";
  const Result id = flexctl("identify --preset paper-simulation --out " + pvdf.string());
  ASSERT_EQ(id.code, 0) << id.out;
  const std::string named = "plant.vibration_sensor (model pvdf, configuration strain_gauge)";
  for (const std::string cmd :
       {"run --scheme MP --duration 0.2", "simulate --scheme MP --duration 1", "analyze"}) {
    const Result r = flexctl(cmd + " --model " + pvdf.string());
    EXPECT_EQ(r.code, 2) << cmd << "\n" << r.out;
    EXPECT_TRUE(contains(r.out, named)) << cmd << "\n" << r.out;
    EXPECT_TRUE(contains(r.out, "--force")) << cmd << "\n" << r.out;
  }
  // Forced, the run arms (the warning names the same setting); 0.2 s is too short to diverge.
  const Result forced = flexctl("run --scheme MP --duration 0.2 --force --model " + pvdf.string());
  EXPECT_EQ(forced.code, 0) << forced.out;
  EXPECT_TRUE(contains(forced.out, named)) << forced.out;
  // paper-simulation's amplifiers are 1 V/V: named too.
  EXPECT_TRUE(contains(forced.out, "amplifiers.pzt.gain_v_per_v (model 1, configuration 20)"))
      << forced.out;
  EXPECT_TRUE(contains(forced.out, "used because of --force")) << forced.out;
}

TEST_F(IdentifyCli, AModelTakenWithOtherAmplifierGainsIsRefusedNamingThem) {
  const fs::path other = dir_ / "other_gain.yaml";
  const Result id =
      flexctl("identify --set amplifiers.pzt.gain_v_per_v=15 --out " + other.string());
  ASSERT_EQ(id.code, 0) << id.out;
  const Result r = simulate_with(other);
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_TRUE(contains(r.out, "amplifiers.pzt.gain_v_per_v (model 15, configuration 20)")) << r.out;
  const Result forced = simulate_with(other, "--force");
  EXPECT_EQ(forced.code, 0) << forced.out;
  EXPECT_TRUE(contains(forced.out, "amplifiers.pzt.gain_v_per_v (model 15, configuration 20)"))
      << forced.out;
  EXPECT_TRUE(contains(forced.out, "used because of --force")) << forced.out;
}

TEST_F(IdentifyCli, AnotherRigNameOnlyWarns) {
  ASSERT_EQ(identify_.code, 0) << identify_.out;
  const Result r = simulate_with(model(), "--set rig_name=bench-2");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(contains(r.out, "rig_name (model \"lab-rig\", configuration \"bench-2\")")) << r.out;
  EXPECT_TRUE(contains(r.out, "do not change its meaning")) << r.out;
}

TEST_F(IdentifyCli, TravelLimitAbortsWithZeroOutputsAndExitCode3) {
  const fs::path out = dir_ / "aborted.yaml";
  const Result r = flexctl(
      "identify --backend sim --json --set identification.travel_limit_deg=1 "
      "--out " +
      out.string());
  EXPECT_EQ(r.code, 3) << r.out;
  EXPECT_TRUE(contains(r.out, "travel_limit")) << r.out;
  EXPECT_TRUE(contains(r.out, "identification.travel_limit_deg")) << r.out;
  EXPECT_TRUE(contains(r.out, "every output was set to 0 V")) << r.out;
  EXPECT_TRUE(contains(r.out, "\"u_applied_v\":[0,0]")) << r.out;
  EXPECT_FALSE(fs::exists(out));  // no model from an aborted test
}

}  // namespace
