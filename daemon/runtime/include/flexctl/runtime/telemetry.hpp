#pragma once

/// @file
/// Telemetry: cycle records leave the real-time thread through a preallocated SPSC ring
/// (moodycamel::ReaderWriterQueue) to a writer thread that writes the CSV of docs/outputs.md.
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
#include "flexctl/runtime/record.hpp"
#include "flexctl/runtime/record_sink.hpp"
#include "flexctl/runtime/telemetry_csv.hpp"

namespace flexctl::runtime {

/// What the CSV header says about the run.
struct TelemetryInfo {
  std::string title = "flexctl run";  ///< first comment line, e.g. "flexctl run MP (sim)"
  double period_s = 0.01;             ///< Ts [s]
  bool theta_is_truth = false;        ///< `theta_deg` is the truth probe's angle, else measured
  std::string config_summary;         ///< free text; each line becomes "# config: <line>"
  /// Names of the law's statuses for the `dmc_status` column (CycleLaw::status_names); empty
  /// prints the index.
  std::span<const std::string_view> law_status_names;
};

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
///
/// As a RecordSink, `push` is `try_push`. Records can also go on from the writer thread to a
/// `downstream` sink (the application's metrics, for one): each record the writer took from the
/// ring, after its row, in sample order, off the real-time thread.
class TelemetryWriter final : public RecordSink {
 public:
  /// `downstream`, when set, must outlive the writer's close().
  /// @throws std::runtime_error when the file cannot be opened, std::invalid_argument on a
  /// ring capacity below 1 (`telemetry.ring_capacity`).
  TelemetryWriter(const std::filesystem::path& file, const config::TelemetryParams& params,
                  const TelemetryInfo& info, bool start_writer = true,
                  RecordSink* downstream = nullptr);
  ~TelemetryWriter() override;
  TelemetryWriter(const TelemetryWriter&) = delete;
  TelemetryWriter& operator=(const TelemetryWriter&) = delete;

  /// Starts the writer thread if the constructor did not. @note Not real-time safe.
  void start();

  /// Copies the record into the ring; false (and a counted drop) when the ring is full.
  /// Never blocks, never allocates. @note Real-time safe.
  bool try_push(const CycleRecord& rec) noexcept;
  /// try_push, its result dropped (a drop is counted). @note Real-time safe.
  void push(const CycleRecord& rec) noexcept override { (void)try_push(rec); }

  /// Joins the writer, writes what is left in the ring and the trailer, flushes and closes.
  /// Idempotent. @throws std::runtime_error naming the file when a write failed (disk full...).
  /// @note Not real-time safe.
  void close();

  /// The errno of the first failed write (ENOSPC on a full disk, EFBIG past a file size limit),
  /// 0 while every write succeeded. From then on nothing more is written and the file ends on
  /// the last whole row written before it. Any thread. @note Real-time safe.
  [[nodiscard]] int write_error() const noexcept;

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

/// The current UTC time with milliseconds in the form of a file name that sorts as time goes,
/// e.g. `20261221T153000.123Z` (run directory names). @note Not real-time safe.
[[nodiscard]] std::string utc_file_stamp();

}  // namespace flexctl::runtime
