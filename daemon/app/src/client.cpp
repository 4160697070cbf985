#include "flexctl/app/client.hpp"

#include <sys/socket.h>
#include <sys/time.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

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
    throw std::invalid_argument("socket path '" + path + "' is empty or too long");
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
      throw NoDaemonError("no flexctl daemon listens on " + path + " (" + errno_text(err) + ")");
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

}  // namespace flexctl::app
