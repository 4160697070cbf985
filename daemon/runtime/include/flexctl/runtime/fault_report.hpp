#pragma once

/// @file
/// The fault report: which fault, when, the numbers behind it and the last N cycles, as text
/// and as a file in the output directory. Built and written off the real-time thread.

#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "flexctl/runtime/cycle.hpp"
#include "flexctl/runtime/supervisor.hpp"

namespace flexctl::runtime {

/// A latched fault and the cycles that led to it.
struct FaultReport {
  FaultInfo info;                                         ///< the fault and its numbers
  std::uint64_t sample = 0;                               ///< sample in which it latched
  double t_s = 0.0;                                       ///< scheduled time of that sample [s]
  SupervisorState state_before = SupervisorState::kSafe;  ///< state when that sample began
  std::string detail;                                     ///< extra text (the exception message)
  std::vector<CycleRecord> cycles;                        ///< last cycles, oldest first
  /// Names of the law's statuses, for the cycles' `dmc_status` column (static storage).
  std::span<const std::string_view> law_status_names;
};

/// The report of a faulted cycle (its latched fault and history). @note Not real-time safe.
[[nodiscard]] FaultReport make_fault_report(const ControlCycle& cycle, std::string detail = {});

/// Whether the faulted sample got 0 V onto every output. False when the zeroing write failed as
/// well (a DAQ write fault): the outputs may still be driven. @note Not real-time safe.
[[nodiscard]] bool outputs_zeroed(const FaultReport& report) noexcept;

/// One line with the fault and its numbers, e.g.
/// `angle_limit: |theta| = 121.3 deg exceeds 120 deg`. @note Not real-time safe.
[[nodiscard]] std::string describe(const FaultInfo& info);

/// The report as text: a few `key: value` lines, then the last cycles as CSV with the telemetry
/// columns (`csv_header_row`). @note Not real-time safe.
[[nodiscard]] std::string format_fault_report(const FaultReport& report, bool theta_is_truth);

/// Writes `format_fault_report` to `file` (created or replaced).
/// @throws std::runtime_error naming the file when it cannot be written. @note Not real-time safe.
void write_fault_report(const FaultReport& report, const std::filesystem::path& file,
                        bool theta_is_truth);

}  // namespace flexctl::runtime
