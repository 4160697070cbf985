#pragma once

/// @file
/// The lock that says which process drives a DAQ device, so a local `run` or `identify` does not
/// drive the card the service holds. It is a file in flexctl's runtime directory
/// ($FLEXCTL_RUNTIME_DIR, default /run/flexctl, the service's RuntimeDirectory), one per device
/// (`daq-comedi0.lock`), held with flock(LOCK_EX) for as long as the device is driven, and
/// holding the holder's pid and socket. The simulated DAQ belongs to its process: no lock.
/// Not real-time safe.

#include <filesystem>
#include <string>

#include "flexctl/config/config.hpp"

namespace flexctl::app {

/// The runtime directory: $FLEXCTL_RUNTIME_DIR, else /run/flexctl.
[[nodiscard]] std::filesystem::path runtime_dir();

/// Holds the device's lock while it lives.
class DaqLock {
 public:
  /// Takes the lock of `cfg`'s device (none for the sim backend), recording `socket` (empty: a
  /// local command) and this pid in it. `create`: the service creates the file if needed; a
  /// local command takes it only if the file can be opened.
  /// @throws std::invalid_argument (exit 2) naming the holder when another process holds it: a
  /// service (its socket, and the --socket to use) or another local command (its pid).
  DaqLock(const config::Config& cfg, const std::string& socket, bool create);
  ~DaqLock();
  DaqLock(const DaqLock&) = delete;
  DaqLock& operator=(const DaqLock&) = delete;

 private:
  int fd_ = -1;
};

}  // namespace flexctl::app
