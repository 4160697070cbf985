#include <signal.h>
#include <spdlog/spdlog.h>

#include <filesystem>
#include <thread>

#include "flexctl/app/client.hpp"
#include "flexctl/app/commands.hpp"
#include "flexctl/app/service.hpp"
#include "flexctl/app/web.hpp"
#include "flexctl/runtime/signals.hpp"

namespace flexctl::app {

namespace {

/// The page's folder: the option, else the source tree's web/ (a build run from its tree),
/// else the installed copy.
std::filesystem::path assets_dir(const std::string& option) {
  if (!option.empty()) return option;
  if (std::filesystem::is_regular_file(std::filesystem::path(FLEXCTL_SOURCE_WEB_DIR) /
                                       "index.html")) {
    return FLEXCTL_SOURCE_WEB_DIR;
  }
  return FLEXCTL_INSTALLED_WEB_DIR;
}

}  // namespace

int cmd_web(const WebCommandOptions& opt) {
  WebOptions w;
  parse_listen(opt.listen, w);
  w.socket_path = socket_path_from(opt.socket, kDefaultSocketPath);
  w.assets_dir = assets_dir(opt.assets);
  if (!opt.chartjs.empty()) w.chartjs_dir = opt.chartjs;
  w.token_file = opt.token_file;
  w.runs_dir = opt.runs_dir;
  w.stream_rate_hz = opt.rate_hz;
  // Blocked before the bridge starts its threads, so they inherit the mask and only the
  // waiter below takes the signals.
  runtime::block_stop_signals();
  WebBridge bridge(w);
  std::thread waiter([&bridge] {
    const sigset_t set = runtime::stop_signal_set();
    int sig = 0;
    if (sigwait(&set, &sig) == 0) spdlog::info("signal {}: stopping", sig);
    bridge.shutdown();
  });
  int rc = 0;
  try {
    rc = bridge.serve();
  } catch (...) {
    ::pthread_kill(waiter.native_handle(), SIGTERM);
    waiter.join();
    throw;
  }
  // serve() ended on its own (not by a signal): wake the waiter.
  ::pthread_kill(waiter.native_handle(), SIGTERM);
  waiter.join();
  return rc;
}

}  // namespace flexctl::app
