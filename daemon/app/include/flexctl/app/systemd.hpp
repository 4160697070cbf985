#pragma once

/// @file
/// The three libsystemd calls `flexctl serve` makes (sd_notify, sd_watchdog_enabled and
/// sd_journal_send), with libsystemd loaded by dlopen on first use instead of linked. Only
/// `serve` talks to systemd; linked, libsystemd and the six compression and crypto libraries it
/// needs would be mapped and relocated at the start of every command (docs/benchmarks.md,
/// "Process start").

#include <spdlog/sinks/sink.h>

#include <cstdint>
#include <memory>
#include <string>

namespace flexctl::app::systemd {

/// Whether libsystemd.so.0 could be loaded with the three symbols; loads it on the first call.
/// Thread-safe. @note Not real-time safe.
[[nodiscard]] bool available() noexcept;

/// Why libsystemd could not be loaded (the dlopen or dlsym error); empty when it is.
[[nodiscard]] std::string load_error();

/// sd_notify(0, state): true if a datagram went to $NOTIFY_SOCKET. False when not under systemd
/// (no NOTIFY_SOCKET), on a send error, or without libsystemd. @note Not real-time safe.
bool notify(const std::string& state) noexcept;

/// sd_watchdog_enabled(0, ...): the watchdog period WATCHDOG_USEC [us] when the watchdog is on
/// for this process, else 0 (also without libsystemd). @note Not real-time safe.
[[nodiscard]] std::uint64_t watchdog_usec() noexcept;

/// A spdlog sink that writes each message as a structured journal record (MESSAGE, PRIORITY
/// from the level, SYSLOG_IDENTIFIER = ident), as spdlog's own systemd_sink does.
/// @throws std::runtime_error naming the dlopen error when libsystemd cannot be loaded.
[[nodiscard]] std::shared_ptr<spdlog::sinks::sink> journal_sink(std::string ident);

}  // namespace flexctl::app::systemd
