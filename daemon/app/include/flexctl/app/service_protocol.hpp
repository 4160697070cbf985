#pragma once

/// @file
/// The control socket's request language, parsed without the socket.
///
/// One request per line (`\n`, at most kMaxRequestBytes bytes before it, printable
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

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <variant>

#include "flexctl/mpc/scheme.hpp"

namespace flexctl::app {

/// Longest request line [bytes], the newline excluded.
inline constexpr std::size_t kMaxRequestBytes = 256;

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

}  // namespace flexctl::app
