#pragma once

/// @file
/// The service's answers that describe its state (docs/protocol.md): `status` (the slot's state,
/// the running job's progress, the last job's summary) and `hello`; and the one line for people
/// that `flexctl status` prints. Not real-time safe.

#include <string>

#include "flexctl/app/run_slot.hpp"
#include "flexctl/config/config.hpp"

namespace flexctl::app {

/// The `status` answer: `{"ok":true,"protocol":1,"state",...,"job":{...,"progress":{...}},
/// "last_run":{...},"last_fault"}`; with `text`, also a `text` member (status_line).
[[nodiscard]] std::string status_answer(const RunSlot& slot, const config::Config& cfg, bool text);

/// `ok <state> (<backend>)[: <job>, t ..., theta ...][; last run ...][; model ...][; fault ...]`.
[[nodiscard]] std::string status_line(const RunSlot& slot, const config::Config& cfg);

/// The `hello` answer: `{"ok":true,"protocol":1,"server":"flexctl <version> (<revision>)",
/// "backend","state"}`.
[[nodiscard]] std::string hello_answer(const RunSlot& slot, const config::Config& cfg);

/// A job as answers show it: opens `key: {"id","kind","scheme","setpoint_deg","duration_s",
/// "run_dir","model"` in the open object of `w` and leaves it open for the caller's members.
void write_job_json(class JsonWriter& w, std::string_view key, const JobInfo& job);

}  // namespace flexctl::app
