#pragma once

/// @file
/// `flexctl identify` (README, "Identification"): the step-test plan of `identification.*` played
/// sample by sample through the loop's own runtime::ControlCycle, supervisor and DAQ, then
/// estimated off the real-time thread into a model file.
///
/// The per-sample path is PlanLaw::update/commit: one table look-up guarded by the travel limit,
/// and one store into the preallocated Recording. A travel-limit excursion is a fault of the
/// cycle (runtime::Fault::kTravelLimit): every output is 0 V in that same sample and the run ends
/// with exit code 3, like any other fault.

#include <cstdint>
#include <filesystem>
#include <string>

#include "flexctl/config/config.hpp"
#include "flexctl/config/model_file.hpp"
#include "flexctl/hal/daq.hpp"
#include "flexctl/identification/estimate.hpp"
#include "flexctl/identification/plan.hpp"
#include "flexctl/runtime/law.hpp"
#include "flexctl/runtime/loop.hpp"

namespace flexctl::app {

/// The plan settings of a configuration: `identification.*`, the travel limit in rad and the
/// amplifier limits (`amplifiers.*.limit_v`) that bound the amplitudes. @note Not real-time safe.
[[nodiscard]] identification::PlanParams plan_params(const config::Config& cfg);

/// Estimation settings for a plan of `cfg`: model length controller.model_length_s / Ts, ADC
/// step of each input range / 2^bits (0 with `daq.ideal`).
/// @throws std::invalid_argument naming both keys when the model is longer than the plan's hold
/// (the step response could not be observed for its whole length). @note Not real-time safe.
[[nodiscard]] identification::EstimateOptions estimate_options(
    const config::Config& cfg, const identification::StepTestPlan& plan);

/// The law of an identification run: plays the plan and records each sample's measurement with
/// the outputs really applied (identification::Recording's convention).
///
/// Lifecycle: built at sample 0 of the plan; `reset()` (arming) restarts the plan and forgets
/// the recording; each ARMED sample plays one sample of the plan; after the last one the
/// outputs are 0 V and nothing more is recorded. The plan and the recording must outlive it.
class PlanLaw final : public runtime::CycleLaw {
 public:
  /// `theta_gain_v_per_rad` is k_theta, to turn V_theta into the angle the travel limit bounds.
  /// @throws std::invalid_argument if the recording cannot hold the whole plan.
  PlanLaw(const identification::StepTestPlan& plan, identification::Recording& recording,
          double theta_gain_v_per_rad);

  /// Back to sample 0 with an empty recording. @note Real-time safe.
  void reset(const mpc::Vec2& y, const mpc::Vec2& u_held) noexcept override;
  /// The plan's outputs of this sample, or 0 V (done, aborted); status "plan" while the plan
  /// plays, "plan_done" after it; the fault is kTravelLimit (angle in deg against the limit in
  /// deg) once the player aborted on the angle. @note Real-time safe: noexcept,
  /// allocation-free, O(1) (tested).
  [[nodiscard]] runtime::LawOutcome update(const mpc::Vec2& y, mpc::Vec2& u) noexcept override;
  /// Records y and the applied outputs of a sample the plan drove. @note Real-time safe.
  void commit(const mpc::Vec2& u_applied) noexcept override;
  /// "plan", "plan_done". @note Real-time safe.
  [[nodiscard]] std::span<const std::string_view> status_names() const noexcept override;

  [[nodiscard]] const identification::PlanPlayer& player() const noexcept { return player_; }

 private:
  [[nodiscard]] runtime::FaultInfo abort_fault() const noexcept;

  const identification::StepTestPlan* plan_;
  identification::Recording* recording_;
  identification::PlanPlayer player_;
  double k_theta_;
  mpc::Vec2 y_{};
  bool record_ = false;  // the last update() played a sample of the plan
};

/// One identification run: plan, recording, law and the loop that plays them on `daq`.
///
/// Lifecycle: construct (builds and checks the plan, allocates everything) -> `start()` ->
/// `running()` while it plays -> `wait()` -> on runtime::LoopExit::kDurationElapsed `complete()` is
/// true and `estimate_run()` may be called. Not copyable or movable (the loop points into it).
class IdentificationRun {
 public:
  /// `options` are the loop's (mode, sensors, sim, signals...); its `cycles` is set to the plan
  /// length plus the loop's 0 V stop sample. No telemetry or fault report file without
  /// `out_dir`.
  /// @throws std::invalid_argument naming the `identification.*` or `controller.*` key on a bad
  /// plan, std::runtime_error when the output files cannot be created.
  IdentificationRun(const config::Config& cfg, hal::Daq& daq, runtime::RunOptions options,
                    const std::filesystem::path& out_dir = {});
  IdentificationRun(const IdentificationRun&) = delete;
  IdentificationRun& operator=(const IdentificationRun&) = delete;

  /// Arms at the first sample and starts the loop (runtime::RtLoop::start, same exceptions).
  void start();
  [[nodiscard]] bool running() const noexcept { return loop_.running(); }
  void request_stop() noexcept { loop_.request_stop(); }
  /// Joins the loop (runtime::RtLoop::wait).
  runtime::LoopExit wait() noexcept { return loop_.wait(); }
  /// True after a run that played every sample of the plan without a fault.
  [[nodiscard]] bool complete() const noexcept;

  [[nodiscard]] const identification::StepTestPlan& plan() const noexcept { return plan_; }
  [[nodiscard]] const identification::EstimateOptions& options() const noexcept { return est_; }
  [[nodiscard]] const identification::Recording& recording() const noexcept { return rec_; }
  [[nodiscard]] const PlanLaw& law() const noexcept { return law_; }
  [[nodiscard]] const runtime::RtLoop& loop() const noexcept { return loop_; }
  [[nodiscard]] runtime::RtLoop& loop() noexcept { return loop_; }

 private:
  identification::StepTestPlan plan_;
  identification::EstimateOptions est_;
  identification::Recording rec_;
  PlanLaw law_;
  runtime::RtLoop loop_;  // last: destroyed first, so its thread is joined before the law goes
};

/// The segment of the plan that sample `i` belongs to, as "motor step 2/3" (progress lines and
/// abort messages). @note Not real-time safe.
[[nodiscard]] std::string describe_sample(const identification::StepTestPlan& plan, std::int64_t i);

/// Estimates the four step models of a complete run and checks that they have the plant's
/// structure (theta <- v_m integrating, the others not: what step_models_for() accepts).
/// @throws identification::EstimationError saying what the data did not show.
/// @note Not real-time safe.
[[nodiscard]] identification::Identification estimate_run(const IdentificationRun& run);

/// Metadata of a model identified with `cfg` on `backend` (rig, plan, noise, fit, horizons,
/// git revision; the date is filled in on write). @note Not real-time safe.
[[nodiscard]] config::ModelMetadata model_metadata(const config::Config& cfg,
                                                   const std::string& backend,
                                                   const identification::IdentificationReport& r);

/// The summary table `identify` prints: per pair gain or slope, 95 % settling time, suggested
/// horizon, fit quality; noise per channel. @note Not real-time safe.
[[nodiscard]] std::string format_identification(const identification::Identification& id,
                                                const config::Config& cfg);

/// Writes the step responses of `models` as the CSV of tools/plot_step_responses.py
/// (`t_s,v_theta_per_v_m,v_vib_per_v_m,v_theta_per_v_p,v_vib_per_v_p`, a_0 = 0 first).
/// @throws std::runtime_error naming the file. @note Not real-time safe.
void write_step_models_csv(const std::filesystem::path& file, const mpc::PlantStepModels& models,
                           const std::string& title);

}  // namespace flexctl::app
