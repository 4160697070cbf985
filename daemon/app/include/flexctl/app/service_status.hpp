#pragma once

/// @file
/// The service's status answers: the JSON object (`status`) and the line for people
/// (`status text`), both from the run slot's state. Not real-time safe.

#include <string>

#include "flexctl/app/run_slot.hpp"
#include "flexctl/config/config.hpp"

namespace flexctl::app {

/// `{"state", "backend", "scheme"/"setpoint_deg"/"duration_s"/"live"{...} while a job runs,
/// "last_run"{...} once one ended, "last_fault"}`.
[[nodiscard]] std::string status_json(const RunSlot& slot, const config::Config& cfg);

/// `ok <state> (<backend>)[: <job>, t ..., theta ...][; last run ...][; model ...][; fault ...]`.
[[nodiscard]] std::string status_text(const RunSlot& slot, const config::Config& cfg);

}  // namespace flexctl::app
