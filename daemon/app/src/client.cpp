#include "flexctl/app/client.hpp"

#include <signal.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <variant>

namespace flexctl::app {

namespace {

std::string errno_text(int err) { return std::strerror(err); }

}  // namespace

std::string client_request(const std::filesystem::path& socket_path, std::string_view line,
                           std::chrono::milliseconds timeout) {
  const std::string path = socket_path.string();
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  if (path.empty() || path.size() >= sizeof(addr.sun_path)) {
    throw std::invalid_argument("--socket '" + path +
                                "' is empty or too long for a Unix socket (at most " +
                                std::to_string(sizeof(addr.sun_path) - 1) + " bytes)");
  }
  std::memcpy(addr.sun_path, path.c_str(), path.size() + 1);
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) throw std::runtime_error("socket: " + errno_text(errno));
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  if (::connect(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
    const int err = errno;
    if (err == ENOENT || err == ECONNREFUSED || err == ENOTDIR) {
      throw NoDaemonError("no flexctl serve listens on " + path + " (" + errno_text(err) +
                          "); start the service, or check --socket / FLEXCTL_SOCKET");
    }
    if (err == EACCES) {
      throw NoDaemonError("no permission to connect to " + path +
                          " (the socket is for the service's group)");
    }
    throw std::runtime_error("cannot connect to " + path + ": " + errno_text(err));
  }
  timeval tv{};
  tv.tv_sec = static_cast<time_t>(timeout.count() / 1000);
  tv.tv_usec = static_cast<suseconds_t>((timeout.count() % 1000) * 1000);
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  ::setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
  std::string req(line);
  req += '\n';
  std::size_t sent = 0;
  while (sent < req.size()) {
    const ssize_t n = ::send(fd, req.data() + sent, req.size() - sent, MSG_NOSIGNAL);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw std::runtime_error("sending to " + path + ": " + errno_text(errno));
    }
    sent += static_cast<std::size_t>(n);
  }
  std::string answer;
  char buf[4096];
  for (;;) {
    const std::size_t nl = answer.find('\n');
    if (nl != std::string::npos) return answer.substr(0, nl);
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n < 0) {
      if (errno == EINTR) continue;
      if (errno == EAGAIN || errno == EWOULDBLOCK) {
        throw std::runtime_error("the daemon on " + path + " did not answer within " +
                                 std::to_string(timeout.count()) + " ms");
      }
      throw std::runtime_error("reading from " + path + ": " + errno_text(errno));
    }
    if (n == 0) throw std::runtime_error("the daemon on " + path + " closed the connection");
    answer.append(buf, static_cast<std::size_t>(n));
  }
}

std::string socket_path_from(const std::string& option, const std::string& fallback) {
  if (!option.empty()) return option;
  if (const char* env = std::getenv("FLEXCTL_SOCKET"); env != nullptr && *env != '\0') return env;
  return fallback;
}

JsonValue service_request(const std::filesystem::path& socket_path, std::string_view line,
                          std::chrono::milliseconds timeout) {
  const std::string answer = client_request(socket_path, line, timeout);
  auto parsed = parse_json(
      answer, JsonLimits{.max_depth = 16, .max_items = 1u << 20, .max_bytes = 16u << 20});
  if (const auto* err = std::get_if<std::string>(&parsed)) {
    throw std::runtime_error("the service on " + socket_path.string() +
                             " answered something that is not the protocol's JSON: " + *err);
  }
  JsonValue v = std::move(std::get<JsonValue>(parsed));
  const JsonValue* ok = v.is_object() ? v.find("ok") : nullptr;
  if (ok == nullptr || !ok->is_bool()) {
    throw std::runtime_error("the service on " + socket_path.string() +
                             " answered an object without \"ok\"");
  }
  if (!ok->as_bool()) {
    const JsonValue* e = v.find("error");
    const JsonValue* code = e != nullptr ? e->find("code") : nullptr;
    const JsonValue* msg = e != nullptr ? e->find("message") : nullptr;
    throw ServiceError(code != nullptr && code->is_string() ? code->as_string() : "unknown",
                       msg != nullptr && msg->is_string() ? msg->as_string() : answer);
  }
  return v;
}

std::optional<int> service_pid(const std::filesystem::path& socket_path) {
  const std::filesystem::path file =
      (socket_path.has_parent_path() ? socket_path.parent_path() : std::filesystem::path(".")) /
      "flexctl.pid";
  std::ifstream f(file);
  long pid = 0;
  if (!(f >> pid) || pid <= 1 || pid > 0x7fffffff) return std::nullopt;
  if (::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH) return std::nullopt;
  return static_cast<int>(pid);
}

}  // namespace flexctl::app
