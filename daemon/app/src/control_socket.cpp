#include "flexctl/app/control_socket.hpp"

#include <poll.h>
#include <spdlog/spdlog.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>
#include <utility>

namespace flexctl::app {

namespace {

constexpr std::size_t kReadChunk = 4096;

std::string errno_text(int err) { return std::strerror(err); }

}  // namespace

ControlSocket::ControlSocket(std::filesystem::path path, SocketLimits limits)
    : path_(std::move(path)), limits_(limits) {
  const std::string p = path_.string();
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  if (p.empty() || p.size() >= sizeof(addr.sun_path)) {
    throw std::invalid_argument("socket path '" + p + "' is empty or longer than " +
                                std::to_string(sizeof(addr.sun_path) - 1) + " bytes");
  }
  std::memcpy(addr.sun_path, p.c_str(), p.size() + 1);
  struct stat st {};
  if (::lstat(p.c_str(), &st) == 0) {
    // The caller holds the service lock, so a socket left here belongs to a dead server.
    if (!S_ISSOCK(st.st_mode)) {
      throw std::invalid_argument("socket path " + p + " exists and is not a socket");
    }
    ::unlink(p.c_str());
  }
  listen_fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (listen_fd_ < 0) throw std::runtime_error("socket: " + errno_text(errno));
  // bind creates the node with 0777 & ~umask; 0117 gives 0660 with no window of wider access.
  const mode_t old_mask = ::umask(0117);
  const int rc = ::bind(listen_fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof addr);
  const int bind_err = errno;
  ::umask(old_mask);
  if (rc != 0) {
    ::close(listen_fd_);
    if (bind_err == EACCES || bind_err == ENOENT || bind_err == EROFS || bind_err == ENOTDIR) {
      throw std::invalid_argument("cannot create the socket " + p + ": " + errno_text(bind_err));
    }
    throw std::runtime_error("bind " + p + ": " + errno_text(bind_err));
  }
  struct stat dir {};
  const std::filesystem::path parent = path_.has_parent_path() ? path_.parent_path() : ".";
  if (::stat(parent.c_str(), &dir) == 0 && ::lstat(p.c_str(), &st) == 0 &&
      st.st_gid != dir.st_gid && ::chown(p.c_str(), static_cast<uid_t>(-1), dir.st_gid) != 0) {
    spdlog::warn("cannot give {} the group of its directory (gid {}): {}", p, dir.st_gid,
                 errno_text(errno));
  }
  if (::listen(listen_fd_, 8) != 0) {
    const int err = errno;
    ::close(listen_fd_);
    ::unlink(p.c_str());
    throw std::runtime_error("listen: " + errno_text(err));
  }
}

ControlSocket::~ControlSocket() {
  for (const Client& cl : clients_) ::close(cl.fd);
  clients_.clear();
  if (listen_fd_ >= 0) {
    ::close(listen_fd_);
    ::unlink(path_.c_str());
  }
}

void ControlSocket::drop(std::size_t i) noexcept {
  ::close(clients_[i].fd);
  clients_.erase(clients_.begin() + static_cast<std::ptrdiff_t>(i));
}

void ControlSocket::evict_one() {
  std::size_t oldest = 0;
  for (std::size_t i = 1; i < clients_.size(); ++i) {
    if (clients_[i].last_request < clients_[oldest].last_request) oldest = i;
  }
  spdlog::debug("control socket full ({} clients): evicting the longest idle one", clients_.size());
  drop(oldest);
}

void ControlSocket::accept_clients() {
  for (;;) {
    const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd < 0) return;  // EAGAIN, or a client that vanished before we took it
    if (clients_.size() >= limits_.max_clients) evict_one();
    const Clock::time_point now = Clock::now();
    clients_.push_back(Client{fd, {}, {}, false, now, now});
  }
}

bool ControlSocket::read_client(Client& cl, const LineHandler& handler) {
  char buf[kReadChunk];
  const ssize_t n = ::recv(cl.fd, buf, sizeof buf, MSG_DONTWAIT);
  if (n == 0) return false;
  if (n < 0) return errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR;
  const Clock::time_point now = Clock::now();
  if (cl.in.empty() && !cl.discarding) cl.line_start = now;
  cl.in.append(buf, static_cast<std::size_t>(n));
  for (;;) {
    const std::size_t nl = cl.in.find('\n');
    if (cl.discarding) {
      if (nl == std::string::npos) {
        cl.in.clear();
        break;
      }
      cl.in.erase(0, nl + 1);
      cl.discarding = false;
      cl.line_start = now;
      continue;
    }
    if (nl == std::string::npos) {
      if (cl.in.size() > limits_.max_line_bytes + 1) {  // +1: a trailing '\r' may follow
        cl.out += limits_.overlong_answer + '\n';
        cl.in.clear();
        cl.discarding = true;
      }
      break;
    }
    const std::string line = cl.in.substr(0, nl);
    cl.in.erase(0, nl + 1);
    cl.line_start = now;  // the rest of the buffer is the next line's start
    cl.last_request = now;
    cl.out += handler(line);
    cl.out += '\n';
  }
  return cl.out.size() <= limits_.max_pending_output;  // a client that never reads is dropped
}

bool ControlSocket::flush_client(Client& cl) {
  while (!cl.out.empty()) {
    const ssize_t n = ::send(cl.fd, cl.out.data(), cl.out.size(), MSG_DONTWAIT | MSG_NOSIGNAL);
    if (n < 0) return errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR;
    cl.out.erase(0, static_cast<std::size_t>(n));
  }
  return true;
}

bool ControlSocket::timed_out(const Client& cl, Clock::time_point now) const {
  if (!cl.in.empty() || cl.discarding) return now - cl.line_start > limits_.line_deadline;
  return now - cl.last_request > limits_.idle_timeout;
}

std::vector<bool> ControlSocket::poll_once(std::chrono::milliseconds timeout,
                                           std::span<const int> extra_fds,
                                           const LineHandler& handler) {
  fds_.clear();
  for (const int fd : extra_fds) fds_.push_back({fd, POLLIN, 0});  // poll ignores fd -1
  const std::size_t listen_at = fds_.size();
  fds_.push_back({listen_fd_, POLLIN, 0});
  const std::size_t clients_at = fds_.size();
  for (const Client& cl : clients_) {
    fds_.push_back({cl.fd, static_cast<short>(POLLIN | (cl.out.empty() ? 0 : POLLOUT)), 0});
  }
  std::vector<bool> ready(extra_fds.size(), false);
  const int rc = ::poll(fds_.data(), fds_.size(), static_cast<int>(timeout.count()));
  if (rc < 0 && errno != EINTR) throw std::runtime_error("poll: " + errno_text(errno));
  if (rc > 0) {
    for (std::size_t i = 0; i < extra_fds.size(); ++i) ready[i] = (fds_[i].revents & POLLIN) != 0;
    // Clients first (their fds are in fds_ by index), then new connections.
    std::vector<bool> gone(clients_.size(), false);
    for (std::size_t i = 0; i < clients_.size(); ++i) {
      const short ev = fds_[clients_at + i].revents;
      if ((ev & (POLLIN | POLLHUP | POLLERR)) != 0 && !read_client(clients_[i], handler)) {
        gone[i] = true;
      }
    }
    for (std::size_t i = clients_.size(); i-- > 0;) {
      if (gone[i]) drop(i);
    }
    if ((fds_[listen_at].revents & POLLIN) != 0) accept_clients();
  }
  const Clock::time_point now = Clock::now();
  for (std::size_t i = clients_.size(); i-- > 0;) {
    if (!flush_client(clients_[i]) || timed_out(clients_[i], now)) drop(i);
  }
  return ready;
}

}  // namespace flexctl::app
