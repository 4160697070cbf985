// The configuration file parser: the input is a rig file's text, loaded over its preset as
// `flexctl --config` would (the hardened YAML front end, the key mapper, the range and
// cross-key checks). Refusal is ConfigError. A file that loads must round-trip: to_yaml of its
// configuration loads again, to the same text.
//
// fuzz-links: flexctl::config

#include <cstddef>
#include <cstdint>
#include <string>

#include "flexctl/config/config.hpp"
#include "fuzz.hpp"

namespace {

using flexctl::config::Config;
using flexctl::config::ConfigError;
using flexctl::config::LoadRequest;

const LoadRequest kRequest{.preset = {}, .config_file = "fuzz.yaml", .overrides = {}};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  Config config;
  if (!flexctl::fuzz::accepted<ConfigError>([&] {
        config = flexctl::config::load_text(kRequest, flexctl::fuzz::as_text(data, size));
      })) {
    return 0;
  }
  flexctl::fuzz::expect_round_trip<ConfigError>(
      flexctl::config::to_yaml(config),
      [](const std::string& text) { return flexctl::config::load_text(kRequest, text); },
      [](const Config& c) { return flexctl::config::to_yaml(c); },
      "to_yaml of a loaded configuration");
  return 0;
}
