#pragma once

/// @file
/// Heap-allocation counter for allocation-contract tests (Drake's LimitMalloc idea).
///
/// Link `tests/support/alloc_counter.cpp` into the test executable. It replaces `malloc`,
/// `calloc`, `realloc`, `aligned_alloc`, `posix_memalign` and `memalign` with wrappers that
/// forward to glibc's `__libc_*` entry points, so every allocation is seen: C++ `operator new`
/// (libstdc++ calls malloc), Eigen, the C library. Under AddressSanitizer or ThreadSanitizer the
/// replacement would fight the sanitizer's allocator, so the sanitizer's malloc hook is used
/// instead.
///
/// Counting is per thread: only allocations made by the thread that armed the counter count,
/// so writer or logger threads of the code under test do not spoil a real-time-thread check.

#include <cstdint>
#include <optional>

namespace flexctl::test {

/// RAII: counts this thread's allocations from construction until destruction.
class AllocationCounter {
 public:
  AllocationCounter() noexcept;
  ~AllocationCounter();
  AllocationCounter(const AllocationCounter&) = delete;
  AllocationCounter& operator=(const AllocationCounter&) = delete;

  /// Allocations on this thread since construction (or the last reset()).
  [[nodiscard]] std::uint64_t count() const noexcept;
  void reset() noexcept;

 private:
  std::uint64_t start_;
  bool was_armed_;
};

/// Positive control: true if an allocation made while armed is really counted (a test that
/// relies on a counter reading 0 must also check that the counter can read non-zero).
[[nodiscard]] bool allocation_counter_works();

/// A counter armed on the loop thread for exactly the cycles: pass `begin_count` and
/// `end_count` as the loop's before/after-cycles hooks with this as their context.
struct LoopThreadCount {
  std::optional<AllocationCounter> counter;
  std::uint64_t allocations = ~std::uint64_t{0};  ///< set by end_count
};

inline void begin_count(void* ctx) { static_cast<LoopThreadCount*>(ctx)->counter.emplace(); }
inline void end_count(void* ctx) {
  auto* c = static_cast<LoopThreadCount*>(ctx);
  c->allocations = c->counter->count();
  c->counter.reset();
}

}  // namespace flexctl::test
