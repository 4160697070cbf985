#include "flexctl/app/sweep_json.hpp"

#include <algorithm>
#include <cmath>
#include <iterator>
#include <map>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <utility>

#include "flexctl/app/json.hpp"
#include "flexctl/app/run_json.hpp"

namespace flexctl::app {

namespace {

using nlohmann::json;

void write_header(JsonWriter& j, const SweepHeader& h, std::size_t points, std::size_t runs) {
  j.key("sweep").begin_object();
  j.key("flexctl").value(h.flexctl);
  j.key("preset").value(h.preset);
  j.key("config_file").value(h.config_file);
  j.key("set").begin_array();
  for (const std::string& s : h.set) j.value(s);
  j.end_array();
  j.key("config_fingerprint").value(h.fingerprint);
  j.key("duration_s").value(h.duration_s);
  j.key("seeds").value(h.seeds);
  j.key("schemes").begin_array();
  for (const mpc::SchemeKind k : h.schemes) j.value(mpc::to_string(k));
  j.end_array();
  j.key("vary").begin_array();
  for (const SweepAxis& a : h.axes) {
    j.begin_object().key("key").value(a.key).key("values").begin_array();
    for (const std::string& v : a.values) j.value(v);
    j.end_array().end_object();
  }
  j.end_array();
  j.key("points").value(static_cast<unsigned long long>(points));
  j.key("runs").value(static_cast<unsigned long long>(runs));
  j.key("metrics").begin_object();
  for (const MetricField& f : kMetricFields) j.key(f.name).value(f.unit);
  j.end_object();
  j.end_object();
}

void write_optional(JsonWriter& j, const std::optional<double>& v) {
  if (v) {
    j.value(*v);
  } else {
    j.null();
  }
}

void write_run(JsonWriter& j, const SweepRun& r) {
  j.begin_object();
  j.key("seed_index").value(r.seed_index);
  j.key("seed").value(static_cast<unsigned long long>(r.seed));
  j.key("status").value(to_string(r.status));
  j.key("fault");
  if (r.fault.empty()) {
    j.null();
  } else {
    j.value(r.fault);
  }
  j.key("metrics");
  if (r.metrics) {
    j.begin_object();
    write_metrics_json(j, *r.metrics);
    j.end_object();
  } else {
    j.null();
  }
  j.end_object();
}

/// Why `source`'s document is not what sweep_json writes.
[[noreturn]] void refuse(const std::string& source, const std::string& why) {
  throw std::invalid_argument(source + ": " + why);
}

SweepHeader read_header(const json& h, const std::string& source) {
  SweepHeader out;
  out.flexctl = h.at("flexctl").get<std::string>();
  out.preset = h.at("preset").get<std::string>();
  out.config_file = h.at("config_file").get<std::string>();
  out.set = h.at("set").get<std::vector<std::string>>();
  out.fingerprint = h.at("config_fingerprint").get<std::string>();
  out.duration_s = h.at("duration_s").get<double>();
  out.seeds = h.at("seeds").get<int>();
  if (out.seeds < 1) refuse(source, "seeds must be >= 1");
  for (const json& s : h.at("schemes")) {
    try {
      out.schemes.push_back(mpc::parse_scheme(s.get<std::string>()));
    } catch (const std::invalid_argument& e) {
      refuse(source, e.what());
    }
  }
  for (const json& a : h.at("vary")) {
    out.axes.push_back(
        {a.at("key").get<std::string>(), a.at("values").get<std::vector<std::string>>()});
  }
  return out;
}

std::optional<RunMetrics> read_metrics(const json& m) {
  if (m.is_null()) return std::nullopt;
  RunMetrics out;
  for (const MetricField& f : kMetricFields) {
    const json& v = m.at(std::string(f.name));
    f.set(out, v.is_null() ? std::nullopt : std::optional<double>(v.get<double>()));
  }
  return out;
}

/// The (index, count) of a result, an unsharded one as the single shard 0/1.
Shard shard_of(const SweepResult& r) { return r.shard.value_or(Shard{}); }

/// The first field in which two headers differ, for the message.
std::string first_difference(const SweepHeader& a, const SweepHeader& b) {
  if (a.flexctl != b.flexctl) return "flexctl " + b.flexctl + " against " + a.flexctl;
  if (a.preset != b.preset) return "preset " + b.preset + " against " + a.preset;
  if (a.config_file != b.config_file)
    return "config_file " + b.config_file + " against " + a.config_file;
  if (a.set != b.set) return "the --set overrides";
  if (a.fingerprint != b.fingerprint) return "the configuration (config_fingerprint)";
  if (a.duration_s != b.duration_s) return "duration_s";
  if (a.seeds != b.seeds) return "seeds";
  if (a.schemes != b.schemes) return "schemes";
  return "vary";
}

std::string csv_field(std::string_view s) {
  if (s.find_first_of(",\"\n\r") == std::string_view::npos) return std::string(s);
  std::string out = "\"";
  for (const char c : s) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

}  // namespace

std::string sweep_json(const SweepResult& result) {
  const std::vector<SweepPoint> points = expand_grid(result.header.axes, result.header.schemes);
  JsonWriter j(JsonNumbers::kRoundTrip);
  j.begin_object();
  write_header(j, result.header, points.size(),
               points.size() * static_cast<std::size_t>(result.header.seeds));
  if (result.shard) {
    j.key("shard").begin_object();
    j.key("index").value(result.shard->index).key("count").value(result.shard->count);
    j.end_object();
  }
  j.key("points").begin_array();
  for (const PointRuns& pr : runs_by_point(result)) {
    const SweepPoint& p = points.at(pr.point);
    j.begin_object();
    j.key("point").value(static_cast<unsigned long long>(p.index));
    j.key("values").begin_object();
    for (std::size_t a = 0; a < result.header.axes.size(); ++a) {
      j.key(result.header.axes[a].key).value(p.values[a]);
    }
    j.end_object();
    j.key("scheme").value(mpc::to_string(p.scheme));
    j.key("runs").begin_array();
    for (const SweepRun* r : pr.runs) write_run(j, *r);
    j.end_array();
    const std::vector<MetricSummary> summary = summarize(pr.runs);
    for (const char* part : {"mean", "std"}) {
      j.key(part).begin_object();
      for (std::size_t f = 0; f < kMetricFields.size(); ++f) {
        j.key(kMetricFields[f].name);
        write_optional(j, part[0] == 'm' ? summary[f].mean : summary[f].std);
      }
      j.end_object();
    }
    j.key("n").begin_object();
    for (std::size_t f = 0; f < kMetricFields.size(); ++f) {
      j.key(kMetricFields[f].name).value(static_cast<unsigned long long>(summary[f].n));
    }
    j.end_object();
    j.end_object();
  }
  j.end_array();
  j.end_object();
  return j.str();
}

SweepResult parse_sweep_json(std::string_view text, const std::string& source) {
  SweepResult out;
  try {
    const json doc = json::parse(text);
    out.header = read_header(doc.at("sweep"), source);
    if (doc.contains("shard")) {
      const json& s = doc.at("shard");
      out.shard = Shard{s.at("index").get<int>(), s.at("count").get<int>()};
      if (out.shard->count < 2 || out.shard->index < 0 || out.shard->index >= out.shard->count) {
        refuse(source, "shard " + std::to_string(out.shard->index) + "/" +
                           std::to_string(out.shard->count) + " is out of range");
      }
    }
    const std::vector<SweepPoint> grid = expand_grid(out.header.axes, out.header.schemes);
    const auto seeds = static_cast<std::size_t>(out.header.seeds);
    if (doc.at("sweep").at("points").get<std::size_t>() != grid.size() ||
        doc.at("sweep").at("runs").get<std::size_t>() != grid.size() * seeds) {
      refuse(source, "its point and run counts are not those of its grid");
    }
    for (const json& p : doc.at("points")) {
      const auto index = p.at("point").get<std::size_t>();
      if (index >= grid.size())
        refuse(source, "point " + std::to_string(index) + " is not in the grid");
      const SweepPoint& expected = grid[index];
      const json& values = p.at("values");
      bool same = values.size() == out.header.axes.size() &&
                  p.at("scheme").get<std::string>() == mpc::to_string(expected.scheme);
      for (std::size_t a = 0; same && a < out.header.axes.size(); ++a) {
        same = values.at(out.header.axes[a].key).get<std::string>() == expected.values[a];
      }
      if (!same)
        refuse(source, "point " + std::to_string(index) + " has other values than its grid's");
      for (const json& r : p.at("runs")) {
        SweepRun run;
        run.point = index;
        run.seed_index = r.at("seed_index").get<int>();
        if (run.seed_index < 0 || run.seed_index >= out.header.seeds) {
          refuse(source, "point " + std::to_string(index) + ": seed_index " +
                             std::to_string(run.seed_index) + " is out of range");
        }
        run.seed = r.at("seed").get<std::uint64_t>();
        const auto status = parse_run_status(r.at("status").get<std::string>());
        if (!status) refuse(source, "unknown run status " + r.at("status").dump());
        run.status = *status;
        if (!r.at("fault").is_null()) run.fault = r.at("fault").get<std::string>();
        run.metrics = read_metrics(r.at("metrics"));
        if (run.metrics.has_value() != (run.status == RunStatus::kOk)) {
          refuse(source, "point " + std::to_string(index) + ": a run has metrics only if ok");
        }
        out.runs.push_back(std::move(run));
      }
    }
  } catch (const json::exception& e) {
    refuse(source, std::string("not a flexctl sweep result: ") + e.what());
  }
  // Exactly the runs of its shard, each once: a truncated, edited or mislabelled file is refused
  // here rather than merged into a result with a hole.
  const auto seeds = out.header.seeds;
  std::sort(out.runs.begin(), out.runs.end(), [seeds](const SweepRun& a, const SweepRun& b) {
    return a.index(seeds) < b.index(seeds);
  });
  const Shard shard = shard_of(out);
  const std::size_t total =
      expand_grid(out.header.axes, out.header.schemes).size() * static_cast<std::size_t>(seeds);
  std::size_t expected = static_cast<std::size_t>(shard.index);
  for (const SweepRun& r : out.runs) {
    if (r.index(seeds) != expected) {
      refuse(source, "the runs are not those of shard " + std::to_string(shard.index) + "/" +
                         std::to_string(shard.count) + " (run " + std::to_string(expected) +
                         (r.index(seeds) > expected ? " is missing)" : " is there twice)"));
    }
    expected += static_cast<std::size_t>(shard.count);
  }
  if (expected < total) {
    refuse(source, "run " + std::to_string(expected) + " of shard " + std::to_string(shard.index) +
                       "/" + std::to_string(shard.count) + " and those after it are missing");
  }
  return out;
}

SweepResult merge_sweep_results(std::vector<SweepResult> parts,
                                const std::vector<std::string>& sources) {
  if (parts.empty()) throw std::invalid_argument("sweep merge: no file to merge");
  if (sources.size() != parts.size()) {
    throw std::invalid_argument("sweep merge: one source name per part");
  }
  const SweepHeader& header = parts.front().header;
  const int count = shard_of(parts.front()).count;
  std::map<int, std::size_t> by_index;  // shard index -> part
  for (std::size_t i = 0; i < parts.size(); ++i) {
    if (!(parts[i].header == header)) {
      throw std::invalid_argument(sources[i] + ": not a shard of the sweep of " + sources[0] +
                                  " (" + first_difference(header, parts[i].header) + ")");
    }
    const Shard s = shard_of(parts[i]);
    if (s.count != count) {
      throw std::invalid_argument(sources[i] + ": shard " + std::to_string(s.index) + "/" +
                                  std::to_string(s.count) + " of another split than " + sources[0] +
                                  "'s " + std::to_string(count));
    }
    if (const auto [it, fresh] = by_index.emplace(s.index, i); !fresh) {
      throw std::invalid_argument(sources[i] + " and " + sources[it->second] + " both hold shard " +
                                  std::to_string(s.index) + "/" + std::to_string(count));
    }
  }
  if (by_index.size() != static_cast<std::size_t>(count)) {
    std::string missing;
    for (int i = 0; i < count; ++i) {
      if (!by_index.contains(i)) missing += (missing.empty() ? "" : ", ") + std::to_string(i);
    }
    throw std::invalid_argument("sweep merge: shards " + missing + " of " + std::to_string(count) +
                                " are missing");
  }
  SweepResult merged;
  merged.header = header;
  for (SweepResult& p : parts) {
    std::move(p.runs.begin(), p.runs.end(), std::back_inserter(merged.runs));
  }
  const int seeds = header.seeds;
  std::sort(merged.runs.begin(), merged.runs.end(), [seeds](const SweepRun& a, const SweepRun& b) {
    return a.index(seeds) < b.index(seeds);
  });
  return merged;
}

void write_sweep_csv(std::ostream& out, const SweepResult& result) {
  const SweepHeader& h = result.header;
  const std::vector<SweepPoint> points = expand_grid(h.axes, h.schemes);
  out << "# flexctl sweep, one row per run: " << h.flexctl << ", preset " << h.preset
      << (h.config_file.empty() ? "" : ", config " + h.config_file) << ", " << h.duration_s
      << " s per run, " << h.seeds << " seed(s) per point";
  if (result.shard) out << ", shard " << result.shard->index << "/" << result.shard->count;
  out << "\n# units:";
  for (const MetricField& f : kMetricFields) out << " " << f.name << " [" << f.unit << "]";
  out << "\npoint,scheme";
  for (const SweepAxis& a : h.axes) out << "," << csv_field(a.key);
  out << ",seed_index,seed,status";
  for (const MetricField& f : kMetricFields) out << "," << f.name;
  out << ",fault\n";
  for (const SweepRun& r : result.runs) {
    const SweepPoint& p = points.at(r.point);
    out << p.index << "," << mpc::to_string(p.scheme);
    for (const std::string& v : p.values) out << "," << csv_field(v);
    out << "," << r.seed_index << "," << r.seed << "," << to_string(r.status);
    for (const MetricField& f : kMetricFields) {
      // Empty where the JSON has null (a non-finite value too), so a merge writes the same row.
      std::string cell;
      if (r.metrics) {
        if (const std::optional<double> v = f.get(*r.metrics); v && std::isfinite(*v)) {
          cell = round_trip_text(*v);
        }
      }
      out << "," << cell;
    }
    out << "," << csv_field(r.fault) << "\n";
  }
}

}  // namespace flexctl::app
