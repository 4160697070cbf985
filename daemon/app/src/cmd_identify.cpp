#include <spdlog/fmt/fmt.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <numbers>
#include <stdexcept>
#include <thread>

#include "flexctl/app/commands.hpp"
#include "flexctl/app/identify.hpp"
#include "flexctl/app/json.hpp"
#include "flexctl/app/plots.hpp"
#include "flexctl/app/rig.hpp"
#include "flexctl/app/setup.hpp"
#include "flexctl/hal/sim_daq.hpp"
#include "flexctl/mpc/units.hpp"
#include "flexctl/runtime/fault_report.hpp"

namespace flexctl::app {

namespace {

void print_progress(const IdentificationRun& run, const runtime::LiveStatus& s, double k_theta) {
  const double total_s = run.plan().duration_s();
  const auto sample = static_cast<std::int64_t>(s.sample);
  std::fprintf(stderr,
               "\r\033[Kidentify t %7.1f / %.0f s  %-18s theta %6.2f deg  v_m %6.2f V  v_p %6.1f V",
               s.t_s, total_s, describe_sample(run.plan(), sample).c_str(),
               mpc::theta_deg_of(s.y[0], k_theta), s.u_applied[0], s.u_applied[1]);
}

void write_pair_json(JsonWriter& j, const identification::PairReport& p) {
  j.begin_object();
  j.key("integrating").value(p.integrating);
  j.key("gain").value(p.gain);
  j.key("slope").value(p.slope);
  j.key("settling_time_s").value(p.settling_time_s);
  j.key("suggested_horizon").value(p.suggested_horizon);
  j.key("normalised_residual").value(p.normalised_residual);
  j.key("residual_to_noise").value(p.residual_to_noise);
  j.key("snr").value(p.snr);
  j.key("significant").value(p.significant);
  j.end_object();
}

/// The fault that ended the run, with the sample, its place in the plan and the outputs of
/// that sample (0 V: the cycle zeroed them in the sample the fault latched).
int report_fault(const IdentificationRun& run, const config::Config& cfg, bool json) {
  const std::optional<runtime::FaultReport>& f = run.loop().last_fault();
  std::string what = "fault";
  mpc::Vec2 u{0.0, 0.0};
  std::uint64_t sample = 0;
  double t_s = 0.0;
  if (f) {
    what = describe(f->info);
    if (!f->detail.empty()) what += " (" + f->detail + ")";
    sample = f->sample;
    t_s = f->t_s;
    if (!f->cycles.empty()) u = f->cycles.back().u_applied;
  }
  const std::string place = describe_sample(run.plan(), static_cast<std::int64_t>(sample));
  spdlog::error(
      "identification aborted at t = {:.2f} s (sample {}, {}): {}; every output was set to 0 V "
      "in that sample (v_m {:g} V, v_p {:g} V); no model written",
      t_s, sample, place, what, u[0], u[1]);
  if (json) {
    JsonWriter j;
    j.begin_object().key("identify").begin_object();
    j.key("backend").value(cfg.daq.backend);
    j.key("exit").value(to_string(run.loop().stats().exit));
    j.key("fault").value(to_string(f ? f->info.fault : runtime::Fault::kNone));
    j.key("description").value(what);
    j.key("sample").value(static_cast<unsigned long long>(sample));
    j.key("t_s").value(t_s);
    j.key("segment").value(place);
    j.key("u_applied_v").begin_array().value(u[0]).value(u[1]).end_array();
    j.end_object().end_object();
    std::cout << j.str() << "\n";
  }
  return run.loop().stats().exit == runtime::LoopExit::kInternalError ? kExitInternal : kExitFault;
}

/// Identified (and, on the sim, exact) step responses as CSV and figure; false if plotting
/// failed.
bool plot(const IdentifyOptions& opt, const config::Config& cfg, const hal::BeamModel& plant,
          const mpc::PlantStepModels& identified, bool sim) {
  const std::filesystem::path dir(opt.plot_dir);
  std::filesystem::create_directories(dir);
  std::vector<std::string> csvs;
  const std::filesystem::path id_csv = dir / "identified.csv";
  write_step_models_csv(id_csv, identified, "flexctl identify: identified step responses");
  csvs.push_back(id_csv.string());
  if (sim) {
    // Only the simulated rig has an exact answer to set beside the identified one.
    const std::filesystem::path ex_csv = dir / "exact.csv";
    write_step_models_csv(ex_csv,
                          exact_step_models(plant, period_s(cfg), model_length_samples(cfg)),
                          "flexctl identify: exact ZOH step responses of the simulated plant");
    csvs.push_back(ex_csv.string());
  }
  spdlog::info("step responses written to {}", dir.string());
  if (!run_python_tool("plot_step_responses.py", csvs)) {
    spdlog::error("plotting failed (python3-matplotlib missing?); the CSV files are in {}",
                  dir.string());
    return false;
  }
  return true;
}

}  // namespace

int cmd_identify(const config::Config& cfg, const IdentifyOptions& opt) {
  if (opt.out.empty()) throw std::invalid_argument("identify needs --out MODEL.yaml");
  const std::filesystem::path out(opt.out);
  const std::filesystem::path parent = out.has_parent_path() ? out.parent_path() : ".";
  if (!std::filesystem::is_directory(parent)) {
    // Found now, not after minutes of stepping the rig.
    throw std::invalid_argument("--out " + opt.out + ": directory " + parent.string() +
                                " does not exist");
  }
  const bool sim = cfg.daq.backend == "sim";
  // Only the simulated rig can run ahead of the clock; hardware is always played in real time.
  const bool real_time = !sim || opt.real_time;
  const hal::BeamModel plant(cfg.plant);
  const Rig rig = open_rig(cfg, plant, real_time);
  const runtime::RunOptions ro =
      run_options(cfg, rig, real_time ? runtime::LoopMode::kRealTime : runtime::LoopMode::kStepped,
                  "flexctl identify (" + cfg.daq.backend + ")", false);
  IdentificationRun run(cfg, *rig.daq, ro);
  spdlog::info(
      "identify on {}{}: {} samples ({:.0f} s of test), {} repeats per MV, v_m {:g} V, "
      "v_p {:g} V, travel limit {:g} deg",
      cfg.daq.backend, real_time ? " in real time" : ", stepped time", run.plan().length(),
      run.plan().duration_s(), cfg.identification.repeats, cfg.identification.motor_amplitude_v,
      cfg.identification.pzt_amplitude_v, cfg.identification.travel_limit_deg);

  const auto wall0 = std::chrono::steady_clock::now();
  run.start();
  const bool tty = isatty(STDERR_FILENO) == 1;
  const auto poll = real_time ? std::chrono::milliseconds(200) : std::chrono::milliseconds(10);
  while (run.running()) {
    std::this_thread::sleep_for(poll);
    if (tty) print_progress(run, run.loop().live_status(), cfg.plant.potentiometer.gain_v_per_rad);
  }
  const runtime::LoopExit exit = run.wait();
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  if (tty) std::fprintf(stderr, "\r\033[K");

  if (exit == runtime::LoopExit::kFault || exit == runtime::LoopExit::kInternalError) {
    return report_fault(run, cfg, opt.json);
  }
  if (!run.complete()) {
    spdlog::error(
        "identification stopped ({}) after {} of {} samples; outputs at 0 V, no model "
        "written",
        to_string(exit), run.recording().size(), run.plan().length());
    return kExitInternal;
  }
  spdlog::info("played {} samples in {:.3f} s wall ({:.0f}x real time)", run.plan().length(),
               wall_s, run.plan().duration_s() / wall_s);

  identification::Identification id;
  try {
    id = estimate_run(run);
  } catch (const identification::EstimationError& e) {
    spdlog::error("estimation: {}; no model written", e.what());
    return kExitInternal;
  }
  config::write_model_file(opt.out, id.models, model_metadata(cfg, cfg.daq.backend, id.report));

  if (opt.json) {
    JsonWriter j;
    j.begin_object().key("identify").begin_object();
    j.key("backend").value(cfg.daq.backend);
    j.key("exit").value(to_string(exit));
    j.key("model").value(opt.out);
    j.key("ts_s").value(id.report.ts_s);
    j.key("model_length").value(id.report.model_length);
    j.key("samples").value(static_cast<long long>(id.report.samples));
    j.key("duration_s").value(run.plan().duration_s());
    j.key("wall_s").value(wall_s);
    j.key("pairs").begin_object();
    for (int cv = 0; cv < 2; ++cv) {
      for (int mv = 0; mv < 2; ++mv) {
        j.key(config::model_pair_key(cv, mv));
        write_pair_json(j,
                        id.report.pair[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)]);
      }
    }
    j.end_object();
    j.key("noise_v").begin_object();
    j.key("theta").value(id.report.noise_v[0]).key("vibration").value(id.report.noise_v[1]);
    j.end_object();
    j.end_object().end_object();
    std::cout << j.str() << "\n";
  } else {
    std::printf("flexctl identify: %s on %s, model written to %s\n", cfg.rig_name.c_str(),
                cfg.daq.backend.c_str(), opt.out.c_str());
    std::fputs(format_identification(id, cfg).c_str(), stdout);
  }
  if (!opt.plot_dir.empty() && !plot(opt, cfg, plant, id.models, sim)) return kExitInternal;
  return kExitOk;
}

}  // namespace flexctl::app
