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
#include "flexctl/app/rig.hpp"
#include "flexctl/app/run_slot.hpp"
#include "flexctl/app/service_protocol.hpp"
#include "flexctl/app/service_status.hpp"
#include "flexctl/app/setup.hpp"
#include "flexctl/app/systemd.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "flexctl/mpc/step_model.hpp"
#include "flexctl/runtime/signals.hpp"

namespace flexctl::app {

namespace {

using Clock = std::chrono::steady_clock;

constexpr std::chrono::milliseconds kPollPeriod{50};

std::string errno_text(int err) { return std::strerror(err); }

/// Blocks SIGINT/SIGTERM (inherited by the threads started later: the loop's, the telemetry
/// writer's) and returns a signalfd for them, before the slow setup (step models), so a stop
/// during start-up still exits cleanly.
int stop_signal_fd() {
  runtime::block_stop_signals();
  const sigset_t set = runtime::stop_signal_set();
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
      throw std::runtime_error("another flexctl serve holds " + p.string() + " (it owns the DAQ)");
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

std::filesystem::path lock_path_of(const ServiceOptions& o) {
  if (!o.lock_path.empty()) return o.lock_path;
  return o.socket_path.parent_path() / "flexctl.lock";
}

SocketLimits socket_limits(const ServiceOptions& o) {
  SocketLimits l;
  l.max_clients = o.max_clients;
  l.max_line_bytes = kMaxRequestBytes;
  l.partial_line_timeout = o.partial_line_timeout;
  l.idle_timeout = o.idle_timeout;
  return l;
}

SlotOptions slot_options(const ServiceOptions& o) {
  return {.mode = o.mode,
          .lock_memory = o.lock_memory,
          .hold_dma_latency = o.hold_dma_latency,
          .out_dir = o.out_dir};
}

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
        signal_fd(opts.handle_signals ? stop_signal_fd() : -1),
        wake_fd(eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC)),
        lock_fd(take_lock(lock_path_of(opts))),
        plant(cfg.plant),
        models(exact_step_models(plant, period_s(cfg), model_length_samples(cfg))),
        rig(open_rig(cfg, plant, opts.mode == runtime::LoopMode::kRealTime)),
        slot(cfg, plant, models, rig, slot_options(opts)),
        socket(opts.socket_path, socket_limits(opts)) {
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

  std::string handle_line(std::string_view line) {
    const ParseResult r = parse_request(line);
    if (const auto* err = std::get_if<std::string>(&r)) return "error " + *err;
    const Request& req = std::get<Request>(r);
    switch (req.kind) {
      case Request::Kind::kRun: {
        const StartResult s = slot.start_run({.scheme = req.scheme,
                                              .setpoint_deg = req.setpoint_deg,
                                              .duration_s = req.duration_s.value_or(0.0)});
        if (!s.started) return "error " + s.text;
        watchdog.run_started();
        spdlog::info("run {}", s.text);
        notify("STATUS=running " + s.text);
        return "ok running " + s.text;
      }
      case Request::Kind::kIdentify: {
        const StartResult s = slot.start_identify();
        if (!s.started) return "error " + s.text;
        watchdog.run_started();
        spdlog::info("identify: {}", s.text);
        notify("STATUS=identifying " + s.text);
        return "ok identifying " + s.text;
      }
      case Request::Kind::kStop:
        return slot.request_stop() ? "ok stopping" : "ok idle";
      case Request::Kind::kStatus:
        return req.text ? status_text(slot, cfg) : status_json(slot, cfg);
    }
    return "error internal";
  }

  /// Reaps the slot's job once its loop ended (or stops it, with `force`) and tells systemd.
  void reap(bool force) {
    const std::optional<JobSummary> s = slot.poll(force);
    if (!s) return;
    notify(std::string("STATUS=") + (s->faulted ? "fault" : "idle") + ", last run " +
           job_name(s->job) + " " + std::string(to_string(s->exit)));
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
      if (ready[1]) {
        signalfd_siginfo si{};
        if (::read(signal_fd.get(), &si, sizeof si) == static_cast<ssize_t>(sizeof si)) {
          spdlog::info("signal {}: stopping", si.ssi_signo);
        }
        quit = true;
      }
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
  Fd signal_fd;
  Fd wake_fd;
  Fd lock_fd;
  hal::BeamModel plant;
  mpc::PlantStepModels models;
  Rig rig;
  RunSlot slot;
  ControlSocket socket;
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
