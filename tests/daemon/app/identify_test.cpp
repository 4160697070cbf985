// flexctl identify's loop side: the lab-rig plan played through runtime::RtLoop /
// runtime::ControlCycle / supervisor / SimDaq (stepped time), against the plant's exact ZOH step
// responses; the travel-limit abort at the DAQ; the allocation contract of the per-sample path.

#include "flexctl/app/identify.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <numbers>
#include <optional>
#include <string>
#include <vector>

#include "flexctl/app/setup.hpp"
#include "flexctl/config/config.hpp"
#include "flexctl/config/model_file.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "flexctl/hal/sim_daq.hpp"
#include "flexctl/runtime/supervisor.hpp"
#include "support/alloc_counter.hpp"

namespace flexctl::app {
namespace {

/// Same bound as tests/identification/sim_identification_test.cpp (the library played by hand):
/// the loop must not lose anything the library achieves, so its bound holds here too.
constexpr double kCoefficientTolerance = 0.03;  // of each pair's max |a|
constexpr double kSlopeTolerance = 0.02;        // relative

config::Config lab_rig() {
  config::LoadRequest req;
  req.preset = "lab-rig";
  return config::load(req);
}

/// Unity gains and no limits: a wrapper that hands actuator volts through unchanged.
hal::AmplifiersParams unity() {
  hal::AmplifiersParams a;
  a.motor = hal::AmplifierParams{1.0, 1e9};
  a.pzt = hal::AmplifierParams{1.0, 1e9};
  return a;
}

/// Every write that reached the simulated DAQ, with the sample (reads so far) it happened in:
/// the volts asked for and the volts the wrapped DAQ applied, both at the actuators.
class WatchedDaq final : public hal::Daq {
 public:
  struct Write {
    std::uint64_t sample;  // the sample it belongs to (reads before it, minus one)
    double cmd_m_v;        // asked for [V]
    double cmd_p_v;
    double v_m_v;  // applied by the wrapped DAQ, after its DAC [V]
    double v_p_v;
  };
  explicit WatchedDaq(hal::SimDaq& inner, std::size_t capacity) : hal::Daq(unity()), inner_(inner) {
    writes_.reserve(capacity);
  }
  [[nodiscard]] const std::vector<Write>& writes() const noexcept { return writes_; }

 protected:
  hal::IoStatus do_read(hal::DaqInputs& in) noexcept override {
    ++reads_;
    return inner_.read(in);
  }
  hal::IoStatus do_write(double vm, double vp, double& am, double& ap) noexcept override {
    hal::DaqOutputs applied;
    const hal::IoStatus s = inner_.write(hal::DaqOutputs{vm, vp}, applied);
    am = applied.v_m_v;
    ap = applied.v_p_v;
    if (writes_.size() < writes_.capacity()) writes_.push_back({reads_ - 1, vm, vp, am, ap});
    return s;
  }

 private:
  hal::SimDaq& inner_;
  std::uint64_t reads_ = 0;
  std::vector<Write> writes_;
};

class IdentifyLoop : public ::testing::Test {
 protected:
  void SetUp() override {
    cfg_ = lab_rig();
    plant_.emplace(cfg_.plant);
  }
  hal::SimDaq make_sim() const {
    return hal::SimDaq(*plant_, cfg_.amplifiers, cfg_.daq, cfg_.sim, period_s(cfg_));
  }
  runtime::RunOptions stepped(const hal::SimDaq&) const {
    runtime::RunOptions o;
    o.mode = runtime::LoopMode::kStepped;
    o.sensors = runtime::sensor_context(cfg_);
    o.handle_signals = false;
    return o;
  }
  config::Config cfg_;
  std::optional<hal::BeamModel> plant_;
};

TEST_F(IdentifyLoop, ThePlanPlayedByTheLoopIdentifiesTheExactStepResponses) {
  hal::SimDaq sim = make_sim();
  IdentificationRun run(cfg_, sim, stepped(sim));
  run.start();
  ASSERT_EQ(run.wait(), runtime::LoopExit::kDurationElapsed);
  ASSERT_TRUE(run.complete());
  EXPECT_EQ(run.recording().size(), run.plan().length());
  // Every sample of the plan, then the loop's stop sample at 0 V.
  EXPECT_EQ(run.loop().stats().cycles, static_cast<std::uint64_t>(run.plan().length()) + 1);

  // The recording holds the outputs applied in the sample they were played: the plan's table
  // through the DAC (16 bits over +-10 V at 2.4 V/V and 20 V/V: within one code of the table).
  const double motor_code_v = 20.0 / 65536.0 * cfg_.amplifiers.motor.gain_v_per_v;
  const double pzt_code_v = 20.0 / 65536.0 * cfg_.amplifiers.pzt.gain_v_per_v;
  for (std::int64_t i = 0; i < run.plan().length(); ++i) {
    const auto k = static_cast<std::size_t>(i);
    ASSERT_NEAR(run.recording().motor_v()[k], run.plan().motor_v()[k], motor_code_v) << i;
    ASSERT_NEAR(run.recording().pzt_v()[k], run.plan().pzt_v()[k], pzt_code_v) << i;
  }

  const identification::Identification id = estimate_run(run);
  const int nm = model_length_samples(cfg_);
  const mpc::PlantStepModels exact = exact_step_models(*plant_, period_s(cfg_), nm);
  // theta <- v_p lies below the rig's noise (sim_identification_test.cpp says why); the other
  // three must match.
  for (const auto& [cv, mv] : {std::pair{0, 0}, std::pair{1, 0}, std::pair{1, 1}}) {
    const auto c = static_cast<std::size_t>(cv);
    const auto m = static_cast<std::size_t>(mv);
    const Eigen::VectorXd& a = id.models.pair[c][m].coefficients();
    const Eigen::VectorXd& e = exact.pair[c][m].coefficients();
    ASSERT_EQ(a.size(), e.size());
    const double err = (a - e).cwiseAbs().maxCoeff() / e.cwiseAbs().maxCoeff();
    std::printf("pair [%d][%d]: max |a - exact| / max |exact| = %.3f %%\n", cv, mv, 100 * err);
    EXPECT_LT(err, kCoefficientTolerance) << "pair [" << cv << "][" << mv << "]";
  }
  const double slope = exact.pair[0][0].slope();
  const double slope_err = (id.models.pair[0][0].slope() - slope) / slope;
  std::printf("slope error %.3f %%\n", 100 * slope_err);
  EXPECT_LT(std::abs(slope_err), kSlopeTolerance);
  EXPECT_FALSE(format_identification(id, cfg_).empty());
}

TEST_F(IdentifyLoop, TravelLimitZeroesEveryOutputAtTheDaqInTheSameSample) {
  // The first motor pulse (2 V for 0.5 s) moves the arm by about 3.6 deg; a 0.5 deg limit is
  // crossed while the pulse still drives, so the sample before the fault wrote a nonzero v_m.
  cfg_.identification.travel_limit_deg = 0.5;
  hal::SimDaq sim = make_sim();
  WatchedDaq daq(sim, 1u << 17);
  IdentificationRun run(cfg_, daq, stepped(sim));
  run.start();
  ASSERT_EQ(run.wait(), runtime::LoopExit::kFault);
  EXPECT_FALSE(run.complete());
  ASSERT_TRUE(run.loop().last_fault().has_value());
  const runtime::FaultReport& f = *run.loop().last_fault();
  EXPECT_EQ(f.info.fault, runtime::Fault::kTravelLimit);
  EXPECT_GT(std::abs(f.info.value), 0.5);
  EXPECT_DOUBLE_EQ(f.info.limit, 0.5);

  // At the DAQ: every write of the fault's sample asks for 0 V on both outputs (the DAC's
  // nearest code to 0 V is half a code up on a bipolar range: that is what "0 V" can be; a code
  // is range / maxdata, Comedi's convention of the sim's DAC), and
  // the write of the sample before it was still the plan's 2 V pulse. The loop's exit path
  // writes 0 V once more (make_safe), in the same sample.
  const double half_code_m = 0.5 * 20.0 / 65535.0 * cfg_.amplifiers.motor.gain_v_per_v;
  const double half_code_p = 0.5 * 20.0 / 65535.0 * cfg_.amplifiers.pzt.gain_v_per_v;
  const auto& w = daq.writes();
  ASSERT_GE(w.size(), 2u);
  EXPECT_EQ(w.back().sample, f.sample);
  std::size_t i = w.size();
  while (i > 0 && w[i - 1].sample == f.sample) {
    --i;
    EXPECT_EQ(w[i].cmd_m_v, 0.0);
    EXPECT_EQ(w[i].cmd_p_v, 0.0);
    EXPECT_LE(std::abs(w[i].v_m_v), half_code_m * (1 + 1e-9));
    EXPECT_LE(std::abs(w[i].v_p_v), half_code_p * (1 + 1e-9));
  }
  ASSERT_GT(i, 0u);
  EXPECT_EQ(w[i - 1].sample + 1, f.sample);
  EXPECT_EQ(w[i - 1].cmd_m_v, cfg_.identification.motor_amplitude_v);

  // The cycle record of that sample says the same.
  ASSERT_FALSE(f.cycles.empty());
  EXPECT_EQ(f.cycles.back().sample, f.sample);
  EXPECT_EQ(f.cycles.back().u_applied[0], 0.0);
  EXPECT_EQ(f.cycles.back().u_applied[1], 0.0);
  EXPECT_EQ(f.cycles.back().state, runtime::SupervisorState::kFault);
  EXPECT_EQ(run.law().player().abort_reason(), identification::AbortReason::kTravelLimit);
  EXPECT_NE(describe(f.info).find("identification.travel_limit_deg"), std::string::npos);
}

using flexctl::test::begin_count;
using flexctl::test::end_count;
using flexctl::test::LoopThreadCount;

TEST_F(IdentifyLoop, PerSamplePathNeverAllocates) {
  ASSERT_TRUE(flexctl::test::allocation_counter_works());
  // The whole plan (about 39,000 samples) on the loop thread: DAQ, supervisor, PlanLaw,
  // recording, history.
  hal::SimDaq sim = make_sim();
  LoopThreadCount count;
  runtime::RunOptions o = stepped(sim);
  o.hooks = {.before_cycles = &begin_count, .after_cycles = &end_count, .context = &count};
  IdentificationRun run(cfg_, sim, o);
  run.start();
  ASSERT_EQ(run.wait(), runtime::LoopExit::kDurationElapsed);
  EXPECT_EQ(count.allocations, 0u);

  // And the law alone, armed around every sample of the plan on this thread.
  identification::Recording rec(run.plan().length());
  PlanLaw law(run.plan(), rec, cfg_.plant.potentiometer.gain_v_per_rad);
  law.reset({0.0, 0.0}, {0.0, 0.0});
  std::uint64_t allocations = 0;
  {
    const flexctl::test::AllocationCounter counter;
    for (std::int64_t i = 0; i < run.plan().length(); ++i) {
      mpc::Vec2 u{};
      (void)law.update({0.0, 0.0}, u);
      law.commit(u);
    }
    allocations = counter.count();
  }
  EXPECT_EQ(allocations, 0u);
  EXPECT_EQ(rec.size(), run.plan().length());
}

TEST_F(IdentifyLoop, AModelLongerThanTheHoldIsRefusedNamingBothKeys) {
  cfg_.identification.hold_s = 10.0;  // model_length_s stays 30 s
  hal::SimDaq sim = make_sim();
  try {
    IdentificationRun run(cfg_, sim, stepped(sim));
    FAIL() << "accepted a 30 s model from 10 s holds";
  } catch (const std::invalid_argument& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("controller.model_length_s"), std::string::npos) << m;
    EXPECT_NE(m.find("identification.hold_s"), std::string::npos) << m;
  }
}

TEST_F(IdentifyLoop, StepModelsForIsTheExactModelWithoutAFileAndChecksAFilesStructure) {
  const int nm = model_length_samples(cfg_);
  const mpc::PlantStepModels exact = exact_step_models(*plant_, period_s(cfg_), nm);
  const mpc::PlantStepModels none = step_models_for(cfg_, *plant_, "", false);
  for (std::size_t cv = 0; cv < 2; ++cv) {
    for (std::size_t mv = 0; mv < 2; ++mv) {
      EXPECT_EQ(none.pair[cv][mv].coefficients(), exact.pair[cv][mv].coefficients());
      EXPECT_EQ(none.pair[cv][mv].integrating(), exact.pair[cv][mv].integrating());
    }
  }

  // A valid file (checksum and all) whose theta <- v_m does not integrate: the DMC would hold
  // the angle's prediction flat beyond Nm, so it is refused, naming the file and the pair.
  mpc::PlantStepModels flat = exact;
  flat.pair[0][0] = mpc::StepModel(exact.pair[0][0].coefficients(), false);
  const std::string file =
      (std::filesystem::path(::testing::TempDir()) / "identify_test_flat_theta.yaml").string();
  config::ModelMetadata md;
  md.provenance = config::provenance_of(cfg_);
  config::write_model_file(file, flat, md);
  try {
    (void)step_models_for(cfg_, *plant_, file, false);
    FAIL() << "accepted a self-regulating theta <- v_m";
  } catch (const std::invalid_argument& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(file), std::string::npos) << m;
    EXPECT_NE(m.find("theta_motor is self-regulating"), std::string::npos) << m;
  }

  // The exact models through a file come back bit for bit (the writer keeps every digit).
  config::write_model_file(file, exact, md);
  const mpc::PlantStepModels back = step_models_for(cfg_, *plant_, file, false);
  for (std::size_t cv = 0; cv < 2; ++cv) {
    for (std::size_t mv = 0; mv < 2; ++mv) {
      EXPECT_EQ(back.pair[cv][mv].coefficients(), exact.pair[cv][mv].coefficients());
    }
  }
  std::filesystem::remove(file);
}

}  // namespace
}  // namespace flexctl::app
