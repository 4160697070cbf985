#pragma once

/// @file
/// SIGINT and SIGTERM, the stop signals: the process-wide handlers a loop installs while it runs,
/// and the blocking that keeps them off the threads in the data path.

#include <signal.h>

namespace flexctl::runtime {

/// {SIGINT, SIGTERM}. @note Real-time safe.
[[nodiscard]] sigset_t stop_signal_set() noexcept;

/// Blocks SIGINT and SIGTERM in the calling thread (and the threads it creates afterwards), so
/// they are delivered to a thread that is not in the data path: the loop and the telemetry
/// writer call it first thing. @note Real-time safe.
void block_stop_signals() noexcept;

/// Installs handlers that only record the signal (one lock-free store, async-signal-safe).
/// Loops that overlap share one installation; the previous handlers come back when the last
/// user uninstalls. The recorded signal is cleared by the first installation.
/// @note Not real-time safe (takes a mutex).
void install_stop_signals();
/// @note Not real-time safe.
void uninstall_stop_signals() noexcept;

/// The last stop signal received while the handlers were installed, 0 if none.
/// @note Real-time safe.
[[nodiscard]] int stop_signal_received() noexcept;

}  // namespace flexctl::runtime
