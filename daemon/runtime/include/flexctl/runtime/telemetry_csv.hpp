#pragma once

/// @file
/// The telemetry CSV's row format: the header row and one record as a row, shared by the
/// telemetry writer and the fault report.

#include <cstddef>
#include <span>
#include <string_view>

#include "flexctl/runtime/record.hpp"

namespace flexctl::runtime {

/// Longest CSV row `format_csv_row` writes, newline included [chars].
inline constexpr std::size_t kMaxCsvRowChars = 512;

/// The CSV header row (no newline): `sample,t_s,theta_deg,tip_mm,v_theta_v,v_oc_v,v_m_v,v_p_v,
/// status,` then `v_m_cmd_v,v_p_cmd_v,theta_meas_deg,dmc_status,read_io,write_io,fault,overrun,
/// wake_late_us,compute_us,setpoint_deg`. @note Real-time safe.
[[nodiscard]] std::string_view csv_header_row() noexcept;

/// Formats one record as a CSV row with newline into `buf` (at least kMaxCsvRowChars) and
/// returns its length. Voltages in the `v_*_v` columns are at the actuator (after the
/// amplifier) for outputs and in sensor volts for inputs; NaN prints as `nan`. `dmc_status` is
/// the law's status, named by `law_status_names` (`none` when the law did not run).
/// @note Real-time safe (no allocation), but meant for the writer thread.
std::size_t format_csv_row(const CycleRecord& rec, bool theta_is_truth,
                           std::span<const std::string_view> law_status_names,
                           std::span<char> buf) noexcept;

}  // namespace flexctl::runtime
