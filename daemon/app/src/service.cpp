#include "flexctl/app/service.hpp"

#include <fcntl.h>
#include <pthread.h>
#include <spdlog/spdlog.h>
#include <sys/eventfd.h>
#include <sys/file.h>
#include <sys/signalfd.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cstring>
#include <optional>
#include <stdexcept>
#include <utility>
#include <variant>

#include "flexctl/app/control_socket.hpp"
#include "flexctl/app/daq_lock.hpp"
#include "flexctl/app/json.hpp"
#include "flexctl/app/rig.hpp"
#include "flexctl/app/run_dir.hpp"
#include "flexctl/app/run_slot.hpp"
#include "flexctl/app/service_protocol.hpp"
#include "flexctl/app/service_status.hpp"
#include "flexctl/app/setup.hpp"
#include "flexctl/app/systemd.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "flexctl/runtime/signals.hpp"

namespace flexctl::app {

namespace {

using Clock = std::chrono::steady_clock;

constexpr std::chrono::milliseconds kPollPeriod{50};

std::string errno_text(int err) { return std::strerror(err); }

/// Blocks SIGINT/SIGTERM/SIGUSR1 (inherited by the threads started later: the loop's, the
/// telemetry writer's) and returns a signalfd for them, before the slow setup (step models), so
/// a stop during start-up still exits cleanly.
int stop_signal_fd() {
  runtime::block_stop_signals();
  sigset_t set = runtime::stop_signal_set();
  sigaddset(&set, SIGUSR1);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
  const int fd = signalfd(-1, &set, SFD_NONBLOCK | SFD_CLOEXEC);
  if (fd < 0) throw std::runtime_error("signalfd: " + errno_text(errno));
  return fd;
}

/// Takes the service lock: the DAQ belongs to one server at a time. Returns its fd.
int take_lock(const std::filesystem::path& p) {
  const int fd = ::open(p.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0640);
  if (fd < 0) {
    throw std::runtime_error("cannot open lock file " + p.string() + ": " + errno_text(errno));
  }
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int err = errno;
    ::close(fd);
    if (err == EWOULDBLOCK) {
      throw std::invalid_argument("another flexctl serve holds " + p.string() +
                                  " (it owns the DAQ); stop it first, or talk to it with "
                                  "--socket");
    }
    throw std::runtime_error("flock " + p.string() + ": " + errno_text(err));
  }
  return fd;
}

/// Closes a file descriptor it owns (-1: none).
class Fd {
 public:
  explicit Fd(int fd = -1) noexcept : fd_(fd) {}
  ~Fd() {
    if (fd_ >= 0) ::close(fd_);
  }
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  [[nodiscard]] int get() const noexcept { return fd_; }

 private:
  int fd_;
};

std::filesystem::path beside_socket(const ServiceOptions& o, const std::filesystem::path& given,
                                    const char* name) {
  if (!given.empty()) return given;
  return (o.socket_path.has_parent_path() ? o.socket_path.parent_path()
                                          : std::filesystem::path(".")) /
         name;
}

SocketLimits socket_limits(const ServiceOptions& o) {
  SocketLimits l = o.socket;
  l.max_line_bytes = kMaxRequestBytes;
  l.overlong_answer =
      error_answer({ErrorCode::kBadRequest,
                    "request longer than " + std::to_string(kMaxRequestBytes) + " bytes"});
  return l;
}

SlotOptions slot_options(const ServiceOptions& o) {
  return {.mode = o.mode,
          .lock_memory = o.lock_memory,
          .hold_dma_latency = o.hold_dma_latency,
          .state_dir = o.state_dir};
}

/// The socket path is checked before anything slow: a path too long for a Unix socket is a
/// usage error, found in a millisecond rather than after the models are built.
std::filesystem::path checked_socket_path(const std::filesystem::path& p) {
  if (p.empty() || p.string().size() >= kMaxSocketPathBytes) {
    throw std::invalid_argument("--socket '" + p.string() + "' is empty or longer than " +
                                std::to_string(kMaxSocketPathBytes - 1) +
                                " bytes (a Unix socket path must be shorter)");
  }
  const std::filesystem::path dir = p.has_parent_path() ? p.parent_path() : ".";
  if (!std::filesystem::is_directory(dir)) {
    throw std::invalid_argument("--socket " + p.string() + ": directory " + dir.string() +
                                " does not exist");
  }
  return p;
}

/// Writes the pid file (the stop fallback reads it) and removes it with the server.
class PidFile {
 public:
  explicit PidFile(std::filesystem::path p) : path_(std::move(p)) {
    write_run_file(path_.parent_path().empty() ? "." : path_.parent_path(),
                   path_.filename().string(), std::to_string(::getpid()) + "\n");
  }
  ~PidFile() { ::unlink(path_.c_str()); }
  PidFile(const PidFile&) = delete;
  PidFile& operator=(const PidFile&) = delete;

 private:
  std::filesystem::path path_;
};

void notify(const std::string& text) { (void)systemd::notify(text); }

}  // namespace

bool WatchdogRule::should_ping(bool run_active, std::uint64_t heartbeat) noexcept {
  if (!run_active) return true;
  if (heartbeat == last_) return false;
  last_ = heartbeat;
  return true;
}

// Members are built in this order and destroyed in reverse: the slot (stopping its job) before
// the rig, the socket after the slot, the lock last.
struct Server::Impl {
  Impl(const config::Config& c, ServiceOptions o)
      : cfg(c),
        opts(std::move(o)),
        socket_path(checked_socket_path(opts.socket_path)),
        signal_fd(opts.handle_signals ? stop_signal_fd() : -1),
        wake_fd(eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC)),
        lock_fd(take_lock(beside_socket(opts, opts.lock_path, "flexctl.lock"))),
        daq_lock(cfg, socket_path.string(), true),
        plant(cfg.plant),
        rig(open_rig(cfg, plant, opts.mode == runtime::LoopMode::kRealTime)),
        slot(cfg, plant, rig, slot_options(opts)),
        socket(socket_path, socket_limits(opts)),
        pid_file(beside_socket(opts, opts.pid_path, "flexctl.pid")) {
    if (wake_fd.get() < 0) throw std::runtime_error("eventfd: " + errno_text(errno));
    const hal::IoStatus s = rig.daq->make_safe();
    if (s != hal::IoStatus::kOk) {
      throw std::runtime_error("writing 0 V to the DAQ failed: " + std::string(hal::to_string(s)));
    }
  }

  ~Impl() {
    (void)slot.poll(true);
    (void)rig.daq->make_safe();
  }

  /// The answer to a job that started: `{"ok":true,"state":"running","job":{...}}`.
  std::string started(const std::string& what, const StartResult& s) {
    watchdog.run_started();
    spdlog::info("{} {}", what, s.text);
    notify("STATUS=" + what + " " + s.text);
    JsonWriter j;
    j.begin_object().key("ok").value(true).key("state").value(to_string(slot.state()));
    write_job_json(j, "job", *slot.job());
    j.end_object();
    j.end_object();
    return j.str();
  }

  static std::string refused(const StartResult& s) {
    return error_answer({s.busy ? ErrorCode::kBusy : ErrorCode::kRefused, s.text});
  }

  std::string handle_line(std::string_view line) {
    const auto r = parse_request(line);
    if (const auto* err = std::get_if<ProtocolError>(&r)) return error_answer(*err);
    const Request& req = std::get<Request>(r);
    switch (req.kind) {
      case Request::Kind::kHello:
        return hello_answer(slot, cfg);
      case Request::Kind::kStatus:
        return status_answer(slot, cfg, req.text);
      case Request::Kind::kRun: {
        const StartResult s = slot.start_run({.scheme = req.scheme,
                                              .setpoint_deg = req.setpoint_deg,
                                              .duration_s = req.duration_s,
                                              .model = req.model,
                                              .force = req.force});
        return s.started ? started("running", s) : refused(s);
      }
      case Request::Kind::kIdentify: {
        const StartResult s = slot.start_identify();
        return s.started ? started("identifying", s) : refused(s);
      }
      case Request::Kind::kStop: {
        const bool stopping = slot.request_stop();
        JsonWriter j;
        j.begin_object().key("ok").value(true).key("stopping").value(stopping);
        j.key("state").value(to_string(slot.state())).end_object();
        return j.str();
      }
      case Request::Kind::kSetpoint: {
        const StartResult s = slot.set_setpoint(*req.setpoint_deg);
        if (!s.started) {
          return error_answer({slot.job() ? ErrorCode::kRefused : ErrorCode::kNotRunning, s.text});
        }
        spdlog::info("{}", s.text);
        JsonWriter j;
        j.begin_object().key("ok").value(true).key("setpoint_deg").value(*req.setpoint_deg);
        j.end_object();
        return j.str();
      }
    }
    return error_answer({ErrorCode::kInternal, "unhandled request"});
  }

  /// Reaps the slot's job once its loop ended (or stops it, with `force`) and tells systemd.
  void reap(bool force) {
    const std::optional<JobSummary> s = slot.poll(force);
    if (!s) return;
    notify(std::string("STATUS=") + (s->faulted ? "fault" : "idle") + ", last run " +
           job_name(s->job) + " " + std::string(to_string(s->exit)));
  }

  /// One signal from the signalfd: SIGUSR1 stops the job, SIGINT/SIGTERM the service.
  bool on_signal() {
    signalfd_siginfo si{};
    if (::read(signal_fd.get(), &si, sizeof si) != static_cast<ssize_t>(sizeof si)) return false;
    if (si.ssi_signo == SIGUSR1) {
      spdlog::info("SIGUSR1 from pid {}: stopping the running job", si.ssi_pid);
      (void)slot.request_stop();
      return false;
    }
    spdlog::info("signal {}: stopping", si.ssi_signo);
    return true;
  }

  int serve() {
    std::chrono::microseconds wd_interval{0};
    const std::uint64_t wd_usec = systemd::watchdog_usec();
    if (wd_usec > 0) wd_interval = std::chrono::microseconds(wd_usec / 2);
    Clock::time_point next_ping = Clock::now();
    spdlog::info("serving on {} ({} backend, outputs at 0 V, state in {}){}", socket_path.string(),
                 cfg.daq.backend, opts.state_dir.string(),
                 wd_interval.count() > 0
                     ? ", watchdog ping every " + std::to_string(wd_interval.count() / 1000) + " ms"
                     : "");
    notify("READY=1\nSTATUS=idle, listening on " + socket_path.string());

    const LineHandler handler = [this](std::string_view line) { return handle_line(line); };
    const std::array<int, 2> extra{wake_fd.get(), signal_fd.get()};
    bool quit = false;
    while (!quit) {
      auto timeout = kPollPeriod;
      if (wd_interval.count() > 0) {
        const auto until_ping =
            std::chrono::ceil<std::chrono::milliseconds>(next_ping - Clock::now());
        timeout = std::clamp(until_ping, std::chrono::milliseconds(0), timeout);
      }
      const std::vector<bool> ready = socket.poll_once(timeout, extra, handler);
      if (ready[0]) quit = true;
      if (ready[1] && on_signal()) quit = true;
      reap(false);
      const Clock::time_point now = Clock::now();
      if (wd_interval.count() > 0 && now >= next_ping) {
        next_ping = now + wd_interval;
        const runtime::RtLoop* l = slot.loop();
        const bool running = l != nullptr && l->running();
        if (watchdog.should_ping(running, running ? l->heartbeat() : 0)) notify("WATCHDOG=1");
      }
    }
    notify("STOPPING=1\nSTATUS=stopping");
    reap(true);
    return 0;
  }

  config::Config cfg;
  ServiceOptions opts;
  std::filesystem::path socket_path;
  Fd signal_fd;
  Fd wake_fd;
  Fd lock_fd;
  DaqLock daq_lock;
  hal::BeamModel plant;
  Rig rig;
  RunSlot slot;
  ControlSocket socket;
  PidFile pid_file;
  WatchdogRule watchdog;
};

Server::Server(const config::Config& cfg, ServiceOptions options)
    : impl_(std::make_unique<Impl>(cfg, std::move(options))) {}

Server::~Server() = default;

int Server::serve() { return impl_->serve(); }

void Server::shutdown() noexcept {
  const std::uint64_t one = 1;
  (void)!::write(impl_->wake_fd.get(), &one, sizeof one);
}

}  // namespace flexctl::app
