#pragma once

/// @file
/// Figures through the plotting scripts in tools/ (python3-matplotlib). Not real-time safe.

#include <string>
#include <vector>

namespace flexctl::app {

/// Path of a script of tools/: $FLEXCTL_TOOLS_DIR, else the installed data directory, else the
/// source tree this binary was built from. Empty if none has it.
[[nodiscard]] std::string find_tool(const std::string& name);

/// Runs a tool script with python3 and arguments (no shell); true if it exited 0.
[[nodiscard]] bool run_python_tool(const std::string& name, const std::vector<std::string>& args);

/// Figures like the paper's Figs. 6-13 from the trace CSVs of `simulate --out DIR`.
[[nodiscard]] bool plot_simulation(const std::string& out_dir,
                                   const std::vector<std::string>& schemes);

}  // namespace flexctl::app
