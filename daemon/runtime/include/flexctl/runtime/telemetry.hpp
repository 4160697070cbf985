#pragma once

/// @file
/// Telemetry: cycle records leave the real-time thread through a preallocated SPSC ring
/// (moodycamel::ReaderWriterQueue) to a writer thread that writes the CSV of DESIGN.md section 7.
///
/// File layout: `#` comment lines (title, version and git revision, start time, period, units,
/// the configuration summary), the header row, one row per record in sample order, and at the
/// end `# end_time: ...` and `# dropped N records`. A record that does not fit in the ring is
/// dropped and counted, never waited for: a drop shows as a gap in `sample` and in the trailer.

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <string_view>

#include "flexctl/config/config.hpp"
#include "flexctl/runtime/cycle.hpp"

namespace flexctl::runtime {

/// What the CSV header says about the run.
struct TelemetryInfo {
  std::string title = "flexctl run";  ///< first comment line, e.g. "flexctl run MP (sim)"
  double period_s = 0.01;             ///< Ts [s]
  bool theta_is_truth = false;        ///< `theta_deg` is the sim's true angle, else measured
  std::string config_summary;         ///< free text; each line becomes "# config: <line>"
};

/// Longest CSV row `format_csv_row` writes, newline included [chars].
inline constexpr std::size_t kMaxCsvRowChars = 512;

/// The CSV header row (no newline): `sample,t_s,theta_deg,tip_mm,v_theta_v,v_oc_v,v_m_v,v_p_v,
/// status,` then `v_m_cmd_v,v_p_cmd_v,theta_meas_deg,dmc_status,read_io,write_io,fault,overrun,
/// wake_late_us,compute_us`. @note Real-time safe.
[[nodiscard]] std::string_view csv_header_row() noexcept;

/// Formats one record as a CSV row with newline into `buf` (at least kMaxCsvRowChars) and
/// returns its length. Voltages in the `v_*_v` columns are at the actuator (after the
/// amplifier) for outputs and in sensor volts for inputs; NaN prints as `nan`.
/// @note Real-time safe (no allocation), but meant for the writer thread.
std::size_t format_csv_row(const CycleRecord& rec, bool theta_is_truth,
                           std::span<char> buf) noexcept;

/// Counters of a telemetry writer.
struct TelemetryStats {
  std::uint64_t pushed = 0;   ///< records accepted into the ring
  std::uint64_t dropped = 0;  ///< records refused because the ring was full
  std::uint64_t written = 0;  ///< rows written to the file
};

/// Writes cycle records to a CSV file from its own (non-real-time) thread.
///
/// Lifecycle: construction opens the file and writes the header (throws naming the path),
/// preallocates the ring and, unless told otherwise, starts the writer thread; `try_push()` from
/// one producer thread; `close()` (or the destructor) stops the writer, drains the ring, writes
/// the trailer, flushes and closes the file. Exactly one thread may call try_push().
class TelemetryWriter {
 public:
  /// @throws std::runtime_error when the file cannot be opened, std::invalid_argument on a
  /// ring capacity below 1 (`telemetry.ring_capacity`).
  TelemetryWriter(const std::filesystem::path& file, const config::TelemetryParams& params,
                  const TelemetryInfo& info, bool start_writer = true);
  ~TelemetryWriter();
  TelemetryWriter(const TelemetryWriter&) = delete;
  TelemetryWriter& operator=(const TelemetryWriter&) = delete;

  /// Starts the writer thread if the constructor did not. @note Not real-time safe.
  void start();

  /// Copies the record into the ring; false (and a counted drop) when the ring is full.
  /// Never blocks, never allocates. @note Real-time safe.
  bool try_push(const CycleRecord& rec) noexcept;

  /// Joins the writer, writes what is left in the ring and the trailer, flushes and closes.
  /// Idempotent. @throws std::runtime_error naming the file when a write failed (disk full...).
  /// @note Not real-time safe.
  void close();

  /// Counters; safe to read from any thread at any time. @note Real-time safe.
  [[nodiscard]] TelemetryStats stats() const noexcept;
  /// Records the ring holds without dropping (at least `ring_capacity`).
  [[nodiscard]] std::size_t capacity() const noexcept;
  [[nodiscard]] const std::filesystem::path& path() const noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// ISO 8601 UTC time of now with milliseconds, e.g. `2024-05-01T12:00:00.123Z`.
/// @note Not real-time safe.
[[nodiscard]] std::string utc_timestamp();

}  // namespace flexctl::runtime
