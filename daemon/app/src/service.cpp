#include "flexctl/app/service.hpp"

#include <fcntl.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <spdlog/spdlog.h>
#include <sys/eventfd.h>
#include <sys/file.h>
#include <sys/signalfd.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <ctime>
#include <numbers>
#include <stdexcept>
#include <vector>

#include "flexctl/app/analyze.hpp"
#include "flexctl/app/identify.hpp"
#include "flexctl/app/json.hpp"
#include "flexctl/app/run_json.hpp"
#include "flexctl/app/setup.hpp"
#include "flexctl/app/systemd.hpp"
#include "flexctl/config/model_file.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "flexctl/hal/sim_daq.hpp"
#include "flexctl/mpc/step_model.hpp"
#include "flexctl/runtime/fault_report.hpp"
#include "flexctl/runtime/supervisor.hpp"

namespace flexctl::app {

namespace {

using Clock = std::chrono::steady_clock;

std::string errno_text(int err) { return std::strerror(err); }

/// Well-formed UTF-8 (no overlongs, no surrogates, at most U+10FFFF).
bool valid_utf8(std::string_view s) noexcept {
  std::size_t i = 0;
  while (i < s.size()) {
    const auto c = static_cast<unsigned char>(s[i]);
    std::size_t n = 0;
    std::uint32_t cp = 0;
    if (c < 0x80) {
      ++i;
      continue;
    } else if ((c & 0xE0u) == 0xC0u) {
      n = 1;
      cp = c & 0x1Fu;
    } else if ((c & 0xF0u) == 0xE0u) {
      n = 2;
      cp = c & 0x0Fu;
    } else if ((c & 0xF8u) == 0xF0u) {
      n = 3;
      cp = c & 0x07u;
    } else {
      return false;
    }
    if (i + n >= s.size()) return false;  // truncated sequence
    for (std::size_t k = 1; k <= n; ++k) {
      const auto cc = static_cast<unsigned char>(s[i + k]);
      if ((cc & 0xC0u) != 0x80u) return false;
      cp = (cp << 6) | (cc & 0x3Fu);
    }
    constexpr std::uint32_t kMin[4] = {0, 0x80, 0x800, 0x10000};
    if (cp < kMin[n] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return false;
    i += n + 1;
  }
  return true;
}

std::optional<double> parse_number(std::string_view tok) noexcept {
  double v = 0.0;
  const char* end = tok.data() + tok.size();
  const auto r = std::from_chars(tok.data(), end, v);
  if (r.ec != std::errc() || r.ptr != end || !std::isfinite(v)) return std::nullopt;
  return v;
}

std::string fmt_num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

}  // namespace

ParseResult parse_request(std::string_view line) {
  if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
  if (line.size() > kMaxRequestBytes) {
    return "request longer than " + std::to_string(kMaxRequestBytes) + " bytes";
  }
  if (!valid_utf8(line)) return std::string("request is not valid UTF-8");
  for (const char ch : line) {
    const auto c = static_cast<unsigned char>(ch);
    if ((c < 0x20 && c != '\t') || c == 0x7F) return std::string("request contains control bytes");
  }
  std::vector<std::string_view> words;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
    const std::size_t start = i;
    while (i < line.size() && line[i] != ' ' && line[i] != '\t') ++i;
    if (i > start) words.push_back(line.substr(start, i - start));
  }
  if (words.empty()) return std::string("empty request");
  const std::string_view cmd = words[0];
  Request req;
  auto no_args = [&](Request::Kind kind) -> ParseResult {
    if (words.size() > 1) return std::string(cmd) + " takes no arguments";
    req.kind = kind;
    return req;
  };
  if (cmd == "stop") return no_args(Request::Kind::kStop);
  if (cmd == "identify") return no_args(Request::Kind::kIdentify);
  if (cmd == "status") {
    if (words.size() == 2 && words[1] == "text") {
      req.kind = Request::Kind::kStatus;
      req.text = true;
      return req;
    }
    return no_args(Request::Kind::kStatus);
  }
  if (cmd == "run") {
    if (words.size() < 2 || words.size() > 4) {
      return std::string("usage: run <NC|MC|PC|MP|MIMO> [setpoint_deg] [duration_s]");
    }
    const std::string_view s = words[1];
    if (s != "NC" && s != "MC" && s != "PC" && s != "MP" && s != "MIMO") {
      return "unknown scheme '" + std::string(s) + "' (NC, MC, PC, MP or MIMO)";
    }
    req.kind = Request::Kind::kRun;
    req.scheme = mpc::parse_scheme(s);
    if (words.size() >= 3) {
      req.setpoint_deg = parse_number(words[2]);
      if (!req.setpoint_deg) return "setpoint_deg '" + std::string(words[2]) + "' is not a number";
    }
    if (words.size() == 4) {
      req.duration_s = parse_number(words[3]);
      if (!req.duration_s || *req.duration_s < 0.0) {
        return "duration_s '" + std::string(words[3]) + "' is not a number >= 0";
      }
    }
    return req;
  }
  std::string shown(cmd.substr(0, 32));
  return "unknown command '" + shown + "' (run, identify, stop, status)";
}

bool WatchdogRule::should_ping(bool run_active, std::uint64_t heartbeat) noexcept {
  if (!run_active) return true;
  if (heartbeat == last_) return false;
  last_ = heartbeat;
  return true;
}

// ---------------------------------------------------------------------------------------------

struct Server::Impl {
  struct Client {
    int fd = -1;
    std::string in;
    std::string out;
    bool discarding = false;  // inside an over-long line: drop bytes until its newline
    Clock::time_point last_rx;
  };

  static constexpr std::size_t kMaxPendingOutput = 64 * 1024;
  static constexpr std::size_t kReadChunk = 4096;
  static constexpr std::chrono::milliseconds kPollPeriod{50};

  Impl(const config::Config& c, ServiceOptions o)
      : cfg(c),
        opts(std::move(o)),
        signal_fd(opts.handle_signals ? stop_signal_fd() : -1),
        plant(cfg.plant),
        models(exact_step_models(plant, period_s(cfg), model_length_samples(cfg))) {
    try {
      wake_fd = eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
      if (wake_fd < 0) throw std::runtime_error("eventfd: " + errno_text(errno));
      take_lock();
      daq = make_daq(cfg, plant, opts.mode == runtime::LoopMode::kRealTime);
      const hal::IoStatus s = daq->make_safe();
      if (s != hal::IoStatus::kOk) {
        throw std::runtime_error("writing 0 V to the DAQ failed: " +
                                 std::string(hal::to_string(s)));
      }
      listen_on_socket();
    } catch (...) {
      close_fds();  // no destructor runs for a half-built Impl
      throw;
    }
  }

  void close_fds() noexcept {
    for (const Client& cl : clients) ::close(cl.fd);
    clients.clear();
    if (listen_fd >= 0) {
      ::close(listen_fd);
      ::unlink(opts.socket_path.c_str());
      listen_fd = -1;
    }
    for (int* fd : {&wake_fd, &signal_fd, &lock_fd}) {
      if (*fd >= 0) ::close(*fd);
      *fd = -1;
    }
  }

  ~Impl() {
    finish_run(true);
    if (daq) (void)daq->make_safe();
    close_fds();
  }

  void take_lock() {
    std::filesystem::path p = opts.lock_path;
    if (p.empty()) p = opts.socket_path.parent_path() / "flexctl.lock";
    lock_fd = ::open(p.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0640);
    if (lock_fd < 0) {
      throw std::runtime_error("cannot open lock file " + p.string() + ": " + errno_text(errno));
    }
    if (::flock(lock_fd, LOCK_EX | LOCK_NB) != 0) {
      const int err = errno;
      if (err == EWOULDBLOCK) {
        throw std::runtime_error("another flexctl serve holds " + p.string() +
                                 " (it owns the DAQ)");
      }
      throw std::runtime_error("flock " + p.string() + ": " + errno_text(err));
    }
  }

  void listen_on_socket() {
    const std::string path = opts.socket_path.string();
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    if (path.empty() || path.size() >= sizeof(addr.sun_path)) {
      throw std::runtime_error("socket path '" + path + "' is empty or longer than " +
                               std::to_string(sizeof(addr.sun_path) - 1) + " bytes");
    }
    std::memcpy(addr.sun_path, path.c_str(), path.size() + 1);
    struct stat st {};
    if (::lstat(path.c_str(), &st) == 0) {
      // We hold the lock, so a socket left here belongs to a dead server.
      if (!S_ISSOCK(st.st_mode)) throw std::runtime_error(path + " exists and is not a socket");
      ::unlink(path.c_str());
    }
    listen_fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
    if (listen_fd < 0) throw std::runtime_error("socket: " + errno_text(errno));
    // bind creates the node with 0777 & ~umask; 0117 gives 0660 with no window of wider access.
    const mode_t old_mask = ::umask(0117);
    const int rc = ::bind(listen_fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr);
    const int bind_err = errno;
    ::umask(old_mask);
    if (rc != 0) throw std::runtime_error("bind " + path + ": " + errno_text(bind_err));
    struct stat dir {};
    const std::filesystem::path parent =
        opts.socket_path.has_parent_path() ? opts.socket_path.parent_path() : ".";
    if (::stat(parent.c_str(), &dir) == 0 && ::lstat(path.c_str(), &st) == 0 &&
        st.st_gid != dir.st_gid && ::chown(path.c_str(), static_cast<uid_t>(-1), dir.st_gid) != 0) {
      spdlog::warn("cannot give {} the group of its directory (gid {}): {}", path, dir.st_gid,
                   errno_text(errno));
    }
    if (::listen(listen_fd, 8) != 0) throw std::runtime_error("listen: " + errno_text(errno));
  }

  /// Blocks SIGINT/SIGTERM (inherited by the loop thread) and returns a signalfd for them,
  /// before the slow setup (step models), so a stop during startup still exits cleanly.
  static int stop_signal_fd() {
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGINT);
    sigaddset(&set, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &set, nullptr);
    const int fd = signalfd(-1, &set, SFD_NONBLOCK | SFD_CLOEXEC);
    if (fd < 0) throw std::runtime_error("signalfd: " + errno_text(errno));
    return fd;
  }

  static void notify(const std::string& text) { (void)systemd::notify(text); }

  // --- runs -----------------------------------------------------------------------------------

  /// The loop of the active run (a scheme or an identification), nullptr when idle.
  [[nodiscard]] runtime::RtLoop* active() const noexcept {
    if (loop) return loop.get();
    if (ident) return &ident->loop();
    return nullptr;
  }
  [[nodiscard]] bool run_active() const noexcept { return active() != nullptr; }
  /// What the active (or last) run is called in answers: the scheme, or "identify".
  [[nodiscard]] std::string run_name(bool identify, mpc::SchemeKind k) const {
    return identify ? std::string("identify") : std::string(mpc::to_string(k));
  }

  /// A new directory for the run's files under the output directory (empty path without one).
  std::filesystem::path run_dir(const std::string& what) {
    ++run_counter;
    if (opts.out_dir.empty()) return {};
    char stamp[32];
    const std::time_t now = std::time(nullptr);
    std::tm tm{};
    gmtime_r(&now, &tm);
    std::strftime(stamp, sizeof stamp, "%Y%m%dT%H%M%SZ", &tm);
    const std::filesystem::path dir =
        opts.out_dir / (std::string(stamp) + "-" + std::to_string(run_counter) + "-" + what);
    std::filesystem::create_directories(dir);
    return dir;
  }

  std::string start_identify() {
    if (run_active()) {
      return "error a run is active (" + run_name(run_identify, run_scheme) + "); stop it first";
    }
    if (opts.out_dir.empty()) {
      return "error identify needs an output directory for the model file (serve --out, or "
             "$STATE_DIRECTORY)";
    }
    std::filesystem::path dir;
    try {
      dir = run_dir("identify");
      runtime::RunOptions ro;
      ro.mode = opts.mode;
      ro.sensors = runtime::sensor_context(cfg);
      ro.sim = dynamic_cast<const hal::SimDaq*>(daq.get());
      ro.telemetry.title = "flexctl serve identify (" + cfg.daq.backend + ")";
      ro.telemetry.theta_is_truth = ro.sim != nullptr;
      ro.telemetry.config_summary = "preset " + cfg.preset + ", rig " + cfg.rig_name;
      ro.handle_signals = false;  // the service's signalfd sees SIGINT/SIGTERM
      ro.lock_memory = opts.lock_memory;
      ro.hold_dma_latency = opts.hold_dma_latency;
      ident = std::make_unique<IdentificationRun>(cfg, *daq, ro, dir);
      ident->start();
    } catch (const std::exception& e) {
      ident.reset();
      (void)daq->make_safe();
      spdlog::error("identify refused: {}", e.what());
      return "error identify refused: " + std::string(e.what());
    }
    run_identify = true;
    run_setpoint_deg = 0.0;
    run_duration_s = ident->plan().duration_s();
    run_model = (dir / "model.yaml").string();
    watchdog.run_started();
    const std::string what = std::to_string(ident->plan().length()) + " samples (" +
                             fmt_num(run_duration_s) + " s), model " + run_model;
    spdlog::info("identify: {}", what);
    notify("STATUS=identifying " + what);
    return "ok identifying " + what;
  }

  /// After a complete identification: estimation and the model file, on this (service) thread
  /// with the outputs at 0 V; well under a second for the rig. Returns what went wrong, if
  /// anything.
  std::string estimate_and_write() {
    try {
      const identification::Identification id = estimate_run(*ident);
      config::write_model_file(run_model, id.models,
                               model_metadata(cfg, cfg.daq.backend, id.report));
      spdlog::info("identify: model written to {}\n{}", run_model, format_identification(id, cfg));
      return {};
    } catch (const std::exception& e) {
      spdlog::error("identify: no model written: {}", e.what());
      return std::string("estimation: ") + e.what();
    }
  }

  std::string start_run(const Request& req) {
    if (run_active()) {
      return "error a run is active (" + run_name(run_identify, run_scheme) + "); stop it first";
    }
    config::Config c = cfg;
    if (req.setpoint_deg) c.motion.setpoint_deg = *req.setpoint_deg;
    const double sp = c.motion.setpoint_deg;
    if (!(std::abs(sp) < c.supervisor.theta_limit_deg)) {
      return "error |setpoint_deg| " + fmt_num(std::abs(sp)) +
             " must be < supervisor.theta_limit_deg " + fmt_num(c.supervisor.theta_limit_deg);
    }
    const auto& k = c.controller.constraints;
    if (k.enabled && (sp < k.theta_min_deg || sp > k.theta_max_deg)) {
      return "error setpoint_deg " + fmt_num(sp) + " outside controller.constraints " +
             fmt_num(k.theta_min_deg) + ".." + fmt_num(k.theta_max_deg);
    }
    const double duration = req.duration_s.value_or(0.0);
    try {
      // The service arms nothing the analysis predicts unstable (there is no --force here).
      check_stability(c, plant, req.scheme, models, false);
      scheme = build_scheme(c, req.scheme, models);
      const std::filesystem::path dir = run_dir(std::string(mpc::to_string(req.scheme)));
      runtime::RunOptions ro;
      ro.mode = opts.mode;
      ro.duration_s = duration;
      ro.sensors = runtime::sensor_context(c);
      ro.sim = dynamic_cast<const hal::SimDaq*>(daq.get());
      ro.telemetry.title = "flexctl serve run " + std::string(mpc::to_string(req.scheme)) + " (" +
                           c.daq.backend + ")";
      ro.telemetry.theta_is_truth = ro.sim != nullptr;
      ro.telemetry.config_summary =
          "preset " + c.preset + ", rig " + c.rig_name + ", setpoint " + fmt_num(sp) + " deg";
      ro.handle_signals = false;  // the service's signalfd sees SIGINT/SIGTERM
      ro.lock_memory = opts.lock_memory;
      ro.hold_dma_latency = opts.hold_dma_latency;
      loop = std::make_unique<runtime::RtLoop>(*daq, *scheme, c.loop, c.supervisor, c.telemetry,
                                               dir, ro);
      loop->arm();
      loop->start();
    } catch (const std::exception& e) {
      loop.reset();
      scheme.reset();
      (void)daq->make_safe();
      spdlog::error("run {} refused: {}", mpc::to_string(req.scheme), e.what());
      return "error run refused: " + std::string(e.what());
    }
    run_identify = false;
    run_scheme = req.scheme;
    run_setpoint_deg = sp;
    run_duration_s = duration;
    watchdog.run_started();
    const std::string what = std::string(mpc::to_string(req.scheme)) + " setpoint " + fmt_num(sp) +
                             " deg duration " +
                             (duration > 0 ? fmt_num(duration) + " s" : std::string("until stop"));
    spdlog::info("run {}", what);
    notify("STATUS=running " + what);
    return "ok running " + what;
  }

  /// Reaps a finished loop (or stops it first when `force`): statistics, fault text, 0 V.
  void finish_run(bool force) {
    runtime::RtLoop* l = active();
    if (l == nullptr) return;
    if (!force && l->running()) return;
    if (force) l->request_stop();
    const runtime::LoopExit exit = l->wait();
    last_stats = l->stats();
    last_identify = run_identify;
    last_scheme = run_scheme;
    last_setpoint_deg = run_setpoint_deg;
    last_telemetry = l->telemetry_path().string();
    last_fault.clear();
    last_model.clear();
    if (l->last_fault()) {
      last_fault = describe(l->last_fault()->info);
      if (!l->last_fault()->detail.empty()) last_fault += " (" + l->last_fault()->detail + ")";
    }
    faulted = exit == runtime::LoopExit::kFault || exit == runtime::LoopExit::kInternalError;
    if (ident && ident->complete()) {
      last_fault = estimate_and_write();
      if (last_fault.empty()) last_model = run_model;
    }
    loop.reset();
    ident.reset();
    scheme.reset();
    const hal::IoStatus s = daq->make_safe();
    const bool zeroed = s == hal::IoStatus::kOk;
    if (!zeroed) {
      spdlog::critical(
          "writing 0 V failed: {}; the amplifiers may still be driven: run "
          "flexctl safe-outputs",
          hal::to_string(s));
    }
    const std::string name = run_name(last_identify, last_scheme);
    if (faulted) {
      // Only claim 0 V when the DAQ took it (a write_error fault is the case where it may not).
      spdlog::error("run {} ended by {}: outputs {}{}", name, to_string(exit),
                    zeroed ? "at 0 V" : "NOT confirmed at 0 V",
                    last_fault.empty() ? "" : "; " + last_fault);
    } else {
      spdlog::info("run {} ended: {}, {} cycles, {} overruns", name, to_string(exit),
                   last_stats->cycles, last_stats->overruns);
    }
    notify(std::string("STATUS=") + (faulted ? "fault" : "idle") + ", last run " + name + " " +
           std::string(to_string(exit)));
  }

  [[nodiscard]] std::string_view state_name() const noexcept {
    if (run_active()) return "running";
    return faulted ? "fault" : "idle";
  }

  [[nodiscard]] double theta_deg(double v_theta) const noexcept {
    return v_theta / cfg.plant.potentiometer.gain_v_per_rad * 180.0 / std::numbers::pi;
  }

  std::string status_json() const {
    JsonWriter j;
    j.begin_object();
    j.key("state").value(state_name());
    j.key("backend").value(cfg.daq.backend);
    if (const runtime::RtLoop* l = active()) {
      const runtime::LiveStatus s = l->live_status();
      j.key("scheme").value(run_name(run_identify, run_scheme));
      j.key("setpoint_deg").value(run_setpoint_deg);
      j.key("duration_s").value(run_duration_s);
      j.key("live").begin_object();
      j.key("running").value(s.running);
      j.key("cycles").value(static_cast<unsigned long long>(s.cycles));
      j.key("sample").value(static_cast<unsigned long long>(s.sample));
      j.key("t_s").value(s.t_s);
      j.key("theta_deg").value(theta_deg(s.y[0]));
      j.key("y_v").begin_array().value(s.y[0]).value(s.y[1]).end_array();
      j.key("u_applied_v").begin_array().value(s.u_applied[0]).value(s.u_applied[1]).end_array();
      j.key("supervisor").value(to_string(s.state));
      j.key("fault").value(to_string(s.fault));
      j.key("controlled").value(s.controlled);
      j.key("dmc_status").value(mpc::to_string(s.dmc_status));
      j.key("overruns").value(static_cast<unsigned long long>(s.overruns));
      j.key("telemetry_dropped").value(static_cast<unsigned long long>(s.telemetry_dropped));
      j.key("wake_late_max_us").value(s.wake_late_max_us);
      j.key("compute_max_us").value(s.compute_max_us);
      j.end_object();
    }
    if (last_stats) {
      j.key("last_run").begin_object();
      j.key("scheme").value(run_name(last_identify, last_scheme));
      j.key("setpoint_deg").value(last_setpoint_deg);
      write_loop_json(j, *last_stats);
      if (!last_telemetry.empty()) j.key("telemetry").value(last_telemetry);
      if (!last_model.empty()) j.key("model").value(last_model);
      j.end_object();
    }
    j.key("last_fault");
    if (last_fault.empty()) {
      j.null();
    } else {
      j.value(last_fault);
    }
    j.end_object();
    return j.str();
  }

  std::string status_text() const {
    std::string t = "ok " + std::string(state_name()) + " (" + cfg.daq.backend + ")";
    if (const runtime::RtLoop* l = active()) {
      const runtime::LiveStatus s = l->live_status();
      char buf[200];
      if (run_identify) {
        std::snprintf(
            buf, sizeof buf, ": identify, t %.2f of %.0f s, theta %.2f deg, overruns %llu", s.t_s,
            run_duration_s, theta_deg(s.y[0]), static_cast<unsigned long long>(s.overruns));
      } else {
        std::snprintf(buf, sizeof buf, ": %s to %g deg, t %.2f s, theta %.2f deg, overruns %llu",
                      std::string(mpc::to_string(run_scheme)).c_str(), run_setpoint_deg, s.t_s,
                      theta_deg(s.y[0]), static_cast<unsigned long long>(s.overruns));
      }
      t += buf;
    }
    if (last_stats) {
      char buf[200];
      std::snprintf(
          buf, sizeof buf, "; last run %s: %llu cycles, %llu overruns, wake p99 %.1f us, exit %s",
          run_name(last_identify, last_scheme).c_str(),
          static_cast<unsigned long long>(last_stats->cycles),
          static_cast<unsigned long long>(last_stats->overruns), last_stats->wake_latency_us.p99,
          std::string(to_string(last_stats->exit)).c_str());
      t += buf;
    }
    if (!last_model.empty()) t += "; model " + last_model;
    if (!last_fault.empty()) t += "; fault " + last_fault;
    return t;
  }

  std::string handle_line(std::string_view line) {
    const ParseResult r = parse_request(line);
    if (const auto* err = std::get_if<std::string>(&r)) return "error " + *err;
    const Request& req = std::get<Request>(r);
    switch (req.kind) {
      case Request::Kind::kRun:
        return start_run(req);
      case Request::Kind::kIdentify:
        return start_identify();
      case Request::Kind::kStop:
        if (!run_active()) return "ok idle";
        active()->request_stop();
        return "ok stopping";
      case Request::Kind::kStatus:
        return req.text ? status_text() : status_json();
    }
    return "error internal";
  }

  // --- connections ----------------------------------------------------------------------------

  void accept_clients() {
    for (;;) {
      const int fd = ::accept4(listen_fd, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
      if (fd < 0) return;  // EAGAIN, or a client that vanished before we took it
      if (clients.size() >= opts.max_clients) {
        const std::string msg =
            "error too many clients (max " + std::to_string(opts.max_clients) + ")\n";
        (void)::send(fd, msg.data(), msg.size(), MSG_DONTWAIT | MSG_NOSIGNAL);
        ::close(fd);
        continue;
      }
      clients.push_back(Client{fd, {}, {}, false, Clock::now()});
    }
  }

  void reply(Client& cl, const std::string& line) {
    cl.out += line;
    cl.out += '\n';
  }

  /// Reads what the client sent and answers every complete line. False: drop the client.
  bool read_client(Client& cl) {
    char buf[kReadChunk];
    const ssize_t n = ::recv(cl.fd, buf, sizeof buf, MSG_DONTWAIT);
    if (n == 0) return false;
    if (n < 0) return errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR;
    cl.last_rx = Clock::now();
    cl.in.append(buf, static_cast<std::size_t>(n));
    for (;;) {
      const std::size_t nl = cl.in.find('\n');
      if (cl.discarding) {
        if (nl == std::string::npos) {
          cl.in.clear();
          break;
        }
        cl.in.erase(0, nl + 1);
        cl.discarding = false;
        continue;
      }
      if (nl == std::string::npos) {
        if (cl.in.size() > kMaxRequestBytes + 1) {  // +1: a trailing '\r' may follow
          reply(cl, "error request longer than " + std::to_string(kMaxRequestBytes) + " bytes");
          cl.in.clear();
          cl.discarding = true;
        }
        break;
      }
      const std::string line = cl.in.substr(0, nl);
      cl.in.erase(0, nl + 1);
      reply(cl, handle_line(line));
    }
    return cl.out.size() <= kMaxPendingOutput;  // a client that never reads is dropped
  }

  /// Sends what is pending without blocking. False: drop the client.
  static bool flush_client(Client& cl) {
    while (!cl.out.empty()) {
      const ssize_t n = ::send(cl.fd, cl.out.data(), cl.out.size(), MSG_DONTWAIT | MSG_NOSIGNAL);
      if (n < 0) return errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR;
      cl.out.erase(0, static_cast<std::size_t>(n));
    }
    return true;
  }

  [[nodiscard]] bool timed_out(const Client& cl, Clock::time_point now) const {
    const auto quiet = now - cl.last_rx;
    if (!cl.in.empty() || cl.discarding) return quiet > opts.partial_line_timeout;
    return quiet > opts.idle_timeout;
  }

  int serve() {
    std::chrono::microseconds wd_interval{0};
    const std::uint64_t wd_usec = systemd::watchdog_usec();
    if (wd_usec > 0) wd_interval = std::chrono::microseconds(wd_usec / 2);
    Clock::time_point next_ping = Clock::now();
    spdlog::info("serving on {} ({} backend, outputs at 0 V){}", opts.socket_path.string(),
                 cfg.daq.backend,
                 wd_interval.count() > 0
                     ? ", watchdog ping every " + std::to_string(wd_interval.count() / 1000) + " ms"
                     : "");
    notify("READY=1\nSTATUS=idle, listening on " + opts.socket_path.string());

    bool quit = false;
    std::vector<pollfd> fds;
    while (!quit) {
      const Clock::time_point now = Clock::now();
      auto timeout = std::chrono::duration_cast<std::chrono::milliseconds>(kPollPeriod);
      if (wd_interval.count() > 0) {
        const auto until_ping = std::chrono::ceil<std::chrono::milliseconds>(next_ping - now);
        timeout = std::clamp(until_ping, std::chrono::milliseconds(0), timeout);
      }
      fds.clear();
      fds.push_back({wake_fd, POLLIN, 0});
      fds.push_back({signal_fd, POLLIN, 0});  // -1 when signals are not ours: poll ignores it
      fds.push_back({listen_fd, POLLIN, 0});
      for (const Client& cl : clients) {
        fds.push_back({cl.fd, static_cast<short>(POLLIN | (cl.out.empty() ? 0 : POLLOUT)), 0});
      }
      const int rc = ::poll(fds.data(), fds.size(), static_cast<int>(timeout.count()));
      if (rc < 0 && errno != EINTR) throw std::runtime_error("poll: " + errno_text(errno));
      if (rc > 0) {
        if ((fds[0].revents & POLLIN) != 0) quit = true;
        if ((fds[1].revents & POLLIN) != 0) {
          signalfd_siginfo si{};
          if (::read(signal_fd, &si, sizeof si) == static_cast<ssize_t>(sizeof si)) {
            spdlog::info("signal {}: stopping", si.ssi_signo);
          }
          quit = true;
        }
        // Clients first (their fds are in `fds` by index), then new connections.
        std::vector<bool> drop(clients.size(), false);
        for (std::size_t i = 0; i < clients.size(); ++i) {
          const short ev = fds[3 + i].revents;
          if ((ev & (POLLIN | POLLHUP | POLLERR)) != 0 && !read_client(clients[i])) drop[i] = true;
        }
        for (std::size_t i = clients.size(); i-- > 0;) {
          if (drop[i]) {
            ::close(clients[i].fd);
            clients.erase(clients.begin() + static_cast<std::ptrdiff_t>(i));
          }
        }
        if ((fds[2].revents & POLLIN) != 0) accept_clients();
      }
      finish_run(false);
      const Clock::time_point after = Clock::now();
      for (std::size_t i = clients.size(); i-- > 0;) {
        if (!flush_client(clients[i]) || timed_out(clients[i], after)) {
          ::close(clients[i].fd);
          clients.erase(clients.begin() + static_cast<std::ptrdiff_t>(i));
        }
      }
      if (wd_interval.count() > 0 && after >= next_ping) {
        next_ping = after + wd_interval;
        const runtime::RtLoop* l = active();
        const bool running = l != nullptr && l->running();
        if (watchdog.should_ping(running, running ? l->heartbeat() : 0)) notify("WATCHDOG=1");
      }
    }
    notify("STOPPING=1\nSTATUS=stopping");
    finish_run(true);
    return 0;
  }

  config::Config cfg;
  ServiceOptions opts;
  int signal_fd = -1;
  hal::BeamModel plant;
  mpc::PlantStepModels models;
  std::unique_ptr<hal::Daq> daq;
  int lock_fd = -1;
  int listen_fd = -1;
  int wake_fd = -1;
  std::vector<Client> clients;
  WatchdogRule watchdog;

  // The scheme outlives the loop that references it (members die in reverse order).
  std::unique_ptr<mpc::Scheme> scheme;
  std::unique_ptr<runtime::RtLoop> loop;
  std::unique_ptr<IdentificationRun> ident;  // the other kind of run (never both at once)
  bool run_identify = false;                 // the active run is ident, not loop
  std::string run_model;                     // where ident's model file goes
  mpc::SchemeKind run_scheme = mpc::SchemeKind::kMP;
  double run_setpoint_deg = 0.0;
  double run_duration_s = 0.0;
  unsigned run_counter = 0;

  std::optional<runtime::LoopStats> last_stats;
  bool last_identify = false;
  std::string last_model;  // model file the last identification wrote
  mpc::SchemeKind last_scheme = mpc::SchemeKind::kMP;
  double last_setpoint_deg = 0.0;
  std::string last_telemetry;
  std::string last_fault;
  bool faulted = false;
};

Server::Server(const config::Config& cfg, ServiceOptions options)
    : impl_(std::make_unique<Impl>(cfg, std::move(options))) {}

Server::~Server() = default;

int Server::serve() { return impl_->serve(); }

void Server::shutdown() noexcept {
  const std::uint64_t one = 1;
  (void)!::write(impl_->wake_fd, &one, sizeof one);
}

// ---------------------------------------------------------------------------------------------

std::string client_request(const std::filesystem::path& socket_path, std::string_view line,
                           std::chrono::milliseconds timeout) {
  const std::string path = socket_path.string();
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  if (path.empty() || path.size() >= sizeof(addr.sun_path)) {
    throw std::invalid_argument("socket path '" + path + "' is empty or too long");
  }
  std::memcpy(addr.sun_path, path.c_str(), path.size() + 1);
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) throw std::runtime_error("socket: " + errno_text(errno));
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  if (::connect(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
    const int err = errno;
    if (err == ENOENT || err == ECONNREFUSED || err == ENOTDIR) {
      throw NoDaemonError("no flexctl daemon listens on " + path + " (" + errno_text(err) + ")");
    }
    throw std::runtime_error("cannot connect to " + path + ": " + errno_text(err));
  }
  timeval tv{};
  tv.tv_sec = static_cast<time_t>(timeout.count() / 1000);
  tv.tv_usec = static_cast<suseconds_t>((timeout.count() % 1000) * 1000);
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  ::setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
  std::string req(line);
  req += '\n';
  std::size_t sent = 0;
  while (sent < req.size()) {
    const ssize_t n = ::send(fd, req.data() + sent, req.size() - sent, MSG_NOSIGNAL);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw std::runtime_error("sending to " + path + ": " + errno_text(errno));
    }
    sent += static_cast<std::size_t>(n);
  }
  std::string answer;
  char buf[4096];
  for (;;) {
    const std::size_t nl = answer.find('\n');
    if (nl != std::string::npos) return answer.substr(0, nl);
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n < 0) {
      if (errno == EINTR) continue;
      if (errno == EAGAIN || errno == EWOULDBLOCK) {
        throw std::runtime_error("the daemon on " + path + " did not answer within " +
                                 std::to_string(timeout.count()) + " ms");
      }
      throw std::runtime_error("reading from " + path + ": " + errno_text(errno));
    }
    if (n == 0) throw std::runtime_error("the daemon on " + path + " closed the connection");
    answer.append(buf, static_cast<std::size_t>(n));
  }
}

}  // namespace flexctl::app
