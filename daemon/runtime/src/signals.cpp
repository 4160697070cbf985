#include "flexctl/runtime/signals.hpp"

#include <pthread.h>

#include <atomic>
#include <mutex>

namespace flexctl::runtime {

namespace {

// The only thing the handlers do: one lock-free store (async-signal-safe).
static_assert(std::atomic<int>::is_always_lock_free);
std::atomic<int> g_stop_signal{0};

extern "C" void on_stop_signal(int sig) { g_stop_signal.store(sig, std::memory_order_relaxed); }

// Handlers are process-wide; loops that overlap share one installation.
std::mutex g_signal_mutex;
int g_signal_users = 0;
struct sigaction g_old_int {};
struct sigaction g_old_term {};

}  // namespace

sigset_t stop_signal_set() noexcept {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  return set;
}

void block_stop_signals() noexcept {
  const sigset_t set = stop_signal_set();
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
}

void install_stop_signals() {
  const std::lock_guard lock(g_signal_mutex);
  if (g_signal_users++ > 0) return;
  g_stop_signal.store(0, std::memory_order_relaxed);
  struct sigaction sa {};
  sa.sa_handler = on_stop_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;  // the writer's and the caller's I/O resume after the handler
  sigaction(SIGINT, &sa, &g_old_int);
  sigaction(SIGTERM, &sa, &g_old_term);
}

void uninstall_stop_signals() noexcept {
  const std::lock_guard lock(g_signal_mutex);
  if (--g_signal_users > 0) return;
  sigaction(SIGINT, &g_old_int, nullptr);
  sigaction(SIGTERM, &g_old_term, nullptr);
}

int stop_signal_received() noexcept { return g_stop_signal.load(std::memory_order_relaxed); }

}  // namespace flexctl::runtime
