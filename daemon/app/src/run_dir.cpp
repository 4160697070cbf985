#include "flexctl/app/run_dir.hpp"

#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <system_error>

#include "flexctl/app/json.hpp"
#include "flexctl/app/json_reader.hpp"
#include "flexctl/runtime/telemetry.hpp"
#include "flexctl/version.hpp"

namespace flexctl::app {

namespace {

namespace fs = std::filesystem;

bool writable_dir(const fs::path& dir) { return ::access(dir.c_str(), W_OK | X_OK) == 0; }

fs::path parent_of(const fs::path& p) {
  return p.has_parent_path() ? p.parent_path() : fs::path(".");
}

std::uint64_t dir_bytes(const fs::path& dir) {
  std::uint64_t n = 0;
  std::error_code ec;
  for (auto it = fs::recursive_directory_iterator(dir, ec); !ec && it != fs::end(it);
       it.increment(ec)) {
    if (it->is_regular_file(ec)) n += it->file_size(ec);
  }
  return n;
}

}  // namespace

fs::path new_run_dir(const fs::path& base, std::string_view what) {
  std::error_code ec;
  if (fs::exists(base, ec) && !fs::is_directory(base, ec)) {
    throw std::invalid_argument("run directory base " + base.string() + " is a file");
  }
  fs::create_directories(base, ec);
  if (ec) {
    throw std::invalid_argument("cannot create " + base.string() + " for the run: " + ec.message());
  }
  const std::string stem = runtime::utc_file_stamp() + "-" + std::string(what);
  for (int n = 1;; ++n) {
    const fs::path dir = base / (n == 1 ? stem : stem + "-" + std::to_string(n));
    if (fs::create_directory(dir, ec)) return dir;
    if (ec) {
      throw std::invalid_argument("cannot create the run directory " + dir.string() + ": " +
                                  ec.message());
    }
  }
}

void check_writable_dir(const fs::path& dir, std::string_view what) {
  std::error_code ec;
  const std::string opt(what);
  if (fs::exists(dir, ec)) {
    if (!fs::is_directory(dir, ec)) {
      throw std::invalid_argument(opt + " " + dir.string() + " is a file, not a directory");
    }
    if (!writable_dir(dir)) {
      throw std::invalid_argument(opt + " " + dir.string() + " is not writable");
    }
    return;
  }
  const fs::path parent = parent_of(dir);
  if (!fs::is_directory(parent, ec)) {
    throw std::invalid_argument(opt + " " + dir.string() + ": its parent " + parent.string() +
                                " does not exist");
  }
  if (!writable_dir(parent)) {
    throw std::invalid_argument(opt + " " + dir.string() + ": its parent " + parent.string() +
                                " is not writable");
  }
}

void check_writable_file(const fs::path& file, std::string_view what) {
  std::error_code ec;
  const std::string opt(what);
  if (fs::is_directory(file, ec)) {
    throw std::invalid_argument(opt + " " + file.string() + " is a directory, not a file");
  }
  const fs::path parent = parent_of(file);
  if (!fs::is_directory(parent, ec)) {
    throw std::invalid_argument(opt + " " + file.string() + ": directory " + parent.string() +
                                " does not exist");
  }
  if (!writable_dir(parent)) {
    throw std::invalid_argument(opt + " " + file.string() + ": directory " + parent.string() +
                                " is not writable");
  }
  if (fs::exists(file, ec) && ::access(file.c_str(), W_OK) != 0) {
    throw std::invalid_argument(opt + " " + file.string() + " is not writable");
  }
}

void make_output_dir(const fs::path& dir, std::string_view what) {
  const std::string opt(what);
  std::error_code ec;
  if (fs::exists(dir, ec) && !fs::is_directory(dir, ec)) {
    throw std::invalid_argument(opt + " " + dir.string() + " is a file, not a directory");
  }
  fs::create_directories(dir, ec);
  if (ec) throw std::invalid_argument(opt + " " + dir.string() + ": " + ec.message());
  if (!writable_dir(dir)) {
    throw std::invalid_argument(opt + " " + dir.string() + " is not writable");
  }
}

void prepare_out_dir(const fs::path& dir, bool overwrite) {
  check_writable_dir(dir, "--out");
  make_output_dir(dir, "--out");
  std::error_code ec;
  if (fs::is_empty(dir, ec)) return;
  if (!overwrite) {
    throw std::invalid_argument("--out " + dir.string() +
                                " is not empty; choose a new directory, or add --overwrite to "
                                "replace the run files in it");
  }
  for (const char* name : kRunFiles) {
    const fs::path f = dir / name;
    if (fs::remove(f, ec)) spdlog::info("--overwrite: removed {}", f.string());
  }
}

void write_run_file(const fs::path& dir, std::string_view name, std::string_view text) {
  const fs::path file = dir / std::string(name);
  const fs::path tmp = dir / ("." + std::string(name) + ".tmp");
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) {
    throw std::runtime_error("cannot write " + file.string() + ": " + std::strerror(errno));
  }
  std::size_t done = 0;
  int err = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      err = errno;
      break;
    }
    done += static_cast<std::size_t>(n);
  }
  if (err == 0 && ::fsync(fd) != 0) err = errno;
  if (::close(fd) != 0 && err == 0) err = errno;
  if (err == 0 && ::rename(tmp.c_str(), file.c_str()) != 0) err = errno;
  if (err != 0) {
    ::unlink(tmp.c_str());
    throw std::runtime_error("writing " + file.string() + " failed: " + std::strerror(err));
  }
}

std::string manifest_json(const RunManifest& m) {
  JsonWriter j;
  j.begin_object();
  j.key("command").value(m.command);
  j.key("job").value(m.job);
  j.key("backend").value(m.backend);
  j.key("rig_name").value(m.rig_name);
  j.key("model").value(m.model);
  j.key("model_checksum").value(m.model_checksum);
  j.key("setpoint_deg").value(m.setpoint_deg);
  j.key("version").value(kVersion);
  j.key("git_revision").value(kGitRevision);
  j.key("start_time").value(m.start_time);
  j.key("end_time");
  if (m.end_time.empty()) {
    j.null();
  } else {
    j.value(m.end_time);
  }
  j.key("exit");
  if (m.exit.empty()) {
    j.null();
  } else {
    j.value(m.exit);
  }
  j.key("fault");
  if (m.fault.empty()) {
    j.null();
  } else {
    j.value(m.fault);
  }
  j.key("setpoint_changes").begin_array();
  for (const auto& [t, deg] : m.setpoint_changes) {
    j.begin_object().key("t_s").value(t).key("setpoint_deg").value(deg).end_object();
  }
  j.end_array();
  j.end_object();
  return j.str() + "\n";
}

std::vector<fs::path> prune_runs(const fs::path& runs_dir, std::uint64_t keep_runs,
                                 std::uint64_t keep_bytes, const fs::path& keep) {
  std::vector<fs::path> deleted;
  if (keep_runs == 0 && keep_bytes == 0) return deleted;
  std::error_code ec;
  std::vector<fs::path> dirs;
  for (const auto& e : fs::directory_iterator(runs_dir, ec)) {
    if (e.is_directory(ec)) dirs.push_back(e.path());
  }
  // Oldest first: the names start with the UTC time (to the millisecond) the run began; the
  // modification time orders the rare runs that began in the same millisecond.
  std::sort(dirs.begin(), dirs.end(), [](const fs::path& a, const fs::path& b) {
    std::error_code e1, e2;
    const auto ta = fs::last_write_time(a, e1), tb = fs::last_write_time(b, e2);
    if (!e1 && !e2 && ta != tb) return ta < tb;
    return a < b;
  });
  std::vector<std::uint64_t> bytes;
  std::uint64_t total = 0;
  for (const fs::path& d : dirs) {
    bytes.push_back(dir_bytes(d));
    total += bytes.back();
  }
  std::size_t count = dirs.size();
  for (std::size_t i = 0; i < dirs.size(); ++i) {
    const bool too_many = keep_runs != 0 && count > keep_runs;
    const bool too_big = keep_bytes != 0 && total > keep_bytes;
    if (!too_many && !too_big) break;
    if (!keep.empty() && fs::equivalent(dirs[i], keep, ec)) continue;
    fs::remove_all(dirs[i], ec);
    if (ec) {
      spdlog::error("cannot delete the old run {}: {}", dirs[i].string(), ec.message());
      continue;
    }
    spdlog::info(
        "deleted the old run {} ({} bytes) to stay within telemetry.keep_runs {} / "
        "keep_bytes {}",
        dirs[i].string(), bytes[i], keep_runs, keep_bytes);
    deleted.push_back(dirs[i]);
    --count;
    total -= bytes[i];
  }
  return deleted;
}

std::vector<fs::path> mark_interrupted_runs(const fs::path& runs_dir) {
  // What manifest_json writes for a run that has not ended; keys are unique and a string's
  // quotes are escaped, so this text occurs once, as the member itself.
  constexpr std::string_view kOpen = "\"exit\":null";
  const std::string marked = std::string("\"exit\":\"") + kInterruptedExit + "\"";
  // Generous bounds: a run.json holds every setpoint change of its run.
  constexpr JsonLimits kManifestLimits{
      .max_depth = 4, .max_items = 1u << 20, .max_bytes = 64u << 20};
  std::vector<fs::path> found;
  std::error_code ec;
  std::vector<fs::path> dirs;
  for (const auto& e : fs::directory_iterator(runs_dir, ec)) {
    if (e.is_directory(ec) && fs::exists(e.path() / kManifestFile, ec)) dirs.push_back(e.path());
  }
  std::sort(dirs.begin(), dirs.end());
  for (const fs::path& d : dirs) {
    try {
      const fs::path file = d / kManifestFile;
      std::ifstream in(file, std::ios::binary);
      if (!in) throw std::runtime_error(std::strerror(errno));
      std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
      auto parsed = parse_json(text, kManifestLimits);
      if (auto* err = std::get_if<std::string>(&parsed)) throw std::runtime_error(*err);
      const JsonValue& v = std::get<JsonValue>(parsed);
      const JsonValue* exit = v.is_object() ? v.find("exit") : nullptr;
      if (exit == nullptr || !exit->is_null()) continue;
      const std::size_t at = text.find(kOpen);
      if (at == std::string::npos) throw std::runtime_error("no \"exit\":null member");
      text.replace(at, kOpen.size(), marked);
      write_run_file(d, kManifestFile, text);
      found.push_back(d);
    } catch (const std::exception& e) {
      spdlog::error("cannot check whether the run {} ended: {}", d.string(), e.what());
    }
  }
  return found;
}

}  // namespace flexctl::app
