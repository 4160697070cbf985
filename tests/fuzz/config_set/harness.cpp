// The `--set key.path=value` parser: each line of the input is one override, applied in order
// over the default preset, as `flexctl --set a=1 --set b=2` would. A first line
// `#preset <name>` selects the preset instead (`--preset`). Refusal is ConfigError. Overrides
// that load must round-trip through to_yaml like a rig file.
//
// fuzz-links: flexctl::config

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "flexctl/config/config.hpp"
#include "fuzz.hpp"

namespace {

using flexctl::config::Config;
using flexctl::config::ConfigError;
using flexctl::config::LoadRequest;

constexpr std::string_view kPresetLine = "#preset ";

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  LoadRequest request;
  request.overrides = flexctl::fuzz::lines_of(flexctl::fuzz::as_text(data, size));
  if (!request.overrides.empty() && request.overrides.front().starts_with(kPresetLine)) {
    request.preset = request.overrides.front().substr(kPresetLine.size());
    request.overrides.erase(request.overrides.begin());
  }
  Config config;
  if (!flexctl::fuzz::accepted<ConfigError>([&] { config = flexctl::config::load(request); })) {
    return 0;
  }
  const std::string dumped = flexctl::config::to_yaml(config);
  Config again;
  try {
    again = flexctl::config::load_text(LoadRequest{}, dumped);
  } catch (const ConfigError& e) {
    flexctl::fuzz::fuzz_bug("to_yaml of a configuration set by --set does not load", e.what());
  }
  if (flexctl::config::to_yaml(again) != dumped) {
    flexctl::fuzz::fuzz_bug("to_yaml of a configuration set by --set loads to another one", dumped);
  }
  return 0;
}
