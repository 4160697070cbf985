#include <signal.h>
#include <spdlog/spdlog.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <memory>
#include <optional>
#include <string>
#include <thread>

#include "flexctl/app/client.hpp"
#include "flexctl/app/commands.hpp"
#include "flexctl/app/json.hpp"
#include "flexctl/app/run_dir.hpp"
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

/// systemd's StateDirectory= (its first entry), when set.
std::string state_directory() {
  const char* state = std::getenv("STATE_DIRECTORY");
  if (state == nullptr || *state == '\0') return {};
  std::string dir(state);
  const std::size_t colon = dir.find(':');
  if (colon != std::string::npos) dir.resize(colon);
  return dir;
}

std::string client_socket(const ClientOptions& opt) {
  return socket_path_from(opt.socket, kDefaultSocketPath);
}

/// What a client prints when the service refuses, and the exit code: every refusal is the
/// user's to mend (2).
int refused(const char* command, const ServiceError& e) {
  std::fprintf(stderr, "flexctl %s: the service refused: %s (%s)\n", command, e.what(),
               e.code().c_str());
  return kExitUsage;
}

}  // namespace

int cmd_serve(const config::Config& cfg, const ServeOptions& opt) {
  log_to_journal_under_systemd();
  ServiceOptions so;
  so.socket_path = opt.socket;
  so.state_dir = opt.state_dir.empty() ? state_directory() : opt.state_dir;
  if (so.state_dir.empty()) {
    throw std::invalid_argument(
        "serve needs a state directory for its runs and models: --state-dir DIR, or run it "
        "under systemd (StateDirectory= sets $STATE_DIRECTORY)");
  }
  check_writable_dir(so.state_dir, "--state-dir");
  Server server(cfg, so);
  return server.serve();
}

int cmd_status(const ClientOptions& opt) {
  const std::string socket = client_socket(opt);
  try {
    const JsonValue v = service_request(socket, R"({"cmd":"status","text":true})");
    if (opt.json) {
      std::cout << client_request(socket, R"({"cmd":"status"})") << "\n";
    } else {
      std::cout << v.find("text")->as_string() << "\n";
    }
  } catch (const NoDaemonError& e) {
    std::fprintf(stderr, "flexctl status: %s\n", e.what());
    return kExitUsage;
  } catch (const ServiceError& e) {
    return refused("status", e);
  }
  return kExitOk;
}

int cmd_setpoint(const ClientOptions& opt) {
  const std::string socket = client_socket(opt);
  JsonWriter req;
  req.begin_object().key("cmd").value("setpoint").key("deg").value(opt.setpoint_deg).end_object();
  try {
    const JsonValue v = service_request(socket, req.str());
    if (opt.json) {
      JsonWriter j;
      write_json_value(j, v);
      std::cout << j.str() << "\n";
    } else {
      std::printf("setpoint %g deg from the next sample\n", opt.setpoint_deg);
    }
  } catch (const NoDaemonError& e) {
    std::fprintf(stderr, "flexctl setpoint: %s\n", e.what());
    return kExitUsage;
  } catch (const ServiceError& e) {
    return refused("setpoint", e);
  }
  return kExitOk;
}

namespace {

/// The socket cannot be used (no answer, a lost connection): SIGUSR1 to the pid in the service's
/// pid file stops its job all the same (docs/protocol.md, "Stop always gets through").
int stop_by_signal(const std::string& socket, const std::string& why) {
  const std::optional<int> pid = service_pid(socket);
  if (!pid) {
    std::fprintf(stderr, "flexctl stop: %s, and no pid file of a live service beside %s\n",
                 why.c_str(), socket.c_str());
    return kExitUsage;
  }
  if (::kill(*pid, SIGUSR1) != 0) {
    std::fprintf(stderr, "flexctl stop: %s, and SIGUSR1 to the service (pid %d) failed: %s\n",
                 why.c_str(), *pid, std::strerror(errno));
    return kExitUsage;
  }
  std::printf("stop sent to the service (pid %d) by SIGUSR1: %s\n", *pid, why.c_str());
  return kExitOk;
}

}  // namespace

int cmd_stop(const ClientOptions& opt) {
  const std::string socket = client_socket(opt);
  JsonValue answer;
  try {
    answer = service_request(socket, R"({"cmd":"stop"})", std::chrono::milliseconds(1000));
  } catch (const NoDaemonError& e) {
    std::fprintf(stderr, "flexctl stop: %s\n", e.what());
    return kExitUsage;
  } catch (const ServiceError& e) {
    return refused("stop", e);
  } catch (const std::runtime_error& e) {
    return stop_by_signal(socket, e.what());
  }
  const JsonValue* stopping = answer.find("stopping");
  if (stopping == nullptr || !stopping->as_bool()) {
    std::puts("idle: no job to stop");
    return kExitOk;
  }
  // The loop ends after its current sample; wait for the service to have zeroed the outputs.
  constexpr auto kPoll = std::chrono::milliseconds(50);
  constexpr int kPolls = 100;
  for (int i = 0; i < kPolls; ++i) {
    const JsonValue s = service_request(socket, R"({"cmd":"status","text":true})");
    const JsonValue* state = s.find("state");
    if (state != nullptr && state->is_string() && state->as_string() != "running" &&
        state->as_string() != "stopping") {
      std::cout << s.find("text")->as_string() << "\n";
      return kExitOk;
    }
    std::this_thread::sleep_for(kPoll);
  }
  std::fprintf(stderr, "flexctl stop: the job has not ended after 5 s\n");
  return kExitInternal;
}

}  // namespace flexctl::app
