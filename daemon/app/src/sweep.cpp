#include "flexctl/app/sweep.hpp"

#include <algorithm>
#include <atomic>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <exception>
#include <map>
#include <mutex>
#include <set>
#include <stdexcept>
#include <thread>
#include <utility>

#include "flexctl/app/setup.hpp"
#include "flexctl/app/simulate.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "flexctl/version.hpp"

namespace flexctl::app {

namespace {

std::string_view trim(std::string_view s) {
  const auto first = s.find_first_not_of(" \t");
  if (first == std::string_view::npos) return {};
  const auto last = s.find_last_not_of(" \t");
  return s.substr(first, last - first + 1);
}

/// The whole of `s` as a finite double.
std::optional<double> whole_number(std::string_view s) {
  double v = 0.0;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size() || !std::isfinite(v)) return {};
  return v;
}

/// The whole of `s` as a non-negative integer.
std::optional<long long> whole_count(std::string_view s) {
  long long v = 0;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size() || v < 0) return {};
  return v;
}

/// `a:b:n` with three numbers, n a count; empty when the text is not of that form.
std::optional<std::vector<std::string>> linear_values(std::string_view spec,
                                                      const std::string& where) {
  const auto c1 = spec.find(':');
  if (c1 == std::string_view::npos) return {};
  const auto c2 = spec.find(':', c1 + 1);
  if (c2 == std::string_view::npos || spec.find(':', c2 + 1) != std::string_view::npos) return {};
  const auto a = whole_number(trim(spec.substr(0, c1)));
  const auto b = whole_number(trim(spec.substr(c1 + 1, c2 - c1 - 1)));
  const auto n = whole_count(trim(spec.substr(c2 + 1)));
  if (!a || !b || !n) return {};
  if (*n < 2 || static_cast<unsigned long long>(*n) > kMaxAxisValues) {
    throw std::invalid_argument(where + ": a:b:n needs n in [2, " + std::to_string(kMaxAxisValues) +
                                "], got " + std::to_string(*n));
  }
  std::vector<std::string> values;
  const auto last = static_cast<double>(*n - 1);
  for (long long i = 0; i < *n; ++i) {
    // Weighted ends rather than a + i h: the last value is b itself, not b plus round-off.
    const auto k = static_cast<double>(i);
    const double v = (*a * (last - k) + *b * k) / last;
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.12g", v);
    values.emplace_back(buf);
  }
  return values;
}

/// Splits at the commas outside brackets, braces and quotes.
std::vector<std::string> list_values(std::string_view spec, const std::string& where) {
  std::vector<std::string> values;
  int depth = 0;
  char quote = 0;
  std::size_t start = 0;
  for (std::size_t i = 0; i <= spec.size(); ++i) {
    const char c = i < spec.size() ? spec[i] : ',';
    if (quote != 0) {
      if (c == '\\' && quote == '"') {
        ++i;
      } else if (c == quote) {
        quote = 0;
      }
      continue;
    }
    if (c == '"' || c == '\'') {
      quote = c;
    } else if (c == '[' || c == '{') {
      ++depth;
    } else if (c == ']' || c == '}') {
      --depth;
    } else if (c == ',' && depth <= 0) {
      const std::string_view v = trim(spec.substr(start, i - start));
      if (v.empty()) {
        throw std::invalid_argument(where + ": value " + std::to_string(values.size() + 1) +
                                    " is empty");
      }
      values.emplace_back(v);
      start = i + 1;
    }
  }
  if (quote != 0) throw std::invalid_argument(where + ": a quote is not closed");
  if (values.size() > kMaxAxisValues) {
    throw std::invalid_argument(where + ": more than " + std::to_string(kMaxAxisValues) +
                                " values");
  }
  return values;
}

/// "key=value, key=value" of a combination, or "the base configuration" without axes.
std::string values_text(const std::vector<std::string>& overrides) {
  if (overrides.empty()) return "the base configuration";
  std::string s;
  for (const std::string& o : overrides) s += (s.empty() ? "" : ", ") + o;
  return s;
}

/// The key of a `key=value` override.
std::string_view override_key(std::string_view assignment) {
  return trim(assignment.substr(0, assignment.find('=')));
}

/// Exactly what hal::BeamModel and exact_step_models read of a configuration, as text: points
/// with equal text share one plant model and one set of step models.
std::string model_key(const config::Config& cfg) {
  config::Config k;
  k.plant = cfg.plant;
  k.loop.period_ms = cfg.loop.period_ms;
  k.controller.model_length_s = cfg.controller.model_length_s;
  return config::to_yaml(k);
}

}  // namespace

SweepAxis parse_axis(std::string_view arg) {
  const std::string where = "--vary " + std::string(arg);
  const auto eq = arg.find('=');
  if (eq == std::string_view::npos) {
    throw std::invalid_argument(where + ": expected key.path=a:b:n or key.path=v1,v2,...");
  }
  SweepAxis axis;
  axis.key = std::string(trim(arg.substr(0, eq)));
  if (axis.key.empty()) throw std::invalid_argument(where + ": the key before '=' is empty");
  const std::string_view spec = arg.substr(eq + 1);
  if (auto linear = linear_values(spec, where)) {
    axis.values = std::move(*linear);
  } else {
    axis.values = list_values(spec, where);
  }
  std::set<std::string> seen;
  for (const std::string& v : axis.values) {
    if (!seen.insert(v).second) {
      throw std::invalid_argument(where + ": the value " + v + " is given twice");
    }
  }
  return axis;
}

Shard parse_shard(std::string_view text) {
  const std::string where = "--shard " + std::string(text);
  const auto slash = text.find('/');
  const auto i =
      slash == std::string_view::npos ? std::nullopt : whole_count(text.substr(0, slash));
  const auto n =
      slash == std::string_view::npos ? std::nullopt : whole_count(text.substr(slash + 1));
  if (!i || !n) throw std::invalid_argument(where + ": expected i/n, e.g. 0/8");
  if (*n < 1 || static_cast<unsigned long long>(*n) > kMaxSweepRuns) {
    throw std::invalid_argument(where + ": n must be in [1, " + std::to_string(kMaxSweepRuns) +
                                "]");
  }
  if (*i >= *n) {
    throw std::invalid_argument(where + ": i must be in [0, " + std::to_string(*n - 1) + "]");
  }
  return {static_cast<int>(*i), static_cast<int>(*n)};
}

std::optional<Shard> shard_from_slurm(const EnvLookup& env) {
  const char* id = env("SLURM_ARRAY_TASK_ID");
  const char* count = env("SLURM_ARRAY_TASK_COUNT");
  if (id == nullptr && count == nullptr) return std::nullopt;
  if (id == nullptr || count == nullptr) {
    throw std::invalid_argument(
        std::string("SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT must be set together, got "
                    "only ") +
        (id != nullptr ? "SLURM_ARRAY_TASK_ID" : "SLURM_ARRAY_TASK_COUNT") + "; or give --shard");
  }
  const auto value = [&env](const char* name) -> std::optional<long long> {
    const char* v = env(name);
    if (v == nullptr) return std::nullopt;
    const auto n = whole_count(trim(v));
    if (!n) {
      throw std::invalid_argument(std::string(name) + "=" + v +
                                  ": not a non-negative integer; or give --shard");
    }
    return n;
  };
  const long long n = *value("SLURM_ARRAY_TASK_COUNT");
  const long long i = *value("SLURM_ARRAY_TASK_ID");
  const auto dense = [&](const char* name, long long expected) {
    if (const auto v = value(name); v && *v != expected) {
      throw std::invalid_argument(
          std::string(name) + "=" + std::to_string(*v) + ": the task ids are shard indices only " +
          "in a job array from 0 with step 1 (sbatch --array=0-" + std::to_string(n - 1) +
          "), where it would be " + std::to_string(expected) + "; or give --shard");
    }
  };
  dense("SLURM_ARRAY_TASK_MIN", 0);
  dense("SLURM_ARRAY_TASK_STEP", 1);
  dense("SLURM_ARRAY_TASK_MAX", n - 1);
  return parse_shard(std::to_string(i) + "/" + std::to_string(n));
}

std::vector<SweepPoint> expand_grid(const std::vector<SweepAxis>& axes,
                                    const std::vector<mpc::SchemeKind>& schemes) {
  std::size_t combinations = 1;
  for (const SweepAxis& a : axes) combinations *= a.values.size();
  std::vector<SweepPoint> points;
  points.reserve(combinations * schemes.size());
  std::vector<std::size_t> digit(axes.size(), 0);  // mixed radix, the last axis fastest
  for (std::size_t c = 0; c < combinations; ++c) {
    std::vector<std::string> values;
    for (std::size_t a = 0; a < axes.size(); ++a) values.push_back(axes[a].values[digit[a]]);
    for (const mpc::SchemeKind k : schemes) {
      points.push_back({points.size(), c, values, k});
    }
    for (std::size_t a = axes.size(); a-- > 0;) {
      if (++digit[a] < axes[a].values.size()) break;
      digit[a] = 0;
    }
  }
  return points;
}

std::vector<std::string> point_overrides(const std::vector<SweepAxis>& axes,
                                         const SweepPoint& point) {
  std::vector<std::string> out;
  for (std::size_t a = 0; a < axes.size(); ++a) out.push_back(axes[a].key + "=" + point.values[a]);
  return out;
}

std::string_view to_string(RunStatus s) noexcept {
  switch (s) {
    case RunStatus::kOk:
      return "ok";
    case RunStatus::kFault:
      return "fault";
    case RunStatus::kSetupError:
      return "setup_error";
  }
  return "unknown";
}

std::optional<RunStatus> parse_run_status(std::string_view name) noexcept {
  for (const RunStatus s : {RunStatus::kOk, RunStatus::kFault, RunStatus::kSetupError}) {
    if (to_string(s) == name) return s;
  }
  return std::nullopt;
}

std::vector<MetricSummary> summarize(std::span<const SweepRun* const> runs) {
  std::vector<MetricSummary> out(kMetricFields.size());
  std::vector<double> values;
  for (std::size_t f = 0; f < kMetricFields.size(); ++f) {
    values.clear();
    for (const SweepRun* r : runs) {
      if (r->status != RunStatus::kOk || !r->metrics) continue;
      const std::optional<double> v = kMetricFields[f].get(*r->metrics);
      if (v && std::isfinite(*v)) values.push_back(*v);
    }
    MetricSummary& s = out[f];
    s.n = values.size();
    if (values.empty()) continue;
    double sum = 0.0;
    for (const double v : values) sum += v;
    const double mean = sum / static_cast<double>(values.size());
    s.mean = mean;
    if (values.size() < 2) continue;
    double squares = 0.0;
    for (const double v : values) squares += (v - mean) * (v - mean);
    s.std = std::sqrt(squares / static_cast<double>(values.size() - 1));
  }
  return out;
}

std::vector<PointRuns> runs_by_point(const SweepResult& result) {
  std::vector<PointRuns> out;
  for (const SweepRun& r : result.runs) {
    if (out.empty() || out.back().point != r.point) out.push_back({r.point, {}});
    out.back().runs.push_back(&r);
  }
  return out;
}

/// What the points of one combination of axis values share.
struct SweepPlan::Setting {
  /// The plant model, its step models and the observers' realisations of them, shared by
  /// every combination with the same model_key (read-only but for the thread-safe cache).
  struct Models {
    explicit Models(const config::Config& cfg)
        : plant(cfg.plant),
          models(exact_step_models(plant, period_s(cfg), model_length_samples(cfg))) {}
    hal::BeamModel plant;
    mpc::PlantStepModels models;
    mpc::RealizationCache realizations;
  };
  config::Config config;
  std::shared_ptr<Models> models;
};

SweepPlan::SweepPlan(SweepSpec spec) {
  if (spec.schemes.empty()) throw std::invalid_argument("sweep: no scheme to run");
  for (std::size_t i = 0; i < spec.schemes.size(); ++i) {
    if (std::find(spec.schemes.begin(), spec.schemes.begin() + static_cast<std::ptrdiff_t>(i),
                  spec.schemes[i]) != spec.schemes.begin() + static_cast<std::ptrdiff_t>(i)) {
      throw std::invalid_argument("--scheme: " + std::string(mpc::to_string(spec.schemes[i])) +
                                  " is given twice");
    }
  }
  if (spec.seeds < 1 || spec.seeds > 10'000) {
    throw std::invalid_argument("--seeds " + std::to_string(spec.seeds) + " must be in [1, 10000]");
  }
  if (!(spec.duration_s > 0.0) || !(spec.duration_s <= 3600.0)) {
    throw std::invalid_argument("--duration " + std::to_string(spec.duration_s) +
                                " must be in (0, 3600] s");
  }
  std::size_t runs = spec.schemes.size() * static_cast<std::size_t>(spec.seeds);
  for (std::size_t a = 0; a < spec.axes.size(); ++a) {
    const SweepAxis& axis = spec.axes[a];
    for (std::size_t b = 0; b < a; ++b) {
      if (spec.axes[b].key == axis.key) {
        throw std::invalid_argument("--vary " + axis.key + " is given twice");
      }
    }
    for (const std::string& o : spec.base.overrides) {
      if (override_key(o) == axis.key) {
        throw std::invalid_argument("--vary " + axis.key + " is also set by --set " + o +
                                    ", which every point would override");
      }
    }
    if (axis.values.empty()) throw std::invalid_argument("--vary " + axis.key + ": no value");
    if (axis.values.size() > kMaxSweepRuns / runs) {
      throw std::invalid_argument("the sweep has more than " + std::to_string(kMaxSweepRuns) +
                                  " runs");
    }
    runs *= axis.values.size();
  }

  const config::Config base = config::load(spec.base);
  header_.flexctl = std::string(kVersion) + " (" + kGitRevision + ")";
  header_.preset = base.preset;
  header_.config_file = spec.base.config_file;
  header_.set = spec.base.overrides;
  header_.fingerprint = config::fingerprint(base);
  header_.axes = std::move(spec.axes);
  header_.schemes = std::move(spec.schemes);
  header_.seeds = spec.seeds;
  header_.duration_s = spec.duration_s;
  points_ = expand_grid(header_.axes, header_.schemes);

  const std::size_t combinations = points_.size() / header_.schemes.size();
  std::map<std::string, std::shared_ptr<Setting::Models>> shared;
  for (std::size_t c = 0; c < combinations; ++c) {
    const SweepPoint& first = points_[c * header_.schemes.size()];
    const std::vector<std::string> overrides = point_overrides(header_.axes, first);
    const std::string label = "sweep point " + values_text(overrides) + " (" +
                              std::to_string(c + 1) + " of " + std::to_string(combinations) + ")";
    config::LoadRequest request = spec.base;
    request.overrides.insert(request.overrides.end(), overrides.begin(), overrides.end());
    auto setting = std::make_unique<Setting>();
    try {
      setting->config = config::load(request);
    } catch (const config::ConfigError& e) {
      throw config::ConfigError(label + ": " + e.what());
    }
    std::shared_ptr<Setting::Models>& models = shared[model_key(setting->config)];
    try {
      if (!models) models = std::make_shared<Setting::Models>(setting->config);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(label + ": " + e.what());
    }
    setting->models = models;
    for (const mpc::SchemeKind k : header_.schemes) {
      try {
        (void)build_scheme(setting->config, k, models->models, &models->realizations);
      } catch (const std::invalid_argument& e) {
        throw std::invalid_argument(label + ", scheme " + std::string(mpc::to_string(k)) + ": " +
                                    e.what());
      }
    }
    settings_.push_back(std::move(setting));
  }
}

SweepPlan::~SweepPlan() = default;

std::size_t SweepPlan::run_count() const noexcept {
  return points_.size() * static_cast<std::size_t>(header_.seeds);
}

std::size_t SweepPlan::run_count(Shard shard) const noexcept {
  const std::size_t total = run_count();
  const auto i = static_cast<std::size_t>(shard.index);
  const auto n = static_cast<std::size_t>(shard.count);
  return i < total ? (total - i + n - 1) / n : 0;
}

SweepRun SweepPlan::run_one(std::size_t run_index) const {
  const auto seeds = static_cast<std::size_t>(header_.seeds);
  const SweepPoint& point = points_[run_index / seeds];
  const Setting& setting = *settings_[point.setting];
  config::Config cfg = setting.config;
  const auto seed_index = static_cast<int>(run_index % seeds);
  cfg.sim.seed += static_cast<std::uint64_t>(seed_index);  // common to every point and scheme
  SweepRun out;
  out.point = point.index;
  out.seed_index = seed_index;
  out.seed = cfg.sim.seed;
  try {
    // The metrics need neither the samples nor the trace, which would cost a run's memory.
    const SimulationResult r = simulate(
        cfg, setting.models->plant, setting.models->models, point.scheme, header_.duration_s, {},
        {}, &setting.models->realizations, {.samples = false, .trace = false});
    if (r.faulted) {
      out.status = RunStatus::kFault;
      out.fault = r.fault;
    } else {
      out.metrics = r.metrics;
    }
  } catch (const std::invalid_argument& e) {
    out.status = RunStatus::kSetupError;
    out.fault = e.what();
  }
  return out;
}

SweepResult SweepPlan::run(Shard shard, int jobs, const SweepProgressFn& progress) const {
  if (jobs < 1) throw std::invalid_argument("--jobs " + std::to_string(jobs) + " must be >= 1");
  if (shard.count < 1 || shard.index < 0 || shard.index >= shard.count) {
    throw std::invalid_argument("shard " + std::to_string(shard.index) + "/" +
                                std::to_string(shard.count) + " is out of range");
  }
  const std::size_t n = run_count(shard);
  std::vector<SweepRun> runs(n);
  std::atomic<std::size_t> next{0};
  std::atomic<bool> stop{false};
  std::mutex mutex;  // guards done, not_ok, error and the progress call
  std::size_t done = 0;
  std::size_t not_ok = 0;
  std::exception_ptr error;
  // Each worker takes the next run of the shard; a run's result goes to its own slot, so the
  // order the runs finish in shows nowhere.
  auto worker = [&] {
    for (std::size_t i = next++; i < n && !stop; i = next++) {
      try {
        runs[i] = run_one(static_cast<std::size_t>(shard.index) +
                          i * static_cast<std::size_t>(shard.count));
        const std::lock_guard lock(mutex);
        ++done;
        if (runs[i].status != RunStatus::kOk) ++not_ok;
        if (progress) progress(done, n, not_ok);
      } catch (...) {
        const std::lock_guard lock(mutex);
        if (!error) error = std::current_exception();
        stop = true;
      }
    }
  };
  {
    std::vector<std::jthread> helpers;
    const std::size_t threads =
        std::min(static_cast<std::size_t>(jobs), std::max<std::size_t>(n, 1));
    for (std::size_t t = 1; t < threads; ++t) helpers.emplace_back(worker);
    worker();
  }
  if (error) std::rethrow_exception(error);
  SweepResult result;
  result.header = header_;
  if (shard.count > 1) result.shard = shard;
  result.runs = std::move(runs);
  return result;
}

}  // namespace flexctl::app
