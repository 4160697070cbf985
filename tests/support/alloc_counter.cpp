#include "support/alloc_counter.hpp"

#include <cerrno>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <memory>

namespace {

// Plain TLS (no constructor): safe to touch from inside malloc, before main, on any thread.
thread_local bool t_armed = false;
thread_local std::uint64_t t_count = 0;

inline void note_allocation() noexcept {
  if (t_armed) ++t_count;
}

}  // namespace

// ASan and TSan bring their own allocator, which a malloc of ours would fight.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define FLEXCTL_ALLOC_COUNTER_SANITIZER 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define FLEXCTL_ALLOC_COUNTER_SANITIZER 1
#endif
#endif

#if defined(FLEXCTL_ALLOC_COUNTER_SANITIZER)
// Declared here: GCC does not ship <sanitizer/allocator_interface.h>; the symbol is in the
// ASan and TSan runtimes of both GCC and Clang.
extern "C" int __sanitizer_install_malloc_and_free_hooks(void (*malloc_hook)(const volatile void*,
                                                                             std::size_t),
                                                         void (*free_hook)(const volatile void*));

namespace {
void asan_malloc_hook(const volatile void*, std::size_t) { note_allocation(); }
void asan_free_hook(const volatile void*) {}
[[maybe_unused]] const int kHooksInstalled =
    __sanitizer_install_malloc_and_free_hooks(asan_malloc_hook, asan_free_hook);
}  // namespace

#else

extern "C" {
void* __libc_malloc(std::size_t size);
void* __libc_calloc(std::size_t n, std::size_t size);
void* __libc_realloc(void* p, std::size_t size);
void* __libc_memalign(std::size_t alignment, std::size_t size);

void* malloc(std::size_t size) noexcept {
  note_allocation();
  return __libc_malloc(size);
}
void* calloc(std::size_t n, std::size_t size) noexcept {
  note_allocation();
  return __libc_calloc(n, size);
}
void* realloc(void* p, std::size_t size) noexcept {
  note_allocation();
  return __libc_realloc(p, size);
}
void* aligned_alloc(std::size_t alignment, std::size_t size) noexcept {
  note_allocation();
  return __libc_memalign(alignment, size);
}
void* memalign(std::size_t alignment, std::size_t size) noexcept {
  note_allocation();
  return __libc_memalign(alignment, size);
}
int posix_memalign(void** out, std::size_t alignment, std::size_t size) noexcept {
  if (alignment % sizeof(void*) != 0 || (alignment & (alignment - 1)) != 0) return EINVAL;
  note_allocation();
  void* p = __libc_memalign(alignment, size);
  if (p == nullptr) return ENOMEM;
  *out = p;
  return 0;
}
}  // extern "C"

#endif

namespace flexctl::test {

AllocationCounter::AllocationCounter() noexcept : start_(t_count), was_armed_(t_armed) {
  t_armed = true;
}

AllocationCounter::~AllocationCounter() { t_armed = was_armed_; }

std::uint64_t AllocationCounter::count() const noexcept { return t_count - start_; }

void AllocationCounter::reset() noexcept { start_ = t_count; }

bool allocation_counter_works() {
  const AllocationCounter counter;
  // Through operator new (libstdc++ -> malloc) and through malloc itself; volatile pointers so
  // the compiler cannot elide the pair.
  auto* volatile p = new int(7);
  delete p;
  void* volatile q = std::malloc(32);
  std::free(q);
  return counter.count() >= 2;
}

}  // namespace flexctl::test
