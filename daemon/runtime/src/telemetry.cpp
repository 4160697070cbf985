#include "flexctl/runtime/telemetry.hpp"

#include <fcntl.h>
#include <pthread.h>
#include <readerwriterqueue/readerwriterqueue.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <stdexcept>
#include <thread>
#include <vector>

#include "flexctl/runtime/signals.hpp"
#include "flexctl/version.hpp"
#include "spdlog/spdlog.h"

namespace flexctl::runtime {

namespace {

constexpr std::string_view kHeaderRow =
    "sample,t_s,theta_deg,tip_mm,v_theta_v,v_oc_v,v_m_v,v_p_v,status,v_m_cmd_v,v_p_cmd_v,"
    "theta_meas_deg,dmc_status,read_io,write_io,fault,overrun,wake_late_us,compute_us,setpoint_deg";

// Significant digits: 12 keeps k * Ts exact-looking (0.3, not 0.30000000000000004) to well
// beyond a day at 1 ms; 10 is finer than any 16-bit DAQ or amplifier; 6 resolves 1 ns in us.
constexpr int kTimeDigits = 12;
constexpr int kValueDigits = 10;
constexpr int kLatencyDigits = 6;

// How long the writer sleeps when the ring is empty: short against the 65536-record ring (10 min
// at 100 Hz) and long enough to leave the CPU to the loop.
constexpr std::chrono::milliseconds kWriterPoll{5};

// Output buffer of the CSV file, preallocated so the writer never allocates after setup. It
// only ever holds whole rows, and goes to the file in one write per drain (or when full).
constexpr std::size_t kFileBufferBytes = 1 << 16;

/// Appends to a fixed buffer; `ok` turns false when something did not fit.
struct Out {
  char* p;
  char* end;
  bool ok = true;

  void str(std::string_view s) noexcept {
    if (static_cast<std::size_t>(end - p) < s.size()) {
      ok = false;
      return;
    }
    std::memcpy(p, s.data(), s.size());
    p += s.size();
  }
  void ch(char c) noexcept {
    if (p == end) {
      ok = false;
      return;
    }
    *p++ = c;
  }
  void num(double v, int digits) noexcept {
    const auto r = std::to_chars(p, end, v, std::chars_format::general, digits);
    if (r.ec != std::errc{}) {
      ok = false;
      return;
    }
    p = r.ptr;
  }
  void u64(std::uint64_t v) noexcept {
    const auto r = std::to_chars(p, end, v);
    if (r.ec != std::errc{}) {
      ok = false;
      return;
    }
    p = r.ptr;
  }
};

}  // namespace

std::string_view csv_header_row() noexcept { return kHeaderRow; }

std::size_t format_csv_row(const CycleRecord& rec, bool theta_is_truth,
                           std::span<const std::string_view> law_status_names,
                           std::span<char> buf) noexcept {
  Out o{buf.data(), buf.data() + buf.size()};
  o.u64(rec.sample);
  o.ch(',');
  o.num(rec.t_s, kTimeDigits);
  o.ch(',');
  o.num(theta_is_truth ? rec.truth.theta_deg : rec.theta_meas_deg, kValueDigits);
  o.ch(',');
  o.num(rec.truth.tip_mm, kValueDigits);
  o.ch(',');
  o.num(rec.y[0], kValueDigits);
  o.ch(',');
  o.num(rec.y[1], kValueDigits);
  o.ch(',');
  o.num(rec.u_applied[0], kValueDigits);
  o.ch(',');
  o.num(rec.u_applied[1], kValueDigits);
  o.ch(',');
  o.str(to_string(rec.state));
  o.ch(',');
  o.num(rec.u_cmd[0], kValueDigits);
  o.ch(',');
  o.num(rec.u_cmd[1], kValueDigits);
  o.ch(',');
  o.num(rec.theta_meas_deg, kValueDigits);
  o.ch(',');
  if (!rec.controlled) {
    o.str("none");
  } else if (rec.law_status < law_status_names.size()) {
    o.str(law_status_names[rec.law_status]);
  } else {
    o.u64(rec.law_status);
  }
  o.ch(',');
  o.str(hal::to_string(rec.read_status));
  o.ch(',');
  o.str(hal::to_string(rec.write_status));
  o.ch(',');
  o.str(to_string(rec.fault));
  o.ch(',');
  o.ch(rec.overrun ? '1' : '0');
  o.ch(',');
  o.num(rec.wake_late_us, kLatencyDigits);
  o.ch(',');
  o.num(rec.compute_us, kLatencyDigits);
  o.ch(',');
  o.num(rec.setpoint_deg, kValueDigits);
  o.ch('\n');
  if (!o.ok) {
    // Cannot happen with kMaxCsvRowChars (every field is bounded); keep the file parseable.
    constexpr std::string_view kBad = "#row-too-long\n";
    if (buf.size() < kBad.size()) return 0;
    std::memcpy(buf.data(), kBad.data(), kBad.size());
    return kBad.size();
  }
  return static_cast<std::size_t>(o.p - buf.data());
}

namespace {

/// The current UTC time as `date_format` (strftime) followed by ".mmmZ".
std::string utc_with_ms(const char* date_format) {
  const auto now = std::chrono::system_clock::now();
  const std::time_t secs = std::chrono::system_clock::to_time_t(now);
  const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(now.time_since_epoch() %
                                                                        std::chrono::seconds(1))
                      .count();
  std::tm tm{};
  gmtime_r(&secs, &tm);
  char buf[40];
  const std::size_t n = std::strftime(buf, sizeof buf, date_format, &tm);
  std::snprintf(buf + n, sizeof buf - n, ".%03dZ", static_cast<int>(ms));
  return buf;
}

}  // namespace

std::string utc_timestamp() { return utc_with_ms("%Y-%m-%dT%H:%M:%S"); }

std::string utc_file_stamp() { return utc_with_ms("%Y%m%dT%H%M%S"); }

struct TelemetryWriter::Impl {
  Impl(std::filesystem::path p, std::size_t capacity, TelemetryInfo i, RecordSink* next)
      : path(std::move(p)),
        info(std::move(i)),
        downstream(next),
        queue(capacity),
        file_buffer(kFileBufferBytes) {}

  void write_header() {
    std::string h;
    h += "# " + info.title + "\n";
    h += std::string("# version: ") + kVersion + ", git_revision: " + kGitRevision + "\n";
    h += "# start_time: " + utc_timestamp() + "\n";
    char period[64];
    std::snprintf(period, sizeof period, "# period_s: %.9g\n", info.period_s);
    h += period;
    h += "# units: sample [-], t_s [s] (scheduled sample time), theta_deg [deg], tip_mm [mm] "
         "(elastic tip deflection w(L), sim only), v_theta_v [V] (potentiometer), v_oc_v [V] "
         "(vibration sensor: PVDF V_oc or strain bridge), v_m_v v_p_v [V] (applied, at the "
         "actuator after the amplifier), v_m_cmd_v v_p_cmd_v [V] (controller command at the "
         "actuator), theta_meas_deg [deg] (v_theta_v / k_theta), wake_late_us compute_us [us], "
         "setpoint_deg [deg] (the setpoint the law followed; nan: none)\n";
    h += theta_is_truth_line();
    h += "# status: supervisor state (safe: outputs 0 V, armed, fault: outputs 0 V); "
         "a missing sample index is a dropped record (counted in the trailer)\n";
    std::size_t start = 0;
    const std::string& c = info.config_summary;
    while (start < c.size()) {
      std::size_t end = c.find('\n', start);
      if (end == std::string::npos) end = c.size();
      h += "# config: " + c.substr(start, end - start) + "\n";
      start = end + 1;
    }
    h += kHeaderRow;
    h += '\n';
    write_raw(h);
    flush();
  }

  // The file only ever grows by whole buffers, which hold whole rows; when a write fails (a
  // full disk, a file size limit) the file is cut back to the end of the last complete buffer,
  // so that every row in it is whole, and nothing more is written: the loop sees write_error()
  // and ends the run.
  void fail(int err) noexcept {
    if (write_errno.load(std::memory_order_relaxed) != 0) return;
    (void)::ftruncate(fd, committed);
    write_errno.store(err != 0 ? err : EIO, std::memory_order_relaxed);
    used = 0;
    buffered_rows = 0;
  }

  [[nodiscard]] bool write_all(const char* p, std::size_t n) noexcept {
    while (n > 0) {
      const ssize_t w = ::write(fd, p, n);
      if (w < 0 && errno == EINTR) continue;
      if (w <= 0) {
        fail(w < 0 ? errno : ENOSPC);
        return false;
      }
      p += w;
      n -= static_cast<std::size_t>(w);
    }
    return true;
  }

  void flush() noexcept {
    if (used == 0 || write_errno.load(std::memory_order_relaxed) != 0) return;
    if (write_all(file_buffer.data(), used)) {
      committed += static_cast<off_t>(used);
      used = 0;
      written.fetch_add(buffered_rows, std::memory_order_relaxed);
      buffered_rows = 0;
    }
  }

  // Appends whole rows (or header lines) to the buffer, flushing it first when they do not fit.
  void write_raw(std::string_view s) noexcept {
    if (write_errno.load(std::memory_order_relaxed) != 0) return;
    if (file_buffer.size() - used < s.size()) flush();
    if (write_errno.load(std::memory_order_relaxed) != 0) return;
    if (s.size() > file_buffer.size()) {
      // Longer than the buffer (a header with a long configuration): straight to the file.
      if (write_all(s.data(), s.size())) committed += static_cast<off_t>(s.size());
      return;
    }
    std::memcpy(file_buffer.data() + used, s.data(), s.size());
    used += s.size();
  }

  [[nodiscard]] std::string theta_is_truth_line() const {
    return info.theta_is_truth ? "# theta_deg: true hub angle of the simulated plant\n"
                               : "# theta_deg: measured, v_theta_v / k_theta\n";
  }

  // Writer thread side: move everything in the ring to the file. Returns rows written.
  std::size_t drain() noexcept {
    std::size_t n = 0;
    CycleRecord rec;
    while (queue.try_dequeue(rec)) {
      const std::size_t len = format_csv_row(rec, info.theta_is_truth, info.law_status_names, row);
      write_raw(std::string_view(row.data(), len));
      if (write_errno.load(std::memory_order_relaxed) == 0) ++buffered_rows;
      if (downstream != nullptr) downstream->push(rec);
      ++n;
    }
    if (n > 0) flush();
    return n;
  }

  void run() noexcept {
    block_stop_signals();
    pthread_setname_np(pthread_self(), "flexctl-telem");
    while (!stop.load(std::memory_order_acquire)) {
      if (drain() == 0) std::this_thread::sleep_for(kWriterPoll);
    }
    drain();  // everything pushed before `stop` was set is visible now
  }

  std::filesystem::path path;
  TelemetryInfo info;
  RecordSink* downstream;
  moodycamel::ReaderWriterQueue<CycleRecord> queue;
  std::vector<char> file_buffer;
  std::size_t used = 0;           // bytes of file_buffer not yet written
  std::size_t buffered_rows = 0;  // rows among them
  off_t committed = 0;            // bytes of the file known to be written, all of them whole rows
  int fd = -1;
  std::thread thread;
  std::atomic<bool> stop{false};
  std::atomic<std::uint64_t> pushed{0};
  std::atomic<std::uint64_t> dropped{0};
  std::atomic<std::uint64_t> written{0};
  std::atomic<int> write_errno{0};
  bool closed = false;
  std::array<char, kMaxCsvRowChars> row{};
};

TelemetryWriter::TelemetryWriter(const std::filesystem::path& file,
                                 const config::TelemetryParams& params, const TelemetryInfo& info,
                                 bool start_writer, RecordSink* downstream) {
  if (params.ring_capacity < 1) {
    throw std::invalid_argument("telemetry.ring_capacity (" + std::to_string(params.ring_capacity) +
                                ") must be >= 1");
  }
  impl_ = std::make_unique<Impl>(file, static_cast<std::size_t>(params.ring_capacity), info,
                                 downstream);
  impl_->fd = ::open(file.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (impl_->fd < 0) {
    const int err = errno;
    throw std::runtime_error("telemetry: cannot open '" + file.string() +
                             "' for writing: " + std::strerror(err));
  }
  // A header that cannot be written (the disk is full already) is not refused here: the loop
  // sees write_error() before its first sample and ends the run with a fault that says why.
  impl_->write_header();
  if (start_writer) start();
}

TelemetryWriter::~TelemetryWriter() {
  try {
    close();
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
  }
}

void TelemetryWriter::start() {
  if (impl_->thread.joinable() || impl_->closed) return;
  impl_->thread = std::thread([impl = impl_.get()] { impl->run(); });
}

bool TelemetryWriter::try_push(const CycleRecord& rec) noexcept {
  if (impl_->queue.try_enqueue(rec)) {
    impl_->pushed.fetch_add(1, std::memory_order_relaxed);
    return true;
  }
  impl_->dropped.fetch_add(1, std::memory_order_relaxed);
  return false;
}

void TelemetryWriter::close() {
  Impl& m = *impl_;
  if (m.closed) return;
  m.closed = true;
  if (m.thread.joinable()) {
    m.stop.store(true, std::memory_order_release);
    m.thread.join();
  } else {
    m.drain();  // never started: the caller is the only consumer
  }
  m.write_raw("# end_time: " + utc_timestamp() + "\n");
  m.write_raw("# dropped " + std::to_string(m.dropped.load(std::memory_order_relaxed)) +
              " records\n");
  m.flush();
  const bool close_failed = ::close(m.fd) != 0;
  const int close_errno = errno;
  m.fd = -1;
  int err = m.write_errno.load(std::memory_order_relaxed);
  if (err == 0 && close_failed) err = close_errno != 0 ? close_errno : EIO;
  if (err != 0) {
    throw std::runtime_error("telemetry: writing '" + m.path.string() + "' failed after " +
                             std::to_string(m.written.load()) + " rows: " + std::strerror(err));
  }
}

int TelemetryWriter::write_error() const noexcept {
  return impl_->write_errno.load(std::memory_order_relaxed);
}

TelemetryStats TelemetryWriter::stats() const noexcept {
  return {.pushed = impl_->pushed.load(std::memory_order_relaxed),
          .dropped = impl_->dropped.load(std::memory_order_relaxed),
          .written = impl_->written.load(std::memory_order_relaxed)};
}

std::size_t TelemetryWriter::capacity() const noexcept { return impl_->queue.max_capacity(); }

const std::filesystem::path& TelemetryWriter::path() const noexcept { return impl_->path; }

}  // namespace flexctl::runtime
