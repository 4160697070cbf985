#pragma once

/// @file
/// The control socket's protocol, version kProtocolVersion: one JSON object per line in each
/// direction (docs/protocol.md). This file parses requests and writes the error answer; the
/// service writes the other answers. Not real-time code: everything here runs on the service
/// thread or in a client, never on the loop thread.

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <variant>

#include "flexctl/mpc/scheme.hpp"

namespace flexctl::app {

/// The protocol version every answer to `hello` and `status` carries.
inline constexpr int kProtocolVersion = 1;

/// Longest request line [bytes], the newline excluded.
inline constexpr std::size_t kMaxRequestBytes = 1024;

/// What went wrong with a request, as `error.code` in the answer.
enum class ErrorCode : std::uint8_t {
  kBadRequest,  ///< not a request of this protocol: syntax, unknown command or member, bad value
  kBusy,        ///< a job holds the rig; stop it first
  kRefused,     ///< a valid request the service will not carry out (setpoint rules, an
                ///< unstable tuning, a model that does not fit the rig, no state directory)
  kNotRunning,  ///< the request needs a running job (setpoint) and there is none
  kInternal,    ///< a bug in the service
};

/// "bad_request", "busy", "refused", "not_running", "internal".
[[nodiscard]] std::string_view to_string(ErrorCode c) noexcept;

/// A refused request: its code and a message for people.
struct ProtocolError {
  ErrorCode code = ErrorCode::kBadRequest;
  std::string message;
};

/// One parsed request.
struct Request {
  enum class Kind : std::uint8_t { kHello, kStatus, kRun, kIdentify, kStop, kSetpoint };
  Kind kind = Kind::kStatus;
  mpc::SchemeKind scheme = mpc::SchemeKind::kMP;  ///< kRun
  /// kRun: joint-angle setpoint [deg] (empty: motion.setpoint_deg); kSetpoint: the new one.
  std::optional<double> setpoint_deg;
  double duration_s = 0.0;  ///< kRun: run length [s]; 0 = until stopped
  std::string model;        ///< kRun: model file, `latest`, or empty for the exact models
  bool force = false;       ///< kRun: arm a tuning the analysis predicts unstable
  bool text = false;        ///< kStatus: also a `text` member, one line for people
};

/// Parses one line without its newline (a trailing `\r` is accepted): a JSON object with a
/// `cmd` member and the members of that command, nothing else. Checks syntax, types and
/// formats (finite numbers, duration >= 0); the limits that depend on the configuration are
/// the service's.
[[nodiscard]] std::variant<Request, ProtocolError> parse_request(std::string_view line);

/// `{"ok":false,"error":{"code":...,"message":...}}`.
[[nodiscard]] std::string error_answer(const ProtocolError& e);

}  // namespace flexctl::app
