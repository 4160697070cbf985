#include "flexctl/app/systemd.hpp"

#include <dlfcn.h>
#include <spdlog/details/log_msg.h>
#include <spdlog/sinks/base_sink.h>
#include <syslog.h>
#include <systemd/sd-daemon.h>
#include <systemd/sd-journal.h>

#include <algorithm>
#include <array>
#include <climits>
#include <cstdlib>
#include <mutex>
#include <stdexcept>

namespace flexctl::app::systemd {

namespace {

// Declared by the headers, so a signature that differs from the library's cannot compile;
// nothing here links against libsystemd.
using NotifyFn = decltype(&sd_notify);
using WatchdogFn = decltype(&sd_watchdog_enabled);
using JournalSendFn = decltype(&sd_journal_send);

struct Library {
  NotifyFn notify = nullptr;
  WatchdogFn watchdog_enabled = nullptr;
  JournalSendFn journal_send = nullptr;
  std::string error;
};

const Library& library() {
  static const Library lib = [] {
    Library l;
    // Never closed: the service uses it until exit.
    void* h = dlopen("libsystemd.so.0", RTLD_NOW | RTLD_LOCAL);
    if (h == nullptr) {
      const char* e = dlerror();
      l.error = e != nullptr ? e : "dlopen(libsystemd.so.0) failed";
      return l;
    }
    const auto sym = [&](const char* name) -> void* {
      void* p = dlsym(h, name);
      if (p == nullptr && l.error.empty()) l.error = std::string("libsystemd.so.0 has no ") + name;
      return p;
    };
    l.notify = reinterpret_cast<NotifyFn>(sym("sd_notify"));
    l.watchdog_enabled = reinterpret_cast<WatchdogFn>(sym("sd_watchdog_enabled"));
    l.journal_send = reinterpret_cast<JournalSendFn>(sym("sd_journal_send"));
    if (!l.error.empty()) l = Library{{}, {}, {}, l.error};
    return l;
  }();
  return lib;
}

class JournalSink final : public spdlog::sinks::base_sink<std::mutex> {
 public:
  JournalSink(JournalSendFn send, std::string ident) : send_(send), ident_(std::move(ident)) {}

 protected:
  void sink_it_(const spdlog::details::log_msg& msg) override {
    const auto length = static_cast<int>(std::min<std::size_t>(msg.payload.size(), INT_MAX));
    const auto level = static_cast<std::size_t>(msg.level);
    const int priority = level < kPriority.size() ? kPriority[level] : LOG_INFO;
    // A journal that cannot take a record is not a reason to stop the service: the message is
    // lost, as it would be with spdlog's own sink behind its error handler.
    (void)send_("MESSAGE=%.*s", length, msg.payload.data(), "PRIORITY=%d", priority,
                "SYSLOG_IDENTIFIER=%s", ident_.c_str(), nullptr);
  }
  void flush_() override {}

 private:
  // spdlog trace, debug, info, warn, err, critical, off.
  static constexpr std::array<int, 7> kPriority{LOG_DEBUG, LOG_DEBUG, LOG_INFO, LOG_WARNING,
                                                LOG_ERR,   LOG_CRIT,  LOG_INFO};
  JournalSendFn send_;
  std::string ident_;
};

}  // namespace

bool available() noexcept {
  try {
    return library().error.empty();
  } catch (...) {
    return false;
  }
}

std::string load_error() { return library().error; }

bool notify(const std::string& state) noexcept {
  if (!available()) return false;
  return library().notify(0, state.c_str()) > 0;
}

std::uint64_t watchdog_usec() noexcept {
  if (!available()) return 0;
  std::uint64_t usec = 0;
  return library().watchdog_enabled(0, &usec) > 0 ? usec : 0;
}

std::shared_ptr<spdlog::sinks::sink> journal_sink(std::string ident) {
  if (!available()) {
    throw std::runtime_error("cannot log to the journal: " + load_error());
  }
  return std::make_shared<JournalSink>(library().journal_send, std::move(ident));
}

}  // namespace flexctl::app::systemd
