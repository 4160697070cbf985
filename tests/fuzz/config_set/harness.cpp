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
  flexctl::fuzz::expect_round_trip<ConfigError>(
      flexctl::config::to_yaml(config),
      [](const std::string& text) { return flexctl::config::load_text(LoadRequest{}, text); },
      [](const Config& c) { return flexctl::config::to_yaml(c); },
      "to_yaml of a configuration set by --set");
  return 0;
}
