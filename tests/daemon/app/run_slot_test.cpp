// The service's run slot as a state machine, without sockets: start, stop, a fault, a second start
// refused, identify, and the summary of each way a job ends. Jobs run on the simulated rig in
// stepped time, so a 0.5 s run takes milliseconds and the assertions are on states, counts and
// files, never on wall time.

#include "flexctl/app/run_slot.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <optional>
#include <string>
#include <thread>

#include "flexctl/app/rig.hpp"
#include "flexctl/app/run_dir.hpp"
#include "flexctl/app/setup.hpp"
#include "flexctl/config/config.hpp"
#include "flexctl/hal/beam_model.hpp"

namespace flexctl::app {
namespace {

/// A run request; the service builds the same from a protocol request.
RunRequest request(mpc::SchemeKind scheme, double duration_s,
                   std::optional<double> setpoint_deg = std::nullopt, std::string model = {}) {
  RunRequest r;
  r.scheme = scheme;
  r.duration_s = duration_s;
  r.setpoint_deg = setpoint_deg;
  r.model = std::move(model);
  return r;
}

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

class RunSlotTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           ("flexctl-run-slot-" + std::to_string(::getpid()) + "-" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir_);
  }
  void TearDown() override {
    slot_.reset();
    rig_.reset();
    std::filesystem::remove_all(dir_);
  }

  /// Builds the slot on `overrides` of lab-rig.
  RunSlot& make(std::vector<std::string> overrides = {}) {
    config::LoadRequest req;
    req.preset = "lab-rig";
    req.overrides = std::move(overrides);
    cfg_ = config::load(req);
    plant_.emplace(cfg_.plant);
    rig_.emplace(open_rig(cfg_, *plant_, false));
    SlotOptions o{.mode = runtime::LoopMode::kStepped,
                  .lock_memory = false,
                  .hold_dma_latency = false,
                  .state_dir = dir_};
    slot_.emplace(cfg_, *plant_, *rig_, o);
    return *slot_;
  }

  /// Polls until the job ends (stepped jobs end in well under a second of CPU; the bound only
  /// turns a hang into a failure).
  static JobSummary wait_for_end(RunSlot& slot) {
    for (int i = 0; i < 60000; ++i) {
      if (std::optional<JobSummary> s = slot.poll()) return *s;
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    ADD_FAILURE() << "the job did not end";
    return *slot.poll(true);
  }

  std::filesystem::path dir_;
  config::Config cfg_;
  std::optional<hal::BeamModel> plant_;
  std::optional<Rig> rig_;
  std::optional<RunSlot> slot_;
};

TEST_F(RunSlotTest, StartsIdleAndARunEndsByItsDurationWithASummary) {
  RunSlot& slot = make();
  EXPECT_EQ(slot.state(), SlotState::kIdle);
  EXPECT_FALSE(slot.job().has_value());
  EXPECT_EQ(slot.loop(), nullptr);
  EXPECT_FALSE(slot.poll().has_value());  // nothing to reap
  EXPECT_FALSE(slot.request_stop());      // nothing to stop

  const StartResult r = slot.start_run(request(mpc::SchemeKind::kMP, 0.5, 30.0));
  ASSERT_TRUE(r.started) << r.text;
  EXPECT_TRUE(contains(r.text, "MP setpoint 30 deg duration 0.5 s, model exact")) << r.text;
  ASSERT_TRUE(slot.job().has_value());
  EXPECT_EQ(slot.job()->kind, JobKind::kRun);
  EXPECT_EQ(slot.job()->setpoint_deg, 30.0);
  EXPECT_NE(slot.loop(), nullptr);
  EXPECT_EQ(slot.law_status_names()[0], "unconstrained");

  const JobSummary s = wait_for_end(slot);
  EXPECT_EQ(slot.state(), SlotState::kIdle);
  EXPECT_EQ(s.exit, runtime::LoopExit::kDurationElapsed);
  EXPECT_EQ(s.stats.cycles, 50u);  // 0.5 s at Ts = 10 ms, the last sample at 0 V
  EXPECT_FALSE(s.faulted);
  EXPECT_TRUE(s.outputs_zeroed);
  EXPECT_TRUE(s.fault.empty());
  EXPECT_FALSE(s.model_written);
  EXPECT_EQ(job_name(s.job), "MP");
  ASSERT_TRUE(s.run.has_value());
  EXPECT_EQ(s.run->scheme, "MP");
  EXPECT_EQ(s.run->exit_code, 0);
  const std::filesystem::path telemetry = s.run->telemetry;
  EXPECT_TRUE(std::filesystem::exists(telemetry)) << telemetry;
  EXPECT_EQ(telemetry.parent_path(), s.job.dir);
  EXPECT_EQ(s.job.dir.parent_path(), slot.runs_dir());
  for (const char* f : {"metrics.json", "config.yaml", "run.json"}) {
    EXPECT_TRUE(std::filesystem::is_regular_file(s.job.dir / f)) << f;
  }
  ASSERT_TRUE(slot.last().has_value());
  EXPECT_EQ(slot.last()->exit, runtime::LoopExit::kDurationElapsed);
  EXPECT_FALSE(slot.job().has_value());
}

TEST_F(RunSlotTest, ASecondStartIsRefusedWhileAJobHoldsTheSlotAndAStopEndsIt) {
  RunSlot& slot = make();
  ASSERT_TRUE(slot.start_run(request(mpc::SchemeKind::kNC, 0.0)).started);  // until stopped
  EXPECT_EQ(slot.state(), SlotState::kRunning);

  const StartResult again = slot.start_run(request(mpc::SchemeKind::kMP, 0.0));
  EXPECT_FALSE(again.started);
  EXPECT_TRUE(contains(again.text, "a run is active (NC)")) << again.text;
  const StartResult ident = slot.start_identify();
  EXPECT_FALSE(ident.started);
  EXPECT_TRUE(contains(ident.text, "a run is active (NC)")) << ident.text;
  EXPECT_EQ(slot.job()->scheme, mpc::SchemeKind::kNC);  // the refusals touched nothing

  EXPECT_TRUE(slot.request_stop());
  EXPECT_EQ(slot.state(), SlotState::kStopping);
  const JobSummary s = wait_for_end(slot);
  EXPECT_EQ(s.exit, runtime::LoopExit::kStopRequested);
  EXPECT_FALSE(s.faulted);
  EXPECT_TRUE(s.outputs_zeroed);
  EXPECT_GT(s.stats.cycles, 0u);
  EXPECT_EQ(slot.state(), SlotState::kIdle);
}

TEST_F(RunSlotTest, AFaultEndsTheJobInStateFaultAndANewJobMayStart) {
  RunSlot& slot = make({"sim.fault.kind=rail", "sim.fault.channel=theta", "sim.fault.at_s=0.2"});
  ASSERT_TRUE(slot.start_run(request(mpc::SchemeKind::kMP, 2.0)).started);
  const JobSummary s = wait_for_end(slot);
  EXPECT_EQ(s.exit, runtime::LoopExit::kFault);
  EXPECT_TRUE(s.faulted);
  EXPECT_TRUE(s.outputs_zeroed);
  EXPECT_TRUE(contains(s.fault, "sensor_rail")) << s.fault;
  EXPECT_EQ(slot.state(), SlotState::kFault);
  EXPECT_TRUE(std::filesystem::exists(s.job.dir / "fault_report.txt"));

  // A new job gets a new supervisor: the latched fault belonged to the last one.
  ASSERT_TRUE(slot.start_run(request(mpc::SchemeKind::kNC, 0.1)).started);
  EXPECT_EQ(slot.state(), SlotState::kRunning);
  (void)wait_for_end(slot);
}

TEST_F(RunSlotTest, RefusesASetpointTheRulesRefuseWithoutTouchingTheDaq) {
  RunSlot& slot = make();
  const StartResult r = slot.start_run(request(mpc::SchemeKind::kMP, 0.0, 150.0));
  EXPECT_FALSE(r.started);
  EXPECT_TRUE(contains(r.text, "supervisor.theta_limit_deg")) << r.text;
  EXPECT_EQ(slot.state(), SlotState::kIdle);
  EXPECT_FALSE(slot.last().has_value());
}

TEST_F(RunSlotTest, IdentifyWritesTheModelAndItsSummarySaysWhere) {
  // A 74 s plan (two repeats per MV, 8 s holds), a few milliseconds in stepped time.
  RunSlot& slot = make({"identification.hold_s=8", "identification.rest_s=2",
                        "identification.repeats=2", "controller.model_length_s=5"});
  const StartResult r = slot.start_identify();
  ASSERT_TRUE(r.started) << r.text;
  EXPECT_EQ(slot.job()->kind, JobKind::kIdentify);
  EXPECT_EQ(slot.law_status_names()[0], "plan");
  const JobSummary s = wait_for_end(slot);
  EXPECT_EQ(s.exit, runtime::LoopExit::kDurationElapsed);
  EXPECT_FALSE(s.faulted);
  EXPECT_TRUE(s.model_written) << s.fault;
  EXPECT_EQ(job_name(s.job), "identify");
  EXPECT_EQ(s.job.model_path.parent_path(), slot.models_dir());
  EXPECT_TRUE(std::filesystem::exists(s.job.model_path));
  EXPECT_TRUE(std::filesystem::exists(s.job.dir / "model.yaml"));
  ASSERT_TRUE(s.identify.has_value());
  EXPECT_EQ(s.identify->exit_code, 0);
  EXPECT_EQ(slot.resolve_model("latest"), s.job.model_path);
  EXPECT_EQ(slot.state(), SlotState::kIdle);
}

TEST_F(RunSlotTest, LatestNeedsAModelAndASetpointChangeNeedsARunningScheme) {
  RunSlot& slot = make();
  const StartResult r = slot.start_run(request(mpc::SchemeKind::kMP, 0.0, std::nullopt, "latest"));
  EXPECT_FALSE(r.started);
  EXPECT_TRUE(contains(r.text, "no model in")) << r.text;
  EXPECT_FALSE(slot.set_setpoint(10.0).started);
  ASSERT_TRUE(slot.start_run(request(mpc::SchemeKind::kNC, 0.0)).started);  // until stopped
  EXPECT_TRUE(slot.set_setpoint(10.0).started);
  EXPECT_EQ(slot.job()->setpoint_deg, 10.0);
  const StartResult far = slot.set_setpoint(170.0);
  EXPECT_FALSE(far.started);
  EXPECT_TRUE(contains(far.text, "supervisor.theta_limit_deg")) << far.text;
  EXPECT_TRUE(slot.request_stop());
  (void)wait_for_end(slot);
}

TEST_F(RunSlotTest, OldRunsArePrunedToTheConfiguredCount) {
  RunSlot& slot = make({"telemetry.keep_runs=2"});
  for (int k = 0; k < 4; ++k) {
    ASSERT_TRUE(slot.start_run(request(mpc::SchemeKind::kNC, 0.05)).started);
    (void)wait_for_end(slot);
  }
  std::size_t dirs = 0;
  for (const auto& e : std::filesystem::directory_iterator(slot.runs_dir()))
    dirs += e.is_directory();
  EXPECT_EQ(dirs, 2u);
  EXPECT_TRUE(std::filesystem::exists(slot.last()->job.dir));  // the newest is kept
}

// A service killed in mid-run leaves a run.json without an exit: the next slot finds it, reports
// it as interrupted (once: it marks run.json) and leaves the runs that ended alone.
TEST_F(RunSlotTest, RunsLeftUnendedByAKilledServiceAreReportedOnceAsInterrupted) {
  const std::filesystem::path killed = dir_ / "runs" / "20261221T170000.000Z-MP";
  const std::filesystem::path ended = dir_ / "runs" / "20261221T160000.000Z-MP";
  RunManifest m;
  m.command = "serve run";
  m.job = "MP";
  m.rig_name = "lab \"exit\":null rig";  // the member's text inside a string is not the member
  m.start_time = "2026-12-21T17:00:00.000Z";
  std::filesystem::create_directories(killed);
  write_run_file(killed, kManifestFile, manifest_json(m));
  m.end_time = "2026-12-21T16:01:00.000Z";
  m.exit = "duration_elapsed";
  std::filesystem::create_directories(ended);
  write_run_file(ended, kManifestFile, manifest_json(m));
  const auto read = [](const std::filesystem::path& f) {
    std::ifstream in(f);
    return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  };
  const std::string ended_before = read(ended / kManifestFile);

  RunSlot& slot = make();
  ASSERT_EQ(slot.interrupted().size(), 1u);
  EXPECT_EQ(slot.interrupted()[0], killed);
  EXPECT_EQ(slot.state(), SlotState::kIdle);
  const std::string marked = read(killed / kManifestFile);
  EXPECT_TRUE(contains(marked, "\"exit\":\"interrupted\"")) << marked;
  EXPECT_TRUE(contains(marked, "lab \\\"exit\\\":null rig")) << marked;
  EXPECT_EQ(read(ended / kManifestFile), ended_before);

  slot_.reset();
  EXPECT_TRUE(make().interrupted().empty());
}

TEST_F(RunSlotTest, DestroyingTheSlotStopsItsJobAtZeroVolts) {
  RunSlot& slot = make();
  ASSERT_TRUE(slot.start_run(request(mpc::SchemeKind::kMP, 0.0)).started);
  slot_.reset();  // the destructor stops and reaps the job
  EXPECT_EQ(rig_->daq->make_safe(), hal::IoStatus::kOk);
}

}  // namespace
}  // namespace flexctl::app
