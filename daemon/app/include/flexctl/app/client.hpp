#pragma once

/// @file
/// The client side of the control socket, for `flexctl status` and `flexctl stop`.
/// Not real-time safe.

#include <chrono>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>

namespace flexctl::app {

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
