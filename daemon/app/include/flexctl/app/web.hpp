#pragma once

/// @file
/// `flexctl web`: an unprivileged bridge from the service's control socket to HTTP on a
/// loopback address. It serves one static page (and the packaged Chart.js), streams the
/// service's subscription as Server-Sent Events, and forwards control requests that pass its
/// checks (Host, custom header, token, size, rate) as protocol lines; anything that fails a
/// check is answered 4xx and never reaches the service. It talks to the service only through
/// the socket (client.hpp), so the service's real-time loop never knows it is there. Not
/// real-time code.

#include <chrono>
#include <cstddef>
#include <filesystem>
#include <memory>
#include <string>
#include <string_view>

namespace flexctl::app {

/// Where the Debian package libjs-chart.js installs Chart.js.
inline constexpr const char* kDefaultChartJsDir = "/usr/share/javascript/chart.js";

/// How `flexctl web` runs.
struct WebOptions {
  std::string host = "127.0.0.1";     ///< listen address (loopback: use an SSH tunnel from afar)
  int port = 8080;                    ///< listen port
  std::filesystem::path socket_path;  ///< the service's control socket
  std::filesystem::path assets_dir;   ///< index.html, app.js, style.css
  std::filesystem::path chartjs_dir = kDefaultChartJsDir;  ///< holds chart.min.js
  /// The control token's file (mode 0640, the group of its directory); empty = `web.token`
  /// in the runtime directory. Written anew at every start.
  std::filesystem::path token_file;
  /// The service's runs/ (its state directory's), read-only: the page lists the past runs and
  /// serves their files. Empty or absent: no list.
  std::filesystem::path runs_dir;
  double stream_rate_hz = 50.0;       ///< the subscription's rate, and so the page's [Hz]
  std::size_t max_streams = 4;        ///< event streams at once; past it 503
  std::size_t max_body_bytes = 1024;  ///< request body [bytes]; past it 413
  /// Requests a second the bridge takes, after a burst of as many; past it 429. A stop is
  /// never refused for rate.
  double max_requests_per_s = 20.0;
  std::chrono::seconds write_timeout{2};  ///< a client that reads nothing this long is closed
};

/// The listen address as `--listen` gives it: `ADDR:PORT` (ADDR an IPv4 address or a name).
/// @throws std::invalid_argument naming the value when it is not of that form or the port is
/// out of 1..65535.
void parse_listen(std::string_view listen, WebOptions& opt);

/// The Host header values a request may carry for a listen address: `ADDR:PORT`, and for a
/// loopback address also `localhost:PORT` (what a browser sends through an SSH tunnel). A
/// request with another Host (DNS rebinding) is refused.
[[nodiscard]] bool host_allowed(std::string_view host_header, const WebOptions& opt);

/// Compares two strings in time that depends only on their lengths (the token check).
[[nodiscard]] bool equal_constant_time(std::string_view a, std::string_view b) noexcept;

/// 32 random bytes from getrandom(), as 64 hex digits.
/// @throws std::runtime_error when the kernel gives none.
[[nodiscard]] std::string new_token();

/// The bridge. Construction checks the options (assets, Chart.js, token directory) and writes
/// the token file; `serve()` binds and serves until `shutdown()` or SIGINT/SIGTERM.
class WebBridge {
 public:
  /// @throws std::invalid_argument (exit 2) naming what is missing: the assets or Chart.js
  /// directory, a token file that cannot be written.
  explicit WebBridge(WebOptions options);
  ~WebBridge();
  WebBridge(const WebBridge&) = delete;
  WebBridge& operator=(const WebBridge&) = delete;

  /// Binds and serves until shutdown(). Returns the exit code (0).
  /// @throws std::invalid_argument when the address cannot be bound (in use, not local).
  int serve();
  /// Ends serve() from any thread.
  void shutdown() noexcept;
  /// The control token (tests).
  [[nodiscard]] const std::string& token() const noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace flexctl::app
