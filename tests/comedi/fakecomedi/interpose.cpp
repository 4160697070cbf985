// libc interposers of the fake Comedi device and the test hooks of fakecomedi.h.
//
// Every descriptor opened on a configured node is a reopen of one memfd per node (so flock()
// and fstat() behave like one device file), tracked with the open file it belongs to (so dup()ed
// descriptors share COMEDI_LOCKs, and locks go away with the last close, as in the kernel).
// fcntl(F_DUPFD) copies are not tracked (they behave as a plain memfd: ioctl gives ENOTTY);
// raw syscalls, io_uring and static executables bypass the fake altogether.
// Rules that keep this working inside any process (docs/comedi-fake.md, 'Rules inside the
// process'):
// - no static constructors and no iostreams: open() can run before any constructor; the state is
//   created on first use under one pthread mutex that is constant-initialised;
// - libc is reached through dlsym(RTLD_NEXT) on first use; the interposers have default
//   visibility and no symbol versions, so versioned references (fstat@GLIBC_2.33) bind to them;
// - the ioctl request is compared as 32 bits (libcomedi passes it through an int);
// - nothing is allocated on the ioctl path.

#undef _FORTIFY_SOURCE

#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <pthread.h>
#include <stdarg.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <unistd.h>

#include <atomic>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <new>

#include "fake_device.hpp"

#define FAKECOMEDI_EXPORT extern "C" __attribute__((visibility("default")))

namespace fakecomedi {
namespace {

constexpr unsigned kMaxDevices = 4;
constexpr unsigned kMaxFiles = 64;
constexpr unsigned kMaxFds = 128;
constexpr unsigned kComediMajor = 98;

struct OpenFile {
  int id = 0;  // 0: free slot
  unsigned device = 0;
  int refs = 0;
};

struct FdEntry {
  int fd = -1;
  unsigned file = 0;  // index into State::files
};

struct State {
  Device devices[kMaxDevices];
  unsigned n_devices = 0;
  OpenFile files[kMaxFiles];
  FdEntry fds[kMaxFds];
  int next_file_id = 1;
};

pthread_mutex_t g_mutex = PTHREAD_MUTEX_INITIALIZER;
State* g_state = nullptr;
// Fast path: while no fake descriptor exists, ioctl/close/fstat on other descriptors skip the
// mutex entirely.
std::atomic<int> g_fake_fds{0};

class Lock {
 public:
  Lock() noexcept { pthread_mutex_lock(&g_mutex); }
  ~Lock() { pthread_mutex_unlock(&g_mutex); }
  Lock(const Lock&) = delete;
  Lock& operator=(const Lock&) = delete;
};

// ---------------------------------------------------------------------------------------------
// libc through RTLD_NEXT.

template <typename Fn>
Fn next(const char* name) noexcept {
  void* sym = dlsym(RTLD_NEXT, name);
  if (sym == nullptr) {
    std::fprintf(stderr, "fakecomedi: dlsym(RTLD_NEXT, %s) failed\n", name);
    std::abort();
  }
  return reinterpret_cast<Fn>(sym);
}

#define FAKECOMEDI_REAL(name, type)              \
  type real_##name() noexcept {                  \
    static std::atomic<type> fn{nullptr};        \
    type f = fn.load(std::memory_order_acquire); \
    if (f == nullptr) {                          \
      f = next<type>(#name);                     \
      fn.store(f, std::memory_order_release);    \
    }                                            \
    return f;                                    \
  }

using OpenFn = int (*)(const char*, int, ...);
using OpenatFn = int (*)(int, const char*, int, ...);
using Open2Fn = int (*)(const char*, int);
using CloseFn = int (*)(int);
using IoctlFn = int (*)(int, unsigned long, ...);
using FstatFn = int (*)(int, struct stat*);
using Fstat64Fn = int (*)(int, struct stat64*);
using FxstatFn = int (*)(int, int, struct stat*);
using Fxstat64Fn = int (*)(int, int, struct stat64*);
using StatFn = int (*)(const char*, struct stat*);
using Stat64Fn = int (*)(const char*, struct stat64*);
using XstatFn = int (*)(int, const char*, struct stat*);
using FstatatFn = int (*)(int, const char*, struct stat*, int);
using Fstatat64Fn = int (*)(int, const char*, struct stat64*, int);
using AccessFn = int (*)(const char*, int);
using DupFn = int (*)(int);
using Dup2Fn = int (*)(int, int);
using Dup3Fn = int (*)(int, int, int);
using CloseRangeFn = int (*)(unsigned, unsigned, int);

FAKECOMEDI_REAL(open, OpenFn)
FAKECOMEDI_REAL(open64, OpenFn)
FAKECOMEDI_REAL(openat, OpenatFn)
FAKECOMEDI_REAL(openat64, OpenatFn)
FAKECOMEDI_REAL(__open_2, Open2Fn)
FAKECOMEDI_REAL(__open64_2, Open2Fn)
FAKECOMEDI_REAL(close, CloseFn)
FAKECOMEDI_REAL(ioctl, IoctlFn)
FAKECOMEDI_REAL(fstat, FstatFn)
FAKECOMEDI_REAL(fstat64, Fstat64Fn)
FAKECOMEDI_REAL(__fxstat, FxstatFn)
FAKECOMEDI_REAL(__fxstat64, Fxstat64Fn)
FAKECOMEDI_REAL(stat, StatFn)
FAKECOMEDI_REAL(stat64, Stat64Fn)
FAKECOMEDI_REAL(lstat, StatFn)
FAKECOMEDI_REAL(lstat64, Stat64Fn)
FAKECOMEDI_REAL(__xstat, XstatFn)
FAKECOMEDI_REAL(__lxstat, XstatFn)
FAKECOMEDI_REAL(fstatat, FstatatFn)
FAKECOMEDI_REAL(fstatat64, Fstatat64Fn)
FAKECOMEDI_REAL(access, AccessFn)
FAKECOMEDI_REAL(dup, DupFn)
FAKECOMEDI_REAL(dup2, Dup2Fn)
FAKECOMEDI_REAL(dup3, Dup3Fn)
FAKECOMEDI_REAL(close_range, CloseRangeFn)

// ---------------------------------------------------------------------------------------------
// Configuration from the environment. A malformed variable aborts: a test must not silently run
// on a board or with faults it did not ask for.

[[noreturn]] void bad_env(const char* name, const char* value, const char* why) noexcept {
  std::fprintf(stderr, "fakecomedi: %s=\"%s\": %s\n", name, value, why);
  std::abort();
}

bool parse_double(const char* s, double& out) noexcept {
  char* end = nullptr;
  errno = 0;
  out = std::strtod(s, &end);
  return end != s && *end == '\0' && errno == 0 && std::isfinite(out);
}

bool parse_ulong(const char* s, unsigned long& out) noexcept {
  if (*s == '\0' || *s == '-') return false;
  char* end = nullptr;
  errno = 0;
  out = std::strtoul(s, &end, 10);
  return *end == '\0' && errno == 0;
}

struct ErrnoName {
  const char* name;
  int value;
};
constexpr ErrnoName kErrnoNames[] = {
    {"EIO", EIO},       {"ETIMEDOUT", ETIMEDOUT}, {"EBUSY", EBUSY},   {"EINVAL", EINVAL},
    {"EAGAIN", EAGAIN}, {"EFAULT", EFAULT},       {"ENODEV", ENODEV}, {"EINTR", EINTR},
    {"EPERM", EPERM},   {"ENOMEM", ENOMEM}};

int parse_errno(const char* s) noexcept {
  for (const ErrnoName& e : kErrnoNames) {
    if (std::strcmp(e.name, s) == 0) return e.value;
  }
  unsigned long v = 0;
  if (parse_ulong(s, v) && v > 0 && v < 4096) return static_cast<int>(v);
  return 0;
}

Wiring parse_wiring(const char* s, bool& ok) noexcept {
  ok = true;
  if (std::strcmp(s, "beam") == 0) return Wiring::kBeam;
  if (std::strcmp(s, "loopback") == 0) return Wiring::kLoopback;
  if (std::strcmp(s, "none") == 0) return Wiring::kNone;
  ok = false;
  return Wiring::kNone;
}

// Splits `value` at `seps` into a scratch buffer; calls fn(token) for each non-empty token.
template <typename Fn>
void for_each_token(const char* value, const char* seps, Fn fn) noexcept {
  char buf[1024];
  std::snprintf(buf, sizeof(buf), "%s", value);
  char* save = nullptr;
  for (char* tok = strtok_r(buf, seps, &save); tok != nullptr;
       tok = strtok_r(nullptr, seps, &save)) {
    fn(tok);
  }
}

// FAKECOMEDI_INJECT=read:EIO:after=100[:count=3|:count=forever], ...
void apply_inject_env(Device& d, const char* value) noexcept {
  for_each_token(value, ",", [&](char* item) {
    char* save = nullptr;
    const char* kind = strtok_r(item, ":", &save);
    const char* err = strtok_r(nullptr, ":", &save);
    int io = -1;
    if (kind != nullptr && std::strcmp(kind, "read") == 0) io = FAKECOMEDI_READ;
    if (kind != nullptr && std::strcmp(kind, "write") == 0) io = FAKECOMEDI_WRITE;
    if (io < 0) bad_env("FAKECOMEDI_INJECT", value, "kind must be read or write");
    const int e = err != nullptr ? parse_errno(err) : 0;
    if (e <= 0) bad_env("FAKECOMEDI_INJECT", value, "unknown errno");
    Injection inj;
    inj.err = e;
    inj.count = 1;
    for (char* opt = strtok_r(nullptr, ":", &save); opt != nullptr;
         opt = strtok_r(nullptr, ":", &save)) {
      if (std::strncmp(opt, "after=", 6) == 0 && parse_ulong(opt + 6, inj.after)) continue;
      if (std::strcmp(opt, "count=forever") == 0) {
        inj.count = FAKECOMEDI_FOREVER;
        continue;
      }
      if (std::strncmp(opt, "count=", 6) == 0 && parse_ulong(opt + 6, inj.count)) continue;
      bad_env("FAKECOMEDI_INJECT", value, "options are after=N and count=N|forever");
    }
    d.inject[io] = inj;
  });
}

// FAKECOMEDI_AI=0=1.25,3=-0.5
void apply_ai_env(Device& d, const char* value) noexcept {
  for_each_token(value, ",", [&](char* item) {
    char* eq = std::strchr(item, '=');
    if (eq == nullptr) bad_env("FAKECOMEDI_AI", value, "expected channel=volts");
    *eq = '\0';
    unsigned long ch = 0;
    double v = 0.0;
    if (!parse_ulong(item, ch) || !parse_double(eq + 1, v) ||
        ch >= d.board->subdevices[d.board->ai].n_chan) {
      bad_env("FAKECOMEDI_AI", value, "expected channel=volts with a channel of the board");
    }
    d.pinned[ch] = true;
    d.pinned_v[ch] = v;
  });
}

// FAKECOMEDI_AO_CODES=0=52000,1=9000: the codes the AO channels hold at power-up, as a previous
// process that died without zeroing them would leave them.
void apply_ao_codes_env(Device& d, const char* value) noexcept {
  const SubdeviceSpec& ao = d.board->subdevices[d.board->ao];
  for_each_token(value, ",", [&](char* item) {
    char* eq = std::strchr(item, '=');
    if (eq == nullptr) bad_env("FAKECOMEDI_AO_CODES", value, "expected channel=code");
    *eq = '\0';
    unsigned long ch = 0;
    unsigned long code = 0;
    if (!parse_ulong(item, ch) || !parse_ulong(eq + 1, code) || ch >= ao.n_chan ||
        ch >= kMaxAoChannels || code > ao.maxdata) {
      bad_env("FAKECOMEDI_AO_CODES", value, "expected channel=code with an AO channel and code");
    }
    d.values[d.board->ao][ch] = static_cast<std::uint32_t>(code);
  });
}

// The board and options of the environment, or `board_override` / `wiring_override`.
void configure(Device& d, const BoardProfile* board_override,
               const Wiring* wiring_override) noexcept {
  const BoardProfile* board = board_override;
  if (board == nullptr) {
    const char* name = std::getenv("FAKECOMEDI_BOARD");
    board = find_board(name != nullptr && *name != '\0' ? name : "comedi_test");
    if (board == nullptr) bad_env("FAKECOMEDI_BOARD", name, "boards are comedi_test and ni-6221");
  }
  Wiring wiring = board->default_wiring;
  if (wiring_override != nullptr) {
    wiring = *wiring_override;
  } else if (const char* w = std::getenv("FAKECOMEDI_PLANT"); w != nullptr && *w != '\0') {
    bool ok = false;
    wiring = parse_wiring(w, ok);
    if (!ok) bad_env("FAKECOMEDI_PLANT", w, "wirings are beam, loopback and none");
  }
  reset_device(d, *board, wiring);
  if (const char* s = std::getenv("FAKECOMEDI_STEP_MS"); s != nullptr && *s != '\0') {
    if (!parse_double(s, d.step_ms) || d.step_ms <= 0.0) {
      bad_env("FAKECOMEDI_STEP_MS", s, "expected a step > 0 in ms");
    }
  }
  if (const char* s = std::getenv("FAKECOMEDI_LATENCY_US"); s != nullptr && *s != '\0') {
    double us = 0.0;
    if (!parse_double(s, us) || us < 0.0 || us > 1e7) {
      bad_env("FAKECOMEDI_LATENCY_US", s, "expected a latency in 0..1e7 us");
    }
    d.latency_ns = std::lround(us * 1e3);
  }
  if (const char* s = std::getenv("FAKECOMEDI_INJECT"); s != nullptr && *s != '\0') {
    apply_inject_env(d, s);
  }
  if (const char* s = std::getenv("FAKECOMEDI_AI"); s != nullptr && *s != '\0') apply_ai_env(d, s);
  if (const char* s = std::getenv("FAKECOMEDI_AO_CODES"); s != nullptr && *s != '\0') {
    apply_ao_codes_env(d, s);
  }
  const char* tr = std::getenv("FAKECOMEDI_TRACE");
  d.trace = tr != nullptr && std::strcmp(tr, "1") == 0;
}

unsigned minor_of(const char* path, unsigned index) noexcept {
  const std::size_t n = std::strlen(path);
  std::size_t i = n;
  while (i > 0 && std::isdigit(static_cast<unsigned char>(path[i - 1])) != 0) --i;
  if (i == n) return index;
  return static_cast<unsigned>(std::strtoul(path + i, nullptr, 10));
}

State* state() noexcept {
  if (g_state != nullptr) return g_state;
  auto* st = new (std::nothrow) State();
  if (st == nullptr) return nullptr;
  const char* paths = std::getenv("FAKECOMEDI_PATHS");
  if (paths == nullptr || *paths == '\0') paths = "/dev/comedi0";
  for_each_token(paths, ":,", [&](char* p) {
    if (st->n_devices == kMaxDevices) bad_env("FAKECOMEDI_PATHS", paths, "at most 4 nodes");
    if (p[0] != '/' || std::strlen(p) >= sizeof(Device::path)) {
      bad_env("FAKECOMEDI_PATHS", paths, "nodes must be absolute paths");
    }
    Device& d = st->devices[st->n_devices];
    std::snprintf(d.path, sizeof(d.path), "%s", p);
    d.minor = minor_of(p, st->n_devices);
    ++st->n_devices;
  });
  for (unsigned i = 0; i < st->n_devices; ++i) configure(st->devices[i], nullptr, nullptr);
  g_state = st;
  return st;
}

int device_of_path(const State& st, const char* path) noexcept {
  if (path == nullptr) return -1;
  for (unsigned i = 0; i < st.n_devices; ++i) {
    if (std::strcmp(st.devices[i].path, path) == 0) return static_cast<int>(i);
  }
  return -1;
}

FdEntry* find_fd(State& st, int fd) noexcept {
  if (fd < 0) return nullptr;
  for (FdEntry& e : st.fds) {
    if (e.fd == fd) return &e;
  }
  return nullptr;
}

bool any_open(const State& st) noexcept {
  for (const OpenFile& f : st.files) {
    if (f.id != 0) return true;
  }
  return false;
}

bool track_fd(State& st, int fd, unsigned file) noexcept {
  for (FdEntry& e : st.fds) {
    if (e.fd < 0) {
      e.fd = fd;
      e.file = file;
      st.files[file].refs += 1;
      g_fake_fds.fetch_add(1, std::memory_order_relaxed);
      return true;
    }
  }
  return false;
}

void untrack_fd(State& st, FdEntry& e) noexcept {
  OpenFile& f = st.files[e.file];
  e.fd = -1;
  g_fake_fds.fetch_sub(1, std::memory_order_relaxed);
  if (--f.refs > 0) return;
  Device& d = st.devices[f.device];
  release_file(d, f.id);
  d.counters.closes += 1;
  f = OpenFile{};
  // Out-of-process tests read the AO pins as the last close left them: whatever way the daemon
  // exits, the board must be left at 0 V.
  if (const char* log = std::getenv("FAKECOMEDI_AO_LOG"); log != nullptr && *log != '\0') {
    char line[96];
    const int n = std::snprintf(line, sizeof line, "close ao0=%.6f ao1=%.6f\n", ao_pin_volts(d, 0),
                                ao_pin_volts(d, 1));
    const int fd = real_open()(log, O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    if (fd >= 0 && n > 0) {
      if (::write(fd, line, static_cast<std::size_t>(n)) < 0) {
        std::fprintf(stderr, "fakecomedi: cannot write FAKECOMEDI_AO_LOG %s\n", log);
      }
      real_close()(fd);
    }
  }
}

// A memfd of the node, and a new open file description of it for this open().
int open_device(State& st, unsigned dev, int flags) noexcept {
  Device& d = st.devices[dev];
  if ((flags & O_CREAT) != 0 && (flags & O_EXCL) != 0) {
    errno = EEXIST;
    return -1;
  }
  if ((flags & O_DIRECTORY) != 0) {
    errno = ENOTDIR;
    return -1;
  }
  if (d.wiring == Wiring::kBeam && d.beam == nullptr) {
    d.beam = make_beam_link();
    if (d.beam == nullptr) {
      errno = EIO;
      return -1;
    }
  }
  if (d.root_fd < 0) {
    d.root_fd = memfd_create("fakecomedi", MFD_CLOEXEC);
    if (d.root_fd < 0) return -1;
  }
  char proc[64];
  std::snprintf(proc, sizeof(proc), "/proc/self/fd/%d", d.root_fd);
  const int fd = real_open()(proc, O_RDWR | (flags & (O_CLOEXEC | O_NONBLOCK)));
  if (fd < 0) return -1;
  // A number still in the table was closed behind the fake's back (fclose, closefrom): stale.
  if (FdEntry* stale = find_fd(st, fd); stale != nullptr) untrack_fd(st, *stale);
  unsigned slot = kMaxFiles;
  for (unsigned i = 0; i < kMaxFiles; ++i) {
    if (st.files[i].id == 0) {
      slot = i;
      break;
    }
  }
  if (slot == kMaxFiles) {
    real_close()(fd);
    errno = EMFILE;
    return -1;
  }
  st.files[slot] = OpenFile{st.next_file_id++, dev, 0};
  if (!track_fd(st, fd, slot)) {
    st.files[slot] = OpenFile{};
    real_close()(fd);
    errno = EMFILE;
    return -1;
  }
  d.counters.opens += 1;
  return fd;
}

// Returns -2 when `path` is not a fake node (the caller goes to libc).
int try_open(const char* path, int flags) noexcept {
  Lock lock;
  State* st = state();
  if (st == nullptr) return -2;
  const int dev = device_of_path(*st, path);
  if (dev < 0) return -2;
  return open_device(*st, static_cast<unsigned>(dev), flags);
}

int mode_arg(int flags, va_list ap) noexcept {
  if ((flags & O_CREAT) != 0 || (flags & O_TMPFILE) == O_TMPFILE) return va_arg(ap, int);
  return 0;
}

// A character device node: major 98, the node's minor.
void fill_node_stat(const Device& d, struct stat& st) noexcept {
  st.st_mode = S_IFCHR | 0660;
  st.st_rdev = makedev(kComediMajor, d.minor);
  st.st_size = 0;
  st.st_blocks = 0;
  st.st_nlink = 1;
}

template <typename StatT>
void copy_stat(const struct stat& in, StatT& out) noexcept {
  std::memset(&out, 0, sizeof(out));
  out.st_dev = in.st_dev;
  out.st_ino = in.st_ino;
  out.st_mode = in.st_mode;
  out.st_nlink = in.st_nlink;
  out.st_uid = in.st_uid;
  out.st_gid = in.st_gid;
  out.st_rdev = in.st_rdev;
  out.st_size = in.st_size;
  out.st_blksize = in.st_blksize;
  out.st_blocks = in.st_blocks;
  out.st_atim = in.st_atim;
  out.st_mtim = in.st_mtim;
  out.st_ctim = in.st_ctim;
}

// 1: `fd` is fake and *out was filled; 0: not fake; -1: error (errno).
int stat_fd(int fd, struct stat& out) noexcept {
  if (g_fake_fds.load(std::memory_order_relaxed) == 0) return 0;
  Lock lock;
  State* st = state();
  if (st == nullptr) return 0;
  FdEntry* e = find_fd(*st, fd);
  if (e == nullptr) return 0;
  if (real_fstat()(fd, &out) != 0) return -1;
  fill_node_stat(st->devices[st->files[e->file].device], out);
  return 1;
}

// 1: `path` is a fake node and *out was filled; 0: not fake; -1: error (errno).
int stat_path(const char* path, struct stat& out) noexcept {
  Lock lock;
  State* st = state();
  if (st == nullptr) return 0;
  const int dev = device_of_path(*st, path);
  if (dev < 0) return 0;
  Device& d = st->devices[dev];
  if (d.root_fd < 0) {
    d.root_fd = memfd_create("fakecomedi", MFD_CLOEXEC);
    if (d.root_fd < 0) return -1;
  }
  if (real_fstat()(d.root_fd, &out) != 0) return -1;
  fill_node_stat(d, out);
  return 1;
}

template <typename StatT>
int stat_fd_as(int fd, StatT* buf) noexcept {
  struct stat s {};
  const int r = stat_fd(fd, s);
  if (r == 1) copy_stat(s, *buf);
  return r;
}

template <typename StatT>
int stat_path_as(const char* path, StatT* buf) noexcept {
  struct stat s {};
  const int r = stat_path(path, s);
  if (r == 1) copy_stat(s, *buf);
  return r;
}

// `fd` was just made a duplicate of `oldfd` (or was closed implicitly by dup2/dup3).
void after_dup(int oldfd, int newfd) noexcept {
  if (g_fake_fds.load(std::memory_order_relaxed) == 0 || newfd < 0 || newfd == oldfd) return;
  Lock lock;
  State* st = state();
  if (st == nullptr) return;
  if (FdEntry* stale = find_fd(*st, newfd); stale != nullptr) untrack_fd(*st, *stale);
  for (unsigned i = 0; i < st->n_devices; ++i) {
    if (st->devices[i].root_fd == newfd) st->devices[i].root_fd = -1;
  }
  if (FdEntry* e = find_fd(*st, oldfd); e != nullptr) track_fd(*st, newfd, e->file);
}

Device* first_device(State*& st) noexcept {
  st = state();
  return st != nullptr && st->n_devices > 0 ? &st->devices[0] : nullptr;
}

}  // namespace
}  // namespace fakecomedi

using fakecomedi::Lock;

// -----------------------------------------------------------------------------------------------
// Interposers.

FAKECOMEDI_EXPORT int open(const char* path, int flags, ...) {
  va_list ap;
  va_start(ap, flags);
  const int mode = fakecomedi::mode_arg(flags, ap);
  va_end(ap);
  const int r = fakecomedi::try_open(path, flags);
  if (r != -2) return r;
  return fakecomedi::real_open()(path, flags, mode);
}

FAKECOMEDI_EXPORT int open64(const char* path, int flags, ...) {
  va_list ap;
  va_start(ap, flags);
  const int mode = fakecomedi::mode_arg(flags, ap);
  va_end(ap);
  const int r = fakecomedi::try_open(path, flags);
  if (r != -2) return r;
  return fakecomedi::real_open64()(path, flags, mode);
}

FAKECOMEDI_EXPORT int __open_2(const char* path, int flags) {
  const int r = fakecomedi::try_open(path, flags);
  if (r != -2) return r;
  return fakecomedi::real___open_2()(path, flags);
}

FAKECOMEDI_EXPORT int __open64_2(const char* path, int flags) {
  const int r = fakecomedi::try_open(path, flags);
  if (r != -2) return r;
  return fakecomedi::real___open64_2()(path, flags);
}

// Relative paths never name a fake node (nodes are configured as absolute paths).
FAKECOMEDI_EXPORT int openat(int dirfd, const char* path, int flags, ...) {
  va_list ap;
  va_start(ap, flags);
  const int mode = fakecomedi::mode_arg(flags, ap);
  va_end(ap);
  if (path[0] == '/') {
    const int r = fakecomedi::try_open(path, flags);
    if (r != -2) return r;
  }
  return fakecomedi::real_openat()(dirfd, path, flags, mode);
}

FAKECOMEDI_EXPORT int openat64(int dirfd, const char* path, int flags, ...) {
  va_list ap;
  va_start(ap, flags);
  const int mode = fakecomedi::mode_arg(flags, ap);
  va_end(ap);
  if (path[0] == '/') {
    const int r = fakecomedi::try_open(path, flags);
    if (r != -2) return r;
  }
  return fakecomedi::real_openat64()(dirfd, path, flags, mode);
}

FAKECOMEDI_EXPORT int close(int fd) {
  if (fakecomedi::g_fake_fds.load(std::memory_order_relaxed) != 0) {
    Lock lock;
    if (fakecomedi::State* st = fakecomedi::state(); st != nullptr) {
      if (fakecomedi::FdEntry* e = fakecomedi::find_fd(*st, fd); e != nullptr) {
        fakecomedi::untrack_fd(*st, *e);
      }
      // Someone closing every descriptor (a daemonising program) may take a node's memfd: the
      // next open() creates a new one.
      for (unsigned i = 0; i < st->n_devices; ++i) {
        if (st->devices[i].root_fd == fd) st->devices[i].root_fd = -1;
      }
    }
  }
  return fakecomedi::real_close()(fd);
}

// A program that closes a range (daemons before exec) must not leave stale entries that a
// later open() of an unrelated file would reuse.
FAKECOMEDI_EXPORT int close_range(unsigned first, unsigned last, int flags) noexcept {
  const int r = fakecomedi::real_close_range()(first, last, flags);
  if (r != 0 || (static_cast<unsigned>(flags) & CLOSE_RANGE_CLOEXEC) != 0 ||
      fakecomedi::g_fake_fds.load(std::memory_order_relaxed) == 0) {
    return r;
  }
  Lock lock;
  if (fakecomedi::State* st = fakecomedi::state(); st != nullptr) {
    for (fakecomedi::FdEntry& e : st->fds) {
      if (e.fd >= 0 && static_cast<unsigned>(e.fd) >= first &&
          static_cast<unsigned>(e.fd) <= last) {
        fakecomedi::untrack_fd(*st, e);
      }
    }
    for (unsigned i = 0; i < st->n_devices; ++i) {
      const int root = st->devices[i].root_fd;
      if (root >= 0 && static_cast<unsigned>(root) >= first &&
          static_cast<unsigned>(root) <= last) {
        st->devices[i].root_fd = -1;
      }
    }
  }
  return r;
}

FAKECOMEDI_EXPORT int ioctl(int fd, unsigned long request, ...) noexcept {
  va_list ap;
  va_start(ap, request);
  const unsigned long arg = va_arg(ap, unsigned long);
  va_end(ap);
  if (fakecomedi::g_fake_fds.load(std::memory_order_relaxed) != 0) {
    Lock lock;
    fakecomedi::State* st = fakecomedi::state();
    fakecomedi::FdEntry* e = st != nullptr ? fakecomedi::find_fd(*st, fd) : nullptr;
    if (e != nullptr) {
      const fakecomedi::OpenFile& f = st->files[e->file];
      // libcomedi passes the request through an int: _IOR values arrive sign-extended.
      const long r = fakecomedi::device_ioctl(st->devices[f.device], f.id,
                                              static_cast<unsigned>(request), arg);
      if (r < 0) {
        errno = static_cast<int>(-r);
        return -1;
      }
      return static_cast<int>(r);
    }
  }
  return fakecomedi::real_ioctl()(fd, request, arg);
}

FAKECOMEDI_EXPORT int fstat(int fd, struct stat* buf) noexcept {
  const int r = fakecomedi::stat_fd_as(fd, buf);
  if (r != 0) return r == 1 ? 0 : -1;
  return fakecomedi::real_fstat()(fd, buf);
}

FAKECOMEDI_EXPORT int fstat64(int fd, struct stat64* buf) noexcept {
  const int r = fakecomedi::stat_fd_as(fd, buf);
  if (r != 0) return r == 1 ? 0 : -1;
  return fakecomedi::real_fstat64()(fd, buf);
}

// Binaries built against glibc < 2.33 call these instead of fstat/stat/lstat.
FAKECOMEDI_EXPORT int __fxstat(int ver, int fd, struct stat* buf) {
  const int r = fakecomedi::stat_fd_as(fd, buf);
  if (r != 0) return r == 1 ? 0 : -1;
  return fakecomedi::real___fxstat()(ver, fd, buf);
}

FAKECOMEDI_EXPORT int __fxstat64(int ver, int fd, struct stat64* buf) {
  const int r = fakecomedi::stat_fd_as(fd, buf);
  if (r != 0) return r == 1 ? 0 : -1;
  return fakecomedi::real___fxstat64()(ver, fd, buf);
}

FAKECOMEDI_EXPORT int __xstat(int ver, const char* path, struct stat* buf) {
  const int r = fakecomedi::stat_path_as(path, buf);
  if (r != 0) return r == 1 ? 0 : -1;
  return fakecomedi::real___xstat()(ver, path, buf);
}

FAKECOMEDI_EXPORT int __lxstat(int ver, const char* path, struct stat* buf) {
  const int r = fakecomedi::stat_path_as(path, buf);
  if (r != 0) return r == 1 ? 0 : -1;
  return fakecomedi::real___lxstat()(ver, path, buf);
}

FAKECOMEDI_EXPORT int stat(const char* path, struct stat* buf) noexcept {
  const int r = fakecomedi::stat_path_as(path, buf);
  if (r != 0) return r == 1 ? 0 : -1;
  return fakecomedi::real_stat()(path, buf);
}

FAKECOMEDI_EXPORT int stat64(const char* path, struct stat64* buf) noexcept {
  const int r = fakecomedi::stat_path_as(path, buf);
  if (r != 0) return r == 1 ? 0 : -1;
  return fakecomedi::real_stat64()(path, buf);
}

FAKECOMEDI_EXPORT int lstat(const char* path, struct stat* buf) noexcept {
  const int r = fakecomedi::stat_path_as(path, buf);
  if (r != 0) return r == 1 ? 0 : -1;
  return fakecomedi::real_lstat()(path, buf);
}

FAKECOMEDI_EXPORT int lstat64(const char* path, struct stat64* buf) noexcept {
  const int r = fakecomedi::stat_path_as(path, buf);
  if (r != 0) return r == 1 ? 0 : -1;
  return fakecomedi::real_lstat64()(path, buf);
}

FAKECOMEDI_EXPORT int fstatat(int dirfd, const char* path, struct stat* buf, int flags) noexcept {
  int r = 0;
  if ((flags & AT_EMPTY_PATH) != 0 && path[0] == '\0') {
    r = fakecomedi::stat_fd_as(dirfd, buf);
  } else if (path[0] == '/') {
    r = fakecomedi::stat_path_as(path, buf);
  }
  if (r != 0) return r == 1 ? 0 : -1;
  return fakecomedi::real_fstatat()(dirfd, path, buf, flags);
}

FAKECOMEDI_EXPORT int fstatat64(int dirfd, const char* path, struct stat64* buf,
                                int flags) noexcept {
  int r = 0;
  if ((flags & AT_EMPTY_PATH) != 0 && path[0] == '\0') {
    r = fakecomedi::stat_fd_as(dirfd, buf);
  } else if (path[0] == '/') {
    r = fakecomedi::stat_path_as(path, buf);
  }
  if (r != 0) return r == 1 ? 0 : -1;
  return fakecomedi::real_fstatat64()(dirfd, path, buf, flags);
}

FAKECOMEDI_EXPORT int access(const char* path, int mode) noexcept {
  {
    Lock lock;
    fakecomedi::State* st = fakecomedi::state();
    if (st != nullptr && fakecomedi::device_of_path(*st, path) >= 0) {
      if ((mode & X_OK) != 0) {
        errno = EACCES;
        return -1;
      }
      return 0;
    }
  }
  return fakecomedi::real_access()(path, mode);
}

FAKECOMEDI_EXPORT int dup(int fd) noexcept {
  const int r = fakecomedi::real_dup()(fd);
  fakecomedi::after_dup(fd, r);
  return r;
}

FAKECOMEDI_EXPORT int dup2(int oldfd, int newfd) noexcept {
  const int r = fakecomedi::real_dup2()(oldfd, newfd);
  fakecomedi::after_dup(oldfd, r);
  return r;
}

FAKECOMEDI_EXPORT int dup3(int oldfd, int newfd, int flags) noexcept {
  const int r = fakecomedi::real_dup3()(oldfd, newfd, flags);
  fakecomedi::after_dup(oldfd, r);
  return r;
}

// -----------------------------------------------------------------------------------------------
// Test hooks (fakecomedi.h).

FAKECOMEDI_EXPORT int fakecomedi_active(void) { return 1; }

namespace {

int reconfigure(const fakecomedi::BoardProfile* board, const fakecomedi::Wiring* wiring) noexcept {
  Lock lock;
  fakecomedi::State* st = fakecomedi::state();
  if (st == nullptr) {
    errno = ENOMEM;
    return -1;
  }
  if (fakecomedi::any_open(*st)) {
    errno = EBUSY;
    return -1;
  }
  for (unsigned i = 0; i < st->n_devices; ++i) fakecomedi::configure(st->devices[i], board, wiring);
  return 0;
}

}  // namespace

FAKECOMEDI_EXPORT int fakecomedi_reset(void) { return reconfigure(nullptr, nullptr); }

FAKECOMEDI_EXPORT int fakecomedi_set_board(const char* board) {
  const fakecomedi::BoardProfile* b = fakecomedi::find_board(board);
  if (b == nullptr) {
    errno = EINVAL;
    return -1;
  }
  const fakecomedi::Wiring w = b->default_wiring;
  return reconfigure(b, &w);
}

FAKECOMEDI_EXPORT int fakecomedi_set_wiring(const char* wiring) {
  bool ok = false;
  const fakecomedi::Wiring w =
      wiring != nullptr ? fakecomedi::parse_wiring(wiring, ok) : fakecomedi::Wiring::kNone;
  if (!ok) {
    errno = EINVAL;
    return -1;
  }
  Lock lock;
  fakecomedi::State* st = nullptr;
  fakecomedi::Device* d = fakecomedi::first_device(st);
  if (d == nullptr) {
    errno = ENOMEM;
    return -1;
  }
  d->wiring = w;
  d->clock_started = false;
  if (w == fakecomedi::Wiring::kBeam) {
    if (d->beam == nullptr) d->beam = fakecomedi::make_beam_link();
    if (d->beam == nullptr) {
      errno = ENOMEM;
      return -1;
    }
    fakecomedi::reset_beam(*d->beam);
  }
  return 0;
}

FAKECOMEDI_EXPORT const char* fakecomedi_board(void) {
  Lock lock;
  fakecomedi::State* st = nullptr;
  const fakecomedi::Device* d = fakecomedi::first_device(st);
  return d != nullptr ? d->board->key : "";
}

FAKECOMEDI_EXPORT int fakecomedi_set_ai_volts(unsigned channel, double volts) {
  Lock lock;
  fakecomedi::State* st = nullptr;
  fakecomedi::Device* d = fakecomedi::first_device(st);
  if (d == nullptr || channel >= d->board->subdevices[d->board->ai].n_chan ||
      channel >= fakecomedi::kMaxAiChannels || !std::isfinite(volts)) {
    errno = EINVAL;
    return -1;
  }
  d->pinned[channel] = true;
  d->pinned_v[channel] = volts;
  return 0;
}

FAKECOMEDI_EXPORT int fakecomedi_release_ai(unsigned channel) {
  Lock lock;
  fakecomedi::State* st = nullptr;
  fakecomedi::Device* d = fakecomedi::first_device(st);
  if (d == nullptr || channel >= d->board->subdevices[d->board->ai].n_chan ||
      channel >= fakecomedi::kMaxAiChannels) {
    errno = EINVAL;
    return -1;
  }
  d->pinned[channel] = false;
  return 0;
}

FAKECOMEDI_EXPORT double fakecomedi_ao_volts(unsigned channel) {
  Lock lock;
  fakecomedi::State* st = nullptr;
  const fakecomedi::Device* d = fakecomedi::first_device(st);
  if (d == nullptr || channel >= d->board->subdevices[d->board->ao].n_chan) return NAN;
  return fakecomedi::ao_pin_volts(*d, channel);
}

FAKECOMEDI_EXPORT unsigned fakecomedi_ao_code(unsigned channel) {
  Lock lock;
  fakecomedi::State* st = nullptr;
  const fakecomedi::Device* d = fakecomedi::first_device(st);
  if (d == nullptr || channel >= d->board->subdevices[d->board->ao].n_chan) return ~0U;
  return d->values[d->board->ao][channel];
}

FAKECOMEDI_EXPORT int fakecomedi_inject_errno(int io, int err, unsigned long after,
                                              unsigned long count) {
  if ((io != FAKECOMEDI_READ && io != FAKECOMEDI_WRITE) || err <= 0) {
    errno = EINVAL;
    return -1;
  }
  Lock lock;
  fakecomedi::State* st = nullptr;
  fakecomedi::Device* d = fakecomedi::first_device(st);
  if (d == nullptr) {
    errno = ENOMEM;
    return -1;
  }
  fakecomedi::Injection inj;
  inj.err = err;
  inj.after = after;
  inj.count = count;
  d->inject[io] = inj;
  return 0;
}

FAKECOMEDI_EXPORT void fakecomedi_set_latency_ns(long ns) {
  Lock lock;
  fakecomedi::State* st = nullptr;
  if (fakecomedi::Device* d = fakecomedi::first_device(st); d != nullptr) {
    d->latency_ns = ns > 0 ? ns : 0;
  }
}

FAKECOMEDI_EXPORT int fakecomedi_set_step_ms(double ms) {
  if (!std::isfinite(ms) || ms < 0.0) {
    errno = EINVAL;
    return -1;
  }
  Lock lock;
  fakecomedi::State* st = nullptr;
  fakecomedi::Device* d = fakecomedi::first_device(st);
  if (d == nullptr) {
    errno = ENOMEM;
    return -1;
  }
  d->step_ms = ms;
  d->clock_started = false;
  return 0;
}

FAKECOMEDI_EXPORT void fakecomedi_get_counters(struct fakecomedi_counters* out) {
  if (out == nullptr) return;
  Lock lock;
  fakecomedi::State* st = nullptr;
  const fakecomedi::Device* d = fakecomedi::first_device(st);
  *out = d != nullptr ? d->counters : fakecomedi_counters{};
}

FAKECOMEDI_EXPORT void fakecomedi_get_plant_state(struct fakecomedi_plant_state* out) {
  if (out == nullptr) return;
  Lock lock;
  *out = fakecomedi_plant_state{};
  fakecomedi::State* st = nullptr;
  const fakecomedi::Device* d = fakecomedi::first_device(st);
  if (d != nullptr && d->wiring == fakecomedi::Wiring::kBeam && d->beam != nullptr) {
    fakecomedi::beam_state(*d->beam, *out);
  }
}
