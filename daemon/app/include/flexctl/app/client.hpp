#pragma once

/// @file
/// The client side of the control socket (docs/protocol.md): one request, one answer, and the
/// service's pid file for `flexctl stop` when the socket cannot be used. Not real-time safe.

#include <chrono>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>

#include "flexctl/app/json_reader.hpp"

namespace flexctl::app {

/// No daemon listens on the socket (absent, stale or refusing): the clients exit 2 on it.
class NoDaemonError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The service answered with an error object: its code (ErrorCode's name) and message.
class ServiceError : public std::runtime_error {
 public:
  ServiceError(std::string code, const std::string& message)
      : std::runtime_error(message), code_(std::move(code)) {}
  [[nodiscard]] const std::string& code() const noexcept { return code_; }

 private:
  std::string code_;
};

/// The socket a client command talks to: `option` (--socket) when given, else $FLEXCTL_SOCKET,
/// else `fallback` (empty: none, the command runs locally).
[[nodiscard]] std::string socket_path_from(const std::string& option, const std::string& fallback);

/// Sends one request line to the daemon and returns its answer line (without the newline).
/// @throws NoDaemonError when no daemon listens on `socket_path` (the message names it),
/// std::invalid_argument for a socket path that cannot be one, std::runtime_error when the
/// daemon does not answer within `timeout`.
[[nodiscard]] std::string client_request(
    const std::filesystem::path& socket_path, std::string_view line,
    std::chrono::milliseconds timeout = std::chrono::milliseconds(5000));

/// client_request, and the answer parsed: the object of `{"ok":true,...}`.
/// @throws ServiceError for `{"ok":false,"error":{...}}`, std::runtime_error for an answer
/// that is not the protocol's, and what client_request throws.
[[nodiscard]] JsonValue service_request(
    const std::filesystem::path& socket_path, std::string_view line,
    std::chrono::milliseconds timeout = std::chrono::milliseconds(5000));

/// The service's pid from the pid file beside `socket_path` (`flexctl.pid`), if it is there and
/// names a live process.
[[nodiscard]] std::optional<int> service_pid(const std::filesystem::path& socket_path);

}  // namespace flexctl::app
