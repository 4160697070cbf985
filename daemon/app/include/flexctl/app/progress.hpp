#pragma once

/// @file
/// The live line a job prints on a terminal while it runs (run, identify, and a served job a
/// client follows): the same line whether the numbers come from the local loop or from the
/// service's `status`. Not real-time safe.

#include <string>

#include "flexctl/app/json_reader.hpp"
#include "flexctl/runtime/loop.hpp"

namespace flexctl::app {

/// What the line shows.
struct Progress {
  bool identify = false;      ///< an identification (the plan step is shown) or a scheme run
  std::string name;           ///< the scheme, or "identify"
  double t_s = 0.0;           ///< elapsed [s]
  double duration_s = 0.0;    ///< planned length [s]; 0 = until stopped
  std::string plan_step;      ///< identify: e.g. "motor step 2/3"
  double theta_deg = 0.0;     ///< joint angle [deg]
  double vibration_v = 0.0;   ///< vibration signal [V]
  double setpoint_deg = 0.0;  ///< scheme run: the setpoint [deg]
  std::string state;          ///< the supervisor's state
  unsigned long long overruns = 0;
};

/// From the local loop's live status.
[[nodiscard]] Progress progress_of(const runtime::LiveStatus& s, double k_theta_v_per_rad);

/// From the `job` object of a `status` answer (its `progress` member inside).
/// @throws std::runtime_error when a member is missing.
[[nodiscard]] Progress progress_of(const JsonValue& job);

/// One terminal line, starting with `\r` and the erase-line sequence, without newline.
[[nodiscard]] std::string format_progress(const Progress& p);

/// Erases the line again (before the final output).
[[nodiscard]] const char* clear_progress() noexcept;

}  // namespace flexctl::app
