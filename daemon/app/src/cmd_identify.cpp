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

#include "flexctl/app/client.hpp"
#include "flexctl/app/client_job.hpp"
#include "flexctl/app/commands.hpp"
#include "flexctl/app/daq_lock.hpp"
#include "flexctl/app/identify.hpp"
#include "flexctl/app/identify_job.hpp"
#include "flexctl/app/json.hpp"
#include "flexctl/app/json_reader.hpp"
#include "flexctl/app/plots.hpp"
#include "flexctl/app/progress.hpp"
#include "flexctl/app/rig.hpp"
#include "flexctl/app/run_dir.hpp"
#include "flexctl/app/setup.hpp"
#include "flexctl/hal/sim_daq.hpp"
#include "flexctl/mpc/units.hpp"
#include "flexctl/runtime/fault_report.hpp"

namespace flexctl::app {

namespace {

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

/// Prints a finished identification as `identify` does, here or from the service; returns its
/// exit code.
int print_identify(const IdentifyReport& r, bool json) {
  if (!r.error.empty()) {
    if (r.exit_code == kExitOk) {
      spdlog::warn("{}", r.error);
    } else {
      spdlog::error("{}", r.error);
    }
  }
  if (json) {
    std::cout << r.json << "\n";
  } else if (r.error.empty()) {
    std::fputs(r.text.c_str(), stdout);
  }
  return r.exit_code;
}

int identify_on_service(const std::string& socket, const IdentifyOptions& opt) {
  if (opt.config.given) {
    throw std::invalid_argument(
        "with --socket the service's configuration applies: --preset, --config, --set and "
        "--backend go to flexctl serve, not to identify");
  }
  if (!opt.out.empty() || !opt.run_dir.empty() || !opt.plot_dir.empty() || opt.real_time) {
    throw std::invalid_argument(
        "with --socket the model and the run's data go to the service's state directory (the "
        "answer names model_path and run_dir); --out, --run-dir, --plot and --real-time are for "
        "local identification");
  }
  const JsonValue last = run_served_job(socket, R"({"cmd":"identify"})");
  IdentifyReport r;
  const JsonValue* report = last.find("report");
  const JsonValue* report_text = last.find("report_text");
  const JsonValue* code = last.find("exit_code");
  if (report == nullptr || report_text == nullptr || code == nullptr || !code->is_number() ||
      !report_text->is_string()) {
    throw std::runtime_error("the service's last_run carries no identification report");
  }
  // Written again by the same writer: the same members in the same order, the numbers at the
  // writer's precision, so it reads exactly as a local identify --json.
  JsonWriter j;
  write_json_value(j, *report);
  r.json = j.str();
  r.exit_code = static_cast<int>(code->as_number());
  r.text = report_text->as_string();
  if (r.exit_code != kExitOk || r.text.rfind("flexctl identify:", 0) != 0) {
    r.error = r.text;
    while (!r.error.empty() && r.error.back() == '\n') r.error.pop_back();
  }
  return print_identify(r, opt.json);
}

int identify_locally(const config::Config& cfg, const IdentifyOptions& opt) {
  // Found now, not after minutes of stepping the rig.
  if (!opt.out.empty()) check_writable_file(opt.out, "--out");
  if (!opt.plot_dir.empty()) check_writable_dir(opt.plot_dir, "--plot");
  if (!opt.run_dir.empty()) prepare_out_dir(opt.run_dir, opt.overwrite);
  const bool sim = cfg.daq.backend == "sim";
  // Only the simulated rig can run ahead of the clock; hardware is always played in real time.
  const bool real_time = !sim || opt.real_time;
  const DaqLock lock(cfg, "", false);
  const hal::BeamModel plant(cfg.plant);
  Rig rig = open_rig(cfg, plant, real_time);
  const std::filesystem::path dir = opt.run_dir.empty() ? new_run_dir(kDefaultRunsDir, "identify")
                                                        : std::filesystem::path(opt.run_dir);
  IdentifyJob job(
      cfg, rig, dir,
      IdentifySpec{.mode = real_time ? runtime::LoopMode::kRealTime : runtime::LoopMode::kStepped,
                   .model_out = opt.out});
  job.start();
  const bool tty = isatty(STDERR_FILENO) == 1;
  const auto poll = real_time ? std::chrono::milliseconds(200) : std::chrono::milliseconds(10);
  while (job.running()) {
    std::this_thread::sleep_for(poll);
    if (tty) {
      const runtime::LiveStatus s = job.run().loop().live_status();
      Progress p = progress_of(s, cfg.plant.potentiometer.gain_v_per_rad);
      p.identify = true;
      p.duration_s = job.run().plan().duration_s();
      p.plan_step = describe_sample(job.run().plan(), static_cast<std::int64_t>(s.sample));
      std::fputs(format_progress(p).c_str(), stderr);
    }
  }
  if (tty) std::fputs(clear_progress(), stderr);
  const IdentifyReport& r = job.finish();
  const int code = print_identify(r, opt.json);
  if (r.model_written && !opt.plot_dir.empty() && r.id &&
      !plot(opt, cfg, plant, r.id->models, sim)) {
    return kExitInternal;
  }
  return code;
}

}  // namespace

int cmd_identify(const config::Config& cfg, const IdentifyOptions& opt) {
  const std::string socket = socket_path_from(opt.socket, "");
  if (!socket.empty()) return identify_on_service(socket, opt);
  return identify_locally(cfg, opt);
}

}  // namespace flexctl::app
