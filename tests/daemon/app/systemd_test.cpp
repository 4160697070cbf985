// The dlopen'd libsystemd calls of `serve`: sd_notify reaches a NOTIFY_SOCKET, the watchdog
// period comes from WATCHDOG_USEC / WATCHDOG_PID, and the journal sink takes records whether or
// not a journal listens (the test machine may have none).

#include "flexctl/app/systemd.hpp"

#include <gtest/gtest.h>
#include <poll.h>
#include <spdlog/details/log_msg.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>

namespace flexctl::app {
namespace {

TEST(Systemd, LibraryLoadsOnADebianMachine) {
  // libsystemd0 is part of every Debian 12 install; its absence would be a broken machine.
  EXPECT_TRUE(systemd::available()) << systemd::load_error();
  EXPECT_EQ(systemd::load_error(), "");
}

TEST(Systemd, NotifyReachesTheSocketAndIsFalseWithoutOne) {
  ::unsetenv("NOTIFY_SOCKET");
  EXPECT_FALSE(systemd::notify("READY=1"));  // not under systemd

  const std::filesystem::path path = std::filesystem::temp_directory_path() /
                                     ("flexctl-notify-" + std::to_string(::getpid()) + ".sock");
  std::filesystem::remove(path);
  const int fd = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  ASSERT_GE(fd, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::strncpy(addr.sun_path, path.c_str(), sizeof(addr.sun_path) - 1);
  ASSERT_EQ(::bind(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr), 0);
  ::setenv("NOTIFY_SOCKET", path.c_str(), 1);
  EXPECT_TRUE(systemd::notify("STATUS=testing"));
  pollfd p{fd, POLLIN, 0};
  ASSERT_EQ(::poll(&p, 1, 5000), 1);
  char buf[256];
  const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
  ASSERT_GT(n, 0);
  EXPECT_EQ(std::string(buf, static_cast<std::size_t>(n)), "STATUS=testing");
  ::unsetenv("NOTIFY_SOCKET");
  ::close(fd);
  std::filesystem::remove(path);
}

TEST(Systemd, WatchdogPeriodOnlyForThisProcess) {
  ::unsetenv("WATCHDOG_USEC");
  ::unsetenv("WATCHDOG_PID");
  EXPECT_EQ(systemd::watchdog_usec(), 0u);
  ::setenv("WATCHDOG_USEC", "250000", 1);
  ::setenv("WATCHDOG_PID", std::to_string(::getpid()).c_str(), 1);
  EXPECT_EQ(systemd::watchdog_usec(), 250000u);
  // Meant for another process (a child that inherited the environment): off.
  ::setenv("WATCHDOG_PID", std::to_string(::getpid() + 1).c_str(), 1);
  EXPECT_EQ(systemd::watchdog_usec(), 0u);
  ::unsetenv("WATCHDOG_USEC");
  ::unsetenv("WATCHDOG_PID");
}

TEST(Systemd, JournalSinkTakesRecordsOfEveryLevel) {
  const auto sink = systemd::journal_sink("flexctl-test");
  ASSERT_NE(sink, nullptr);
  for (const auto level : {spdlog::level::trace, spdlog::level::debug, spdlog::level::info,
                           spdlog::level::warn, spdlog::level::err, spdlog::level::critical}) {
    const spdlog::details::log_msg msg("test", level, "flexctl systemd_test record");
    EXPECT_NO_THROW(sink->log(msg));
  }
}

}  // namespace
}  // namespace flexctl::app
