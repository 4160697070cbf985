#include <sched.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "flexctl/app/commands.hpp"
#include "flexctl/app/plots.hpp"
#include "flexctl/app/sweep.hpp"
#include "flexctl/app/sweep_json.hpp"
#include "flexctl/runtime/rt.hpp"

namespace flexctl::app {

namespace {

/// The metrics the table always shows; --metric adds its own if it is not one of them.
constexpr std::string_view kTableMetrics[] = {"tip_max_14_15_mm", "damping_ratio_pct",
                                              "mean_angular_velocity_deg_s", "rotation_time_s"};
/// Faults listed under the table; the JSON and the CSV have every one.
constexpr std::size_t kListedFaults = 10;

/// CPUs this process may run on (taskset, cgroup cpusets), at least 1.
int available_cpus() {
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof set, &set) == 0) return std::max(1, CPU_COUNT(&set));
  return static_cast<int>(std::max(1U, std::thread::hardware_concurrency()));
}

std::vector<mpc::SchemeKind> schemes_of(const std::vector<std::string>& names) {
  std::vector<mpc::SchemeKind> out;
  for (const std::string& n : names) {
    if (n == "all") {
      out.insert(out.end(), mpc::kAllSchemes.begin(), mpc::kAllSchemes.end());
    } else {
      out.push_back(mpc::parse_scheme(n));
    }
  }
  return out;
}

std::string metric_names() {
  std::string s;
  for (const MetricField& f : kMetricFields) s += (s.empty() ? "" : ", ") + std::string(f.name);
  return s;
}

/// The outputs of a sweep, checked and opened before it runs so that a mistake costs no run.
class Outputs {
 public:
  Outputs(const SweepOutputOptions& opt, const std::vector<SweepAxis>& axes) : opt_(opt) {
    if (find_metric(opt.metric) == nullptr) {
      throw std::invalid_argument("--metric " + opt.metric + ": not a metric (" + metric_names() +
                                  ")");
    }
    x_ = opt.x.empty() && !axes.empty() ? axes.front().key : opt.x;
    if (!opt.plot_dir.empty()) {
      if (x_.empty()) {
        throw std::invalid_argument(
            "--plot needs an x axis: vary a key (--vary) or give a metric with --x");
      }
      const bool is_axis =
          std::any_of(axes.begin(), axes.end(), [this](const SweepAxis& a) { return a.key == x_; });
      if (!is_axis && find_metric(x_) == nullptr) {
        throw std::invalid_argument("--x " + x_ + ": neither a varied key nor a metric (" +
                                    metric_names() + ")");
      }
      if (find_tool("plot_sweep.py").empty()) {
        throw std::invalid_argument(
            "--plot: tools/plot_sweep.py not found (set FLEXCTL_TOOLS_DIR)");
      }
      std::error_code ec;
      std::filesystem::create_directories(opt.plot_dir, ec);
      if (ec) throw std::invalid_argument("--plot " + opt.plot_dir + ": " + ec.message());
    }
    if (!opt.csv_path.empty()) {
      csv_ = std::make_unique<std::ofstream>(opt.csv_path);
      if (!*csv_)
        throw std::invalid_argument("--csv " + opt.csv_path + ": cannot open for writing");
    }
  }

  /// Writes the table or the JSON, the CSV and the figure. Returns the exit code.
  int write(const SweepResult& result) {
    const std::string doc = sweep_json(result);
    if (opt_.json) {
      std::cout << doc << "\n" << std::flush;
    } else {
      print_table(result);
    }
    if (csv_) {
      write_sweep_csv(*csv_, result);
      csv_->flush();
      if (!*csv_) throw std::runtime_error("cannot write " + opt_.csv_path);
    }
    std::fflush(stdout);  // the table before anything the plotting script prints
    if (!opt_.plot_dir.empty()) {
      const std::string json_path = (std::filesystem::path(opt_.plot_dir) / "sweep.json").string();
      std::ofstream f(json_path);
      f << doc << "\n";
      f.flush();
      if (!f) throw std::runtime_error("cannot write " + json_path);
      if (!run_python_tool("plot_sweep.py",
                           {json_path, opt_.plot_dir, "--metric", opt_.metric, "--x", x_})) {
        spdlog::error("plotting failed (python3-matplotlib missing?); the results are in {}",
                      json_path);
        return kExitInternal;
      }
    }
    return kExitOk;
  }

 private:
  void print_table(const SweepResult& result) const;

  const SweepOutputOptions& opt_;
  std::string x_;
  std::unique_ptr<std::ofstream> csv_;
};

/// "mean" or "mean +- std" of a summary, "-" when undefined.
std::string summary_text(const MetricSummary& s) {
  if (!s.mean) return "-";
  char buf[64];
  if (s.std) {
    std::snprintf(buf, sizeof buf, "%.4g +- %.2g", *s.mean, *s.std);
  } else {
    std::snprintf(buf, sizeof buf, "%.4g", *s.mean);
  }
  return buf;
}

void Outputs::print_table(const SweepResult& result) const {
  const SweepHeader& h = result.header;
  const std::vector<SweepPoint> points = expand_grid(h.axes, h.schemes);
  std::vector<std::size_t> metrics;
  for (const std::string_view name : kTableMetrics) {
    metrics.push_back(static_cast<std::size_t>(find_metric(name) - kMetricFields.data()));
  }
  const auto chosen = static_cast<std::size_t>(find_metric(opt_.metric) - kMetricFields.data());
  if (std::find(metrics.begin(), metrics.end(), chosen) == metrics.end()) metrics.push_back(chosen);

  std::printf("flexctl sweep: preset %s, %g s per run, %d seed(s) per point, %zu point(s)%s\n",
              h.preset.c_str(), h.duration_s, h.seeds, points.size(),
              result.shard ? (", shard " + std::to_string(result.shard->index) + "/" +
                              std::to_string(result.shard->count))
                                 .c_str()
                           : "");
  std::printf("each cell: mean +- sample std over the point's runs that define it\n\n");
  std::vector<std::vector<std::string>> rows;
  std::vector<std::string> head{"point"};
  for (const SweepAxis& a : h.axes) head.push_back(a.key);
  head.insert(head.end(), {"scheme", "ok"});
  for (const std::size_t m : metrics) {
    head.push_back(std::string(kMetricFields[m].name) + " [" + std::string(kMetricFields[m].unit) +
                   "]");
  }
  rows.push_back(head);
  std::vector<std::string> faults;
  for (const PointRuns& pr : runs_by_point(result)) {
    const SweepPoint& p = points.at(pr.point);
    std::vector<std::string> row{std::to_string(p.index)};
    row.insert(row.end(), p.values.begin(), p.values.end());
    row.emplace_back(mpc::to_string(p.scheme));
    std::size_t ok = 0;
    for (const SweepRun* r : pr.runs) {
      if (r->status == RunStatus::kOk) {
        ++ok;
      } else if (faults.size() < kListedFaults) {
        faults.push_back("point " + std::to_string(p.index) + " " +
                         std::string(mpc::to_string(p.scheme)) + ", seed " +
                         std::to_string(r->seed) + ": " + std::string(to_string(r->status)) + ": " +
                         r->fault);
      }
    }
    row.push_back(std::to_string(ok) + "/" + std::to_string(pr.runs.size()));
    const std::vector<MetricSummary> summary = summarize(pr.runs);
    for (const std::size_t m : metrics) row.push_back(summary_text(summary[m]));
    rows.push_back(std::move(row));
  }
  std::vector<std::size_t> width(head.size(), 0);
  for (const auto& row : rows) {
    for (std::size_t c = 0; c < row.size(); ++c) width[c] = std::max(width[c], row[c].size());
  }
  for (const auto& row : rows) {
    std::string line;
    for (std::size_t c = 0; c < row.size(); ++c) {
      line += row[c];
      if (c + 1 < row.size()) line += std::string(width[c] - row[c].size() + 2, ' ');
    }
    std::printf("%s\n", line.c_str());
  }
  if (!faults.empty()) {
    std::printf("\nruns that did not finish (status, metrics null in --json and --csv):\n");
    for (const std::string& f : faults) std::printf("  %s\n", f.c_str());
  }
}

/// The progress line on a terminal, at most ten times a second.
class ProgressLine {
 public:
  explicit ProgressLine(bool enabled) : enabled_(enabled) {}
  void operator()(std::size_t done, std::size_t total, std::size_t not_ok) {
    if (!enabled_) return;
    const auto now = std::chrono::steady_clock::now();
    if (done < total && now - last_ < std::chrono::milliseconds(100)) return;
    last_ = now;
    std::fprintf(stderr, "\rsweep: %zu / %zu runs, %zu not ok, %.1f s", done, total, not_ok,
                 std::chrono::duration<double>(now - start_).count());
    if (done == total) std::fprintf(stderr, "\r\033[K");
  }

 private:
  bool enabled_;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
  std::chrono::steady_clock::time_point last_{};
};

std::string read_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::invalid_argument(path + ": cannot read");
  std::ostringstream ss;
  ss << f.rdbuf();
  if (f.bad()) throw std::invalid_argument(path + ": cannot read");
  return ss.str();
}

}  // namespace

int cmd_sweep(const config::LoadRequest& base, const SweepOptions& opt) {
  SweepSpec spec;
  spec.base = base;
  for (const std::string& v : opt.vary) spec.axes.push_back(parse_axis(v));
  spec.schemes = schemes_of(opt.schemes);
  spec.seeds = opt.seeds;
  spec.duration_s = opt.duration_s;
  if (opt.jobs < 0)
    throw std::invalid_argument("--jobs " + std::to_string(opt.jobs) + " must be >= 1");
  const int jobs = opt.jobs == 0 ? available_cpus() : opt.jobs;
  Shard shard;
  if (!opt.shard.empty()) {
    shard = parse_shard(opt.shard);
  } else if (const auto slurm = shard_from_slurm([](const char* n) { return std::getenv(n); })) {
    shard = *slurm;
    spdlog::info("shard {}/{} from SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT", shard.index,
                 shard.count);
  }

  // Runs allocate and free the same blocks over and over: keep them mapped (as simulate does).
  runtime::rt::retain_freed_heap();
  const auto wall0 = std::chrono::steady_clock::now();
  const SweepPlan plan(std::move(spec));
  // After the points are checked (a refused point leaves no empty CSV), before any run.
  Outputs outputs(opt.output, plan.header().axes);
  const std::size_t runs = plan.run_count(shard);
  spdlog::info(
      "{} point(s) x {} seed(s) = {} run(s){}, {} s each, on {} thread(s)", plan.points().size(),
      plan.header().seeds, plan.run_count(),
      shard.count > 1 ? fmt::format(", {} in shard {}/{}", runs, shard.index, shard.count)
                      : std::string(),
      plan.header().duration_s,
      std::min<std::size_t>(static_cast<std::size_t>(jobs), std::max<std::size_t>(runs, 1)));
  ProgressLine progress(isatty(STDERR_FILENO) == 1);
  const SweepResult result =
      plan.run(shard, jobs, [&progress](std::size_t done, std::size_t total, std::size_t not_ok) {
        progress(done, total, not_ok);
      });
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  std::size_t not_ok = 0;
  for (const SweepRun& r : result.runs) not_ok += r.status == RunStatus::kOk ? 0 : 1;
  spdlog::info("swept {} run(s) x {} s in {:.2f} s wall ({:.0f}x real time)", runs,
               plan.header().duration_s, wall_s,
               static_cast<double>(runs) * plan.header().duration_s / wall_s);
  if (not_ok > 0) {
    spdlog::warn(
        "{} of {} run(s) ended in a fault or a refused setup: results with their status "
        "and null metrics",
        not_ok, runs);
  }
  return outputs.write(result);
}

int cmd_sweep_merge(const SweepMergeOptions& opt) {
  if (opt.files.empty()) throw std::invalid_argument("sweep merge: give the shards' JSON files");
  std::vector<SweepResult> parts;
  for (const std::string& f : opt.files) parts.push_back(parse_sweep_json(read_file(f), f));
  const SweepResult merged = merge_sweep_results(std::move(parts), opt.files);
  Outputs outputs(opt.output, merged.header.axes);
  return outputs.write(merged);
}

}  // namespace flexctl::app
