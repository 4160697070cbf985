#include "flexctl/app/client_job.hpp"

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <stdexcept>
#include <thread>

#include "flexctl/app/client.hpp"
#include "flexctl/app/progress.hpp"
#include "flexctl/runtime/signals.hpp"

namespace flexctl::app {

namespace {

constexpr auto kPollPeriod = std::chrono::milliseconds(200);

/// The job's id in a `{"ok":true,"job":{"id":...}}` answer.
std::uint64_t job_id(const JsonValue& answer) {
  const JsonValue* job = answer.find("job");
  const JsonValue* id = job != nullptr ? job->find("id") : nullptr;
  if (id == nullptr || !id->is_number()) {
    throw std::runtime_error("the service's answer names no job id");
  }
  return static_cast<std::uint64_t>(id->as_number());
}

/// Installs the stop-signal handlers for the time the client follows a job.
class StopSignals {
 public:
  StopSignals() { runtime::install_stop_signals(); }
  ~StopSignals() { runtime::uninstall_stop_signals(); }
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;
};

}  // namespace

JsonValue run_served_job(const std::filesystem::path& socket, const std::string& request) {
  const JsonValue started = service_request(socket, request);
  const std::uint64_t id = job_id(started);
  const bool tty = isatty(STDERR_FILENO) == 1;
  const StopSignals signals;
  bool stop_sent = false;
  for (;;) {
    if (!stop_sent && runtime::stop_signal_received() != 0) {
      // The user ends the job as a local run ends: through its 0 V stop sample.
      (void)service_request(socket, R"({"cmd":"stop"})");
      stop_sent = true;
    }
    const JsonValue status = service_request(socket, R"({"cmd":"status"})");
    const JsonValue* last = status.find("last_run");
    const JsonValue* last_id = last != nullptr ? last->find("id") : nullptr;
    if (last_id != nullptr && last_id->is_number()) {
      const auto ended = static_cast<std::uint64_t>(last_id->as_number());
      if (ended == id) {
        if (tty) std::fputs(clear_progress(), stderr);
        return *last;
      }
      if (ended > id) {
        throw std::runtime_error(
            "the job ended and a later one ended too before its report was read; its data is "
            "in the service's run directory " +
            started.find("job")->find("run_dir")->as_string());
      }
    }
    if (tty) {
      const JsonValue* job = status.find("job");
      if (job != nullptr && job->find("progress") != nullptr) {
        std::fputs(format_progress(progress_of(*job)).c_str(), stderr);
      }
    }
    std::this_thread::sleep_for(kPollPeriod);
  }
}

}  // namespace flexctl::app
