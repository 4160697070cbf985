#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <iostream>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "flexctl/app/commands.hpp"
#include "flexctl/app/json.hpp"
#include "flexctl/app/plots.hpp"
#include "flexctl/app/run_dir.hpp"
#include "flexctl/app/run_json.hpp"
#include "flexctl/app/setup.hpp"
#include "flexctl/app/simulate.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "flexctl/runtime/rt.hpp"

namespace flexctl::app {

namespace {

/// One row of the paper's results: max tip after 15 s [mm], damping within 15 s [%].
struct PaperRow {
  mpc::SchemeKind scheme;
  double tip_mm;
  double damping_pct;
};

/// A results table of Hassan et al. 2007 and the preset that models its setting.
struct PaperTable {
  const char* preset;
  const char* name;  ///< e.g. "Table 4 (simulation)"
  PaperRow rows[4];
};

constexpr PaperTable kPaperTables[] = {
    {"paper-simulation",
     "Table 4 (simulation)",
     {{mpc::SchemeKind::kNC, 7.85, 1.48},
      {mpc::SchemeKind::kMC, 2.04, 2.59},
      {mpc::SchemeKind::kPC, 1.71, 2.58},
      {mpc::SchemeKind::kMP, 0.46, 3.66}}},
    // Table 5 gives the tip to one digit and the damping as an average over tests.
    {"lab-rig",
     "Table 5 (experiment)",
     {{mpc::SchemeKind::kNC, 5.0, 1.94},
      {mpc::SchemeKind::kMC, 2.0, 2.39},
      {mpc::SchemeKind::kPC, 2.0, 2.53},
      {mpc::SchemeKind::kMP, 0.6, 3.42}}},
};

/// The paper's table for the preset a configuration starts from; null for another preset.
const PaperTable* paper_table(const config::Config& cfg) {
  for (const PaperTable& t : kPaperTables) {
    if (cfg.preset == t.preset) return &t;
  }
  return nullptr;
}

const PaperRow* paper_row(const PaperTable* t, mpc::SchemeKind k) {
  if (t == nullptr) return nullptr;
  for (const PaperRow& r : t->rows) {
    if (r.scheme == k) return &r;
  }
  return nullptr;
}

/// "a.b.c" -> value of every leaf of config::to_yaml's output (list items as "[i]").
std::map<std::string, std::string> yaml_leaves(const std::string& yaml) {
  std::map<std::string, std::string> out;
  std::vector<std::pair<std::size_t, std::string>> path;  // (indent, key) of open sections
  std::map<std::string, int> items;                       // list items seen per section path
  std::istringstream in(yaml);
  for (std::string line; std::getline(in, line);) {
    if (const std::size_t c = line.find("  #"); c != std::string::npos) line.resize(c);
    std::size_t indent = line.find_first_not_of(' ');
    if (indent == std::string::npos || line[indent] == '#') continue;
    std::string content = line.substr(indent);
    while (!path.empty() && path.back().first >= indent) path.pop_back();
    auto joined = [&] {
      std::string p;
      for (const auto& [i, k] : path) p += k + ".";
      return p;
    };
    if (content.rfind("- ", 0) == 0) {
      const std::string parent = joined();
      path.emplace_back(indent, "[" + std::to_string(items[parent]++) + "]");
      content = content.substr(2);
      indent += 2;
    }
    const std::size_t colon = content.find(':');
    if (colon == std::string::npos) continue;
    const std::string key = content.substr(0, colon);
    std::string value = content.substr(colon + 1);
    value.erase(0, value.find_first_not_of(' '));
    value.erase(value.find_last_not_of(' ') + 1);
    if (value.empty()) {
      path.emplace_back(indent, key);
    } else {
      out[joined() + key] = value;
    }
  }
  return out;
}

/// Keys whose values differ between the configuration and the preset it starts from.
std::vector<std::string> differences_from_preset(const config::Config& cfg) {
  config::LoadRequest req;
  req.preset = cfg.preset;
  const std::map<std::string, std::string> mine = yaml_leaves(config::to_yaml(cfg));
  const std::map<std::string, std::string> base = yaml_leaves(config::to_yaml(config::load(req)));
  std::vector<std::string> keys;
  for (const auto& [k, v] : mine) {
    const auto it = base.find(k);
    if (it == base.end() || it->second != v) keys.push_back(k);
  }
  for (const auto& [k, v] : base) {
    if (mine.find(k) == mine.end()) keys.push_back(k);
  }
  return keys;
}

/// One line saying that the paper's table belongs to the preset, not to this configuration.
std::string custom_note(const config::Config& cfg, const PaperTable* table) {
  const std::vector<std::string> keys = differences_from_preset(cfg);
  if (keys.empty() || table == nullptr) return {};
  std::string named;
  for (std::size_t i = 0; i < keys.size() && i < 3; ++i) named += (i ? ", " : "") + keys[i];
  if (keys.size() > 3) named += ", ...";
  return "note: custom configuration (" + std::to_string(keys.size()) +
         (keys.size() == 1 ? " setting differs" : " settings differ") + " from preset " +
         cfg.preset + ": " + named + "); the paper's " + table->name +
         " is set beside it as that preset's";
}

std::vector<mpc::SchemeKind> schemes_of(const std::string& name) {
  if (name == "all") return {mpc::kAllSchemes.begin(), mpc::kAllSchemes.end()};
  return {mpc::parse_scheme(name)};
}

std::string fmt_opt(const std::optional<double>& v, const char* f) {
  if (!v) return "-";
  char buf[32];
  std::snprintf(buf, sizeof buf, f, *v);
  return buf;
}

void write_json(const std::vector<SimulationResult>& results, const PaperTable* table,
                const std::string& note) {
  JsonWriter j;
  j.begin_object().key("runs").begin_array();
  for (const SimulationResult& r : results) {
    j.begin_object().key("scheme").value(mpc::to_string(r.scheme));
    write_metrics_json(j, r.metrics);
    write_qp_json(j, r.dmc_status_counts, r.max_qp_iterations);
    j.key("faulted").value(r.faulted);
    if (const PaperRow* p = paper_row(table, r.scheme)) {
      j.key("paper").begin_object().key("table").value(table->name);
      j.key("tip_max_mm").value(p->tip_mm).key("damping_ratio_pct").value(p->damping_pct);
      j.end_object();
    }
    j.end_object();
  }
  j.end_array();
  if (!note.empty()) j.key("note").value(note);
  j.end_object();
  std::cout << j.str() << "\n";
}

void write_table(const config::Config& cfg, const std::vector<SimulationResult>& results,
                 double duration_s, const PaperTable* table, const std::string& note) {
  std::printf("flexctl simulate: preset %s, Ts %.3g ms, setpoint %.3g deg, %.3g s per scheme\n",
              cfg.preset.c_str(), cfg.loop.period_ms, cfg.motion.setpoint_deg, duration_s);
  if (table != nullptr) {
    std::printf("beside: Hassan et al. 2007, %s: max tip after 15 s, damping within 15 s\n",
                table->name);
  }
  if (!note.empty()) std::printf("%s\n", note.c_str());
  std::printf("\n");
  std::printf("%-6s %12s %12s %10s %10s %10s %10s %10s %16s | %11s %10s\n", "scheme", "tip14-15 mm",
              "tip>t98 mm", "damping %", "theta deg", "t98 s", "|v_m| V", "|v_p| V",
              "QP c/lim/max it", "paper tip mm", "paper %");
  for (const SimulationResult& r : results) {
    const RunMetrics& m = r.metrics;
    const PaperRow* p = paper_row(table, r.scheme);
    char qp[48];
    std::snprintf(
        qp, sizeof qp, "%llu/%llu/%d",
        static_cast<unsigned long long>(
            r.dmc_status_counts[static_cast<std::size_t>(mpc::DmcStatus::kConstrained)]),
        static_cast<unsigned long long>(
            r.dmc_status_counts[static_cast<std::size_t>(mpc::DmcStatus::kIterationLimit)]),
        r.max_qp_iterations);
    std::printf("%-6s %12s %12s %10s %10.3f %10s %10.3g %10.3g %16s | %11s %10s%s\n",
                std::string(mpc::to_string(r.scheme)).c_str(),
                fmt_opt(m.tip_max_14_15_mm, "%.4f").c_str(),
                fmt_opt(m.tip_max_after_rotation_mm, "%.4f").c_str(),
                fmt_opt(m.damping_ratio_pct, "%.3f").c_str(), m.theta_final_deg,
                fmt_opt(m.rotation_time_s, "%.3f").c_str(), m.motor_v_peak, m.pzt_v_peak, qp,
                p ? fmt_opt(p->tip_mm, "%.2f").c_str() : "-",
                p ? fmt_opt(p->damping_pct, "%.2f").c_str() : "-",
                r.faulted ? ("  FAULT: " + r.fault).c_str() : "");
  }
}

}  // namespace

int cmd_simulate(const config::Config& cfg, const SimulateOptions& opt) {
  const std::vector<mpc::SchemeKind> kinds = schemes_of(opt.scheme);
  if (!(opt.duration_s > 0.0) || opt.duration_s > 3600.0) {
    throw std::invalid_argument("--duration " + std::to_string(opt.duration_s) +
                                " must be in (0, 3600] s");
  }
  if (!opt.out_dir.empty()) make_output_dir(opt.out_dir, "--out");
  // Every scheme allocates and frees the same large blocks (step models, ERA work space, the
  // metrics' tip store); keeping them mapped saves about a third of the run's CPU in page faults.
  runtime::rt::retain_freed_heap();
  const hal::BeamModel plant(cfg.plant);
  const mpc::PlantStepModels models = step_models_for(cfg, plant, opt.model_path, opt.force);
  spdlog::info("step models: {}", opt.model_path.empty()
                                      ? std::string("exact ZOH models of the plant")
                                      : "identified, " + opt.model_path);

  // NC, MC, PC and MP realise the same theta <- v_m models for their observers: one ERA.
  mpc::RealizationCache realizations;
  const bool tty = isatty(STDERR_FILENO) == 1;
  std::vector<SimulationResult> results(kinds.size());
  std::vector<std::exception_ptr> errors(kinds.size());
  const auto wall0 = std::chrono::steady_clock::now();
  auto run_one = [&](std::size_t i, bool with_progress) {
    const std::string name(mpc::to_string(kinds[i]));
    ProgressFn progress;
    if (with_progress) {
      progress = [&name](double done, double total) {
        std::fprintf(stderr, "\rsimulate %-4s %6.1f / %.1f s", name.c_str(), done, total);
        if (done >= total) std::fprintf(stderr, "\r\033[K");
      };
    }
    try {
      const std::filesystem::path dir(opt.out_dir);
      const std::string csv =
          opt.out_dir.empty() ? std::string() : (dir / ("telemetry_" + name + ".csv")).string();
      // The table needs neither the samples nor the trace; the figures need the trace.
      SimulationResult r =
          simulate(cfg, plant, models, kinds[i], opt.duration_s, progress, csv, &realizations,
                   {.samples = false, .trace = !opt.out_dir.empty()});
      if (!opt.out_dir.empty()) write_trace_csv((dir / ("trace_" + name + ".csv")).string(), r);
      r.trace = TruthTrace{};  // written; free it before the next scheme runs
      results[i] = std::move(r);
    } catch (...) {
      errors[i] = std::current_exception();
    }
  };
  // Each scheme's run is independent and single-threaded (its own scheme, SimDaq and seeded
  // noise), so running them on two workers changes nothing in the results, which are reported in
  // the order asked. Interactively (stderr a terminal) they run one by one to show progress.
  const std::size_t workers =
      tty ? 1
          : std::min<std::size_t>(
                {2, kinds.size(), std::max(1U, std::thread::hardware_concurrency())});
  if (workers <= 1) {
    for (std::size_t i = 0; i < kinds.size(); ++i) run_one(i, tty);
  } else {
    // Last scheme first: for `all` that is MIMO, whose observer has the largest Hankel SVD, so
    // the other worker runs the four schemes that share one realisation meanwhile.
    std::atomic<std::size_t> taken{0};
    auto worker = [&] {
      for (std::size_t n = taken++; n < kinds.size(); n = taken++)
        run_one(kinds.size() - 1 - n, false);
    };
    std::thread helper(worker);
    worker();
    helper.join();
  }
  bool any_fault = false;
  for (std::size_t i = 0; i < kinds.size(); ++i) {
    if (errors[i]) std::rethrow_exception(errors[i]);
    const SimulationResult& r = results[i];
    any_fault = any_fault || r.faulted;
    if (r.faulted) {
      spdlog::error("{}: fault {}; outputs were set to 0 V", mpc::to_string(r.scheme), r.fault);
    }
  }
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  spdlog::info("simulated {} scheme(s) x {} s in {:.3f} s wall ({:.0f}x real time)", results.size(),
               opt.duration_s, wall_s,
               static_cast<double>(results.size()) * opt.duration_s / wall_s);

  const PaperTable* table = paper_table(cfg);
  const std::string note = custom_note(cfg, table);
  if (opt.json) {
    write_json(results, table, note);
  } else {
    write_table(cfg, results, opt.duration_s, table, note);
  }
  if (!opt.out_dir.empty() && opt.plots) {
    std::vector<std::string> names;
    for (const SimulationResult& r : results) names.emplace_back(mpc::to_string(r.scheme));
    if (!plot_simulation(opt.out_dir, names)) {
      spdlog::error("plotting failed (python3-matplotlib missing?); the CSV files are in {}",
                    opt.out_dir);
      return kExitInternal;
    }
  }
  return any_fault ? kExitFault : kExitOk;
}

}  // namespace flexctl::app
