#pragma once

/// @file
/// Private: the rules that involve more than one key (a sub-step that divides the period, sites
/// on the beam, a setpoint within the limits, ...). Each key alone is checked as it is read.

#include "flexctl/config/config.hpp"
#include "origins.hpp"

namespace flexctl::config::detail {

/// Turns every seconds key in use (fields.hpp, SecondsAlternative) into its samples key at
/// loop.period_ms, rounded to the nearest sample.
/// @throws ConfigError naming both keys and the period when the count is out of its range.
void resolve_seconds(Config& config, const Origins& origins);

/// Checks every cross-key rule of `config`.
/// @throws ConfigError naming the keys and their values, located where the most recently layered
/// key involved was set (the likely cause), or "built-in default".
void validate(const Config& config, const Origins& origins);

}  // namespace flexctl::config::detail
