#pragma once

/// @file
/// A client following a job it started on the service: what `flexctl run --socket` and
/// `flexctl identify --socket` do between the service's "running" and the job's report.
/// Not real-time safe.

#include <cstdint>
#include <filesystem>
#include <string>

#include "flexctl/app/json_reader.hpp"

namespace flexctl::app {

/// Starts a job with `request` (a run or identify line) and follows it until it ends: the live
/// line on a terminal (stderr a tty), a stop sent to the service on the first SIGINT/SIGTERM
/// (the job then ends at 0 V like a local run would), and returns the `last_run` object of the
/// status that reports the job's end.
/// @throws ServiceError when the service refuses the job, NoDaemonError when none listens,
/// std::runtime_error when the connection is lost or the answers are not the protocol's.
[[nodiscard]] JsonValue run_served_job(const std::filesystem::path& socket,
                                       const std::string& request);

}  // namespace flexctl::app
