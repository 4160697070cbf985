#include "flexctl/app/daq_lock.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <stdexcept>
#include <string>

namespace flexctl::app {

namespace {

std::filesystem::path lock_path(const config::Config& cfg) {
  return runtime_dir() /
         ("daq-" + std::filesystem::path(cfg.daq.device).filename().string() + ".lock");
}

/// The holder's record, "pid <pid>\nsocket <path>\n".
std::string read_holder(int fd) {
  char buf[512];
  const ssize_t n = ::pread(fd, buf, sizeof buf - 1, 0);
  return n > 0 ? std::string(buf, static_cast<std::size_t>(n)) : std::string();
}

std::string field(const std::string& record, const std::string& key) {
  const std::size_t at = record.find(key + " ");
  if (at == std::string::npos) return {};
  const std::size_t from = at + key.size() + 1;
  return record.substr(from, record.find('\n', from) - from);
}

}  // namespace

std::filesystem::path runtime_dir() {
  if (const char* d = std::getenv("FLEXCTL_RUNTIME_DIR"); d != nullptr && *d != '\0') return d;
  return "/run/flexctl";
}

DaqLock::DaqLock(const config::Config& cfg, const std::string& socket, bool create) {
  if (cfg.daq.backend == "sim") return;
  const std::filesystem::path path = lock_path(cfg);
  fd_ = ::open(path.c_str(), O_RDWR | O_CLOEXEC | (create ? O_CREAT : 0), 0640);
  if (fd_ < 0 && !create) fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd_ < 0) {
    if (!create) return;  // no service ever ran here, or its directory is not ours to read
    throw std::invalid_argument("cannot create the DAQ lock " + path.string() + ": " +
                                std::strerror(errno) + " (set FLEXCTL_RUNTIME_DIR)");
  }
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    const std::string holder = read_holder(fd_);
    ::close(fd_);
    fd_ = -1;
    const std::string pid = field(holder, "pid");
    const std::string sock = field(holder, "socket");
    if (!sock.empty()) {
      throw std::invalid_argument("the DAQ " + cfg.daq.device + " is held by flexctl serve (pid " +
                                  pid + "); run it through the service: --socket " + sock +
                                  " (or FLEXCTL_SOCKET=" + sock + ")");
    }
    throw std::invalid_argument("the DAQ " + cfg.daq.device + " is held by another flexctl (pid " +
                                pid + "); wait for it to end");
  }
  if (::ftruncate(fd_, 0) == 0) {
    const std::string record = "pid " + std::to_string(::getpid()) + "\nsocket " + socket + "\n";
    (void)!::pwrite(fd_, record.data(), record.size(), 0);
  }
}

DaqLock::~DaqLock() {
  if (fd_ >= 0) ::close(fd_);  // closing releases the flock
}

}  // namespace flexctl::app
