#include <spdlog/spdlog.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <memory>
#include <string>
#include <thread>

#include "flexctl/app/client.hpp"
#include "flexctl/app/commands.hpp"
#include "flexctl/app/service.hpp"
#include "flexctl/app/systemd.hpp"

namespace flexctl::app {

namespace {

/// Under systemd the journal gets structured records (priority per level) instead of stderr.
/// @throws std::runtime_error when systemd waits for READY=1 (NOTIFY_SOCKET) but libsystemd
/// cannot be loaded: the unit would time out instead of saying why.
void log_to_journal_under_systemd() {
  const bool notify_socket = std::getenv("NOTIFY_SOCKET") != nullptr;
  if (std::getenv("JOURNAL_STREAM") == nullptr && !notify_socket) return;
  if (!systemd::available()) {
    if (notify_socket) {
      throw std::runtime_error("NOTIFY_SOCKET is set but libsystemd cannot be loaded (" +
                               systemd::load_error() + "): cannot tell systemd we are ready");
    }
    spdlog::warn("libsystemd cannot be loaded ({}); logging to stderr", systemd::load_error());
    return;
  }
  const spdlog::level::level_enum level = spdlog::get_level();
  auto sink = systemd::journal_sink("flexctl");
  auto logger = std::make_shared<spdlog::logger>("flexctl-journal", sink);
  logger->set_level(level);
  spdlog::set_default_logger(logger);
}

/// `$STATE_DIRECTORY/runs` (systemd's StateDirectory=, first entry) when set, else none.
std::string default_out_dir() {
  const char* state = std::getenv("STATE_DIRECTORY");
  if (state == nullptr || *state == '\0') return {};
  std::string dir(state);
  const std::size_t colon = dir.find(':');
  if (colon != std::string::npos) dir.resize(colon);
  return dir + "/runs";
}

}  // namespace

int cmd_serve(const config::Config& cfg, const ServeOptions& opt) {
  log_to_journal_under_systemd();
  ServiceOptions so;
  so.socket_path = opt.socket;
  so.out_dir = opt.out_dir.empty() ? default_out_dir() : opt.out_dir;
  if (so.out_dir.empty()) spdlog::info("no --out and no $STATE_DIRECTORY: runs keep no telemetry");
  Server server(cfg, so);
  return server.serve();
}

int cmd_status(const ClientOptions& opt) {
  try {
    std::cout << client_request(opt.socket, opt.json ? "status" : "status text") << "\n";
  } catch (const NoDaemonError& e) {
    std::fprintf(stderr, "flexctl status: %s\n", e.what());
    return kExitUsage;
  }
  return kExitOk;
}

int cmd_stop(const ClientOptions& opt) {
  std::string answer;
  try {
    answer = client_request(opt.socket, "stop");
  } catch (const NoDaemonError& e) {
    std::fprintf(stderr, "flexctl stop: %s\n", e.what());
    return kExitUsage;
  }
  std::cout << answer << "\n";
  if (answer.rfind("error", 0) == 0) return kExitInternal;
  // The loop ends after its current sample; wait for the service to have zeroed the outputs.
  constexpr auto kPoll = std::chrono::milliseconds(50);
  constexpr int kPolls = 100;
  for (int i = 0; answer == "ok stopping" && i < kPolls; ++i) {
    const std::string s = client_request(opt.socket, "status text");
    if (s.rfind("ok running", 0) != 0) {
      std::cout << s << "\n";
      return kExitOk;
    }
    std::this_thread::sleep_for(kPoll);
  }
  if (answer == "ok stopping") {
    std::fprintf(stderr, "flexctl stop: the run has not ended after 5 s\n");
    return kExitInternal;
  }
  return kExitOk;
}

}  // namespace flexctl::app
