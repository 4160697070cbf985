#pragma once

/// @file
/// `flexctl serve`: the daemon that holds the DAQ and runs one command at a time from a Unix
/// stream socket, and the client side of `flexctl status` / `flexctl stop`.
///
/// Protocol: one request per line (`\n`, at most kMaxRequestBytes bytes before it, printable
/// ASCII words separated by blanks), one answer line per request:
///   `run <NC|MC|PC|MP|MIMO> [setpoint_deg] [duration_s]` -> `ok running <scheme> ...`
///   `identify`                                             -> `ok identifying ...` (the plan of
///                                                             `identification.*`; the model file
///                                                             goes to the run's directory)
///   `stop`                                                 -> `ok stopping` | `ok idle`
///   `status`                                               -> one JSON object
///   `status text`                                          -> `ok <state> ...` (for people)
/// Anything else (unknown command, bad argument, over-long line, non-UTF-8 or control bytes)
/// gets `error <reason>` and the connection stays usable. Not real-time code: everything here
/// runs on the service thread, never on the loop thread.

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <variant>

#include "flexctl/config/config.hpp"
#include "flexctl/mpc/scheme.hpp"
#include "flexctl/runtime/loop.hpp"

namespace flexctl::app {

/// Longest request line [bytes], the newline excluded.
inline constexpr std::size_t kMaxRequestBytes = 256;

/// Default control socket (systemd's RuntimeDirectory=flexctl).
inline constexpr const char* kDefaultSocketPath = "/run/flexctl/flexctl.sock";

/// One parsed request.
struct Request {
  enum class Kind : std::uint8_t { kRun, kIdentify, kStop, kStatus };
  Kind kind = Kind::kStatus;
  mpc::SchemeKind scheme = mpc::SchemeKind::kMP;  ///< kRun only
  std::optional<double> setpoint_deg;             ///< kRun: joint-angle setpoint [deg]
  std::optional<double> duration_s;               ///< kRun: run length [s]; 0 = until stop
  bool text = false;  ///< kStatus: `status text`, one human-readable `ok ...` line, not JSON
};

/// A request, or the reason it was refused (the text after `error `).
using ParseResult = std::variant<Request, std::string>;

/// Parses one line without its newline (a trailing `\r` is accepted). Checks syntax and number
/// formats only (finite numbers, duration >= 0); limits that depend on the configuration are the
/// server's. @note Not real-time safe.
[[nodiscard]] ParseResult parse_request(std::string_view line);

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
  /// Each run writes `<out_dir>/<time>-<n>-<scheme>/telemetry.csv`; empty = no telemetry.
  std::filesystem::path out_dir;
  runtime::LoopMode mode = runtime::LoopMode::kRealTime;
  bool lock_memory = true;       ///< runtime::RunOptions::lock_memory of every run
  bool hold_dma_latency = true;  ///< runtime::RunOptions::hold_dma_latency of every run
  /// Block SIGINT/SIGTERM and end on them (the caller must not have started other threads yet).
  bool handle_signals = true;
  std::size_t max_clients = 4;  ///< connections served at once; more get `error` and are closed
  /// A client with a partial line that sends nothing for this long is dropped.
  std::chrono::milliseconds partial_line_timeout{2000};
  /// A client that sends nothing at all for this long is dropped (frees its slot).
  std::chrono::milliseconds idle_timeout{60000};
};

/// The server. Construction takes the lock, opens the DAQ (0 V on every output) and listens;
/// `serve()` then runs until SIGINT/SIGTERM or `shutdown()`.
class Server {
 public:
  /// @throws std::runtime_error naming the path when the lock is held by another process, the
  /// socket cannot be created, or the DAQ cannot be opened; std::invalid_argument for a bad
  /// configuration.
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

/// No daemon listens on the socket (absent, stale or refusing): the clients exit 2 on it.
class NoDaemonError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Sends one request line to the daemon and returns its answer line (without the newline).
/// @throws NoDaemonError when no daemon listens on `socket_path` (the message names it),
/// std::runtime_error when the daemon does not answer within `timeout`.
[[nodiscard]] std::string client_request(
    const std::filesystem::path& socket_path, std::string_view line,
    std::chrono::milliseconds timeout = std::chrono::milliseconds(5000));

}  // namespace flexctl::app
