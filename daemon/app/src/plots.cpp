#include "flexctl/app/plots.hpp"

#include <spawn.h>
#include <spdlog/spdlog.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>

extern char** environ;

namespace flexctl::app {

std::string find_tool(const std::string& name) {
  std::vector<std::filesystem::path> dirs;
  if (const char* env = std::getenv("FLEXCTL_TOOLS_DIR")) dirs.emplace_back(env);
  // Beside the binary first: the package installs into /usr whatever prefix the build had.
  std::error_code exe_ec;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", exe_ec);
  if (!exe_ec) dirs.push_back(exe.parent_path().parent_path() / "share" / "flexctl" / "tools");
  dirs.emplace_back(FLEXCTL_INSTALLED_TOOLS_DIR);
  dirs.emplace_back(FLEXCTL_SOURCE_TOOLS_DIR);
  for (const auto& d : dirs) {
    std::error_code ec;
    if (std::filesystem::is_regular_file(d / name, ec)) return (d / name).string();
  }
  return {};
}

/// The interpreter of the plotting scripts: $FLEXCTL_PYTHON, else Debian's /usr/bin/python3 (the
/// one tools/install-deps gives python3-matplotlib; a pyenv or venv python3 earlier on PATH
/// usually lacks it), else python3 on PATH.
std::string python_interpreter() {
  if (const char* env = std::getenv("FLEXCTL_PYTHON"); env != nullptr && *env != '\0') return env;
  if (::access("/usr/bin/python3", X_OK) == 0) return "/usr/bin/python3";
  return "python3";
}

bool run_python_tool(const std::string& name, const std::vector<std::string>& args) {
  const std::string script = find_tool(name);
  if (script.empty()) {
    spdlog::error("tool {} not found (set FLEXCTL_TOOLS_DIR)", name);
    return false;
  }
  const std::string python = python_interpreter();
  std::vector<std::string> argv_s{python, script};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& a : argv_s) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = 0;
  if (posix_spawnp(&pid, python.c_str(), nullptr, nullptr, argv.data(), environ) != 0) {
    spdlog::error("cannot start {} for {}", python, name);
    return false;
  }
  int status = 0;
  if (waitpid(pid, &status, 0) != pid) return false;
  return WIFEXITED(status) && WEXITSTATUS(status) == 0;
}

bool plot_simulation(const std::string& out_dir, const std::vector<std::string>& schemes) {
  std::vector<std::string> args{out_dir};
  args.insert(args.end(), schemes.begin(), schemes.end());
  return run_python_tool("plot_simulation.py", args);
}

}  // namespace flexctl::app
