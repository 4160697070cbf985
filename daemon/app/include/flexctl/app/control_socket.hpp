#pragma once

/// @file
/// The service's control socket: a Unix stream socket (mode 0660, the group of its directory)
/// with a bounded table of clients, per-client input and output buffers, line framing, line and
/// output limits and timeouts. It knows nothing of what the lines mean: a handler answers each
/// complete line. Not real-time code.

#include <poll.h>
#include <sys/un.h>

#include <chrono>
#include <cstddef>
#include <filesystem>
#include <functional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace flexctl::app {

/// The longest Unix socket path plus its NUL [bytes] (sockaddr_un::sun_path).
inline constexpr std::size_t kMaxSocketPathBytes = sizeof(sockaddr_un::sun_path);

/// The limits of the control socket.
struct SocketLimits {
  /// Connections held at once. A newcomer to a full table evicts the client that has held its
  /// place longest without a request, so no set of idle or slow clients can lock others out.
  std::size_t max_clients = 8;
  std::size_t max_line_bytes = 1024;  ///< longest request line, the newline excluded [bytes]
  /// Answers a client has not read, at most [bytes]; past it the client is dropped.
  std::size_t max_pending_output = 256 * 1024;
  /// A line must arrive whole within this time of its first byte, else the client is dropped
  /// (a byte a second keeps no place).
  std::chrono::milliseconds line_deadline{1000};
  /// A client that sends no request for this long is dropped (frees its place).
  std::chrono::milliseconds idle_timeout{10000};
  /// The answer to a line longer than max_line_bytes (the protocol's error object).
  std::string overlong_answer = "error: request too long";
};

/// Answers one complete request line (without its newline) with one answer line (without its
/// newline).
using LineHandler = std::function<std::string(std::string_view line)>;

/// The listening socket and its clients.
///
/// Lifecycle: construction binds and listens (a stale socket file of a dead server is
/// replaced); `poll_once` serves for a bounded time, called in the service's loop; the
/// destructor closes every connection and removes the socket file.
class ControlSocket {
 public:
  /// @throws std::invalid_argument naming the path when it is empty, too long for a Unix
  /// socket, exists and is not a socket, or cannot be bound for want of permission or a
  /// directory (a usage error); std::runtime_error for the rest.
  ControlSocket(std::filesystem::path path, SocketLimits limits);
  ~ControlSocket();
  ControlSocket(const ControlSocket&) = delete;
  ControlSocket& operator=(const ControlSocket&) = delete;

  /// Waits at most `timeout` for activity on the socket or for one of `extra_fds` to become
  /// readable; accepts newcomers, reads what clients sent, answers every complete line through
  /// `handler` (an over-long line is answered with an error and skipped), sends what is
  /// pending, and drops clients that hung up, timed out or left too much unread. Returns, per
  /// entry of `extra_fds`, whether it is readable.
  /// @throws std::runtime_error when poll itself fails.
  std::vector<bool> poll_once(std::chrono::milliseconds timeout, std::span<const int> extra_fds,
                              const LineHandler& handler);

  /// Connections held now.
  [[nodiscard]] std::size_t clients() const noexcept { return clients_.size(); }
  [[nodiscard]] const std::filesystem::path& path() const noexcept { return path_; }

 private:
  using Clock = std::chrono::steady_clock;
  struct Client {
    int fd = -1;
    std::string in;
    std::string out;
    bool discarding = false;         // inside an over-long line: drop bytes until its newline
    Clock::time_point line_start;    // first byte of the line now being received
    Clock::time_point last_request;  // connection, or the last complete line
  };

  void accept_clients();
  /// Drops the client that has gone longest without a complete request (the newcomer's place).
  void evict_one();
  /// Reads what the client sent and answers every complete line. False: drop the client.
  bool read_client(Client& cl, const LineHandler& handler);
  /// Sends what is pending without blocking. False: drop the client.
  static bool flush_client(Client& cl);
  [[nodiscard]] bool timed_out(const Client& cl, Clock::time_point now) const;
  void drop(std::size_t i) noexcept;

  std::filesystem::path path_;
  SocketLimits limits_;
  int listen_fd_ = -1;
  std::vector<Client> clients_;
  std::vector<::pollfd> fds_;
};

}  // namespace flexctl::app
