#pragma once

/// @file
/// `flexctl serve`: the daemon that holds the DAQ (an exclusive lock), serves the control
/// socket (control_socket.hpp) in the request language of service_protocol.hpp, runs one job
/// at a time in its run slot (run_slot.hpp), feeds systemd's watchdog only while the loop's
/// heartbeat advances, and stops a running job on SIGINT/SIGTERM. Not real-time code: all of it
/// runs on the service thread, never on the loop thread.

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>

#include "flexctl/app/control_socket.hpp"
#include "flexctl/config/config.hpp"
#include "flexctl/runtime/loop.hpp"

namespace flexctl::app {

/// Default control socket (systemd's RuntimeDirectory=flexctl).
inline constexpr const char* kDefaultSocketPath = "/run/flexctl/flexctl.sock";

/// The watchdog rule: while idle every ping goes out; while a run is active a ping goes out only
/// if the loop heartbeat advanced since the previous decision, so a stuck loop stops the pings
/// and systemd restarts the service.
class WatchdogRule {
 public:
  /// Decides one ping. `heartbeat` is runtime::RtLoop::heartbeat() of the active run (ignored when
  /// idle).
  [[nodiscard]] bool should_ping(bool run_active, std::uint64_t heartbeat) noexcept;
  /// A new run starts: its heartbeat counts from 0, so the first ping needs a completed sample.
  void run_started() noexcept { last_ = 0; }

 private:
  std::uint64_t last_ = 0;
};

/// How `serve` runs.
struct ServiceOptions {
  std::filesystem::path socket_path = kDefaultSocketPath;
  /// Lock file taken with flock(LOCK_EX|LOCK_NB); empty = `flexctl.lock` beside the socket.
  std::filesystem::path lock_path;
  /// The service's pid, for `flexctl stop` when the socket cannot be used (SIGUSR1 stops the
  /// running job); empty = `flexctl.pid` beside the socket.
  std::filesystem::path pid_path;
  /// runs/ (one directory per job) and models/ (identified models) live here.
  std::filesystem::path state_dir;
  runtime::LoopMode mode = runtime::LoopMode::kRealTime;
  bool lock_memory = true;       ///< runtime::RunOptions::lock_memory of every run
  bool hold_dma_latency = true;  ///< runtime::RunOptions::hold_dma_latency of every run
  /// Block SIGINT/SIGTERM/SIGUSR1 and act on them (the caller must not have started other
  /// threads yet).
  bool handle_signals = true;
  SocketLimits socket;  ///< the control socket's client table, line and idle limits
};

/// The server. Construction takes the lock, opens the DAQ (0 V on every output), writes the pid
/// file and listens; `serve()` then runs until SIGINT/SIGTERM or `shutdown()`. SIGUSR1 stops the
/// running job (the fallback of `flexctl stop`).
class Server {
 public:
  /// @throws std::invalid_argument (exit 2) naming the path or the setting: another serve holds
  /// the lock, a socket path that is too long or not a socket, a state directory that cannot be
  /// created, a DAQ that does not fit the configuration; std::runtime_error for the rest.
  Server(const config::Config& cfg, ServiceOptions options);
  /// Stops a running loop (outputs at 0 V), closes every connection, removes the socket.
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  /// Sends READY=1 and serves until SIGINT/SIGTERM (when handled) or `shutdown()`; stops a
  /// running loop on the way out. Returns the process exit code (0).
  int serve();
  /// Ends `serve()` from any thread. Async-signal-safe.
  void shutdown() noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace flexctl::app
