#pragma once

/// @file
/// Runs a shell command line for the tests that drive a built binary (the flexctl CLI tests):
/// what it printed on stdout and its exit code. Not real-time safe.

#include <sys/wait.h>

#include <cstdio>
#include <string>

namespace flexctl::test {

/// What a command printed on stdout and how it ended.
struct CommandResult {
  int code = -1;    ///< exit code; -1 if it could not start or was ended by a signal
  std::string out;  ///< stdout, whole (redirect stderr in the command line to have it here)
};

/// Runs `command_line` through /bin/sh (popen) and waits for it.
inline CommandResult run_command(const std::string& command_line) {
  CommandResult r;
  FILE* p = ::popen(command_line.c_str(), "r");
  if (p == nullptr) return r;
  char buf[4096];
  std::size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) r.out.append(buf, n);
  const int status = ::pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

}  // namespace flexctl::test
