// The model-file reader (`--model FILE`): the input is a file's text. Refusal is ConfigError. A
// file that is accepted must be written back by the writer to a text that reads again and is
// written back unchanged (the writer and the reader agree on every accepted model).
//
// fuzz-links: flexctl::config

#include <cstddef>
#include <cstdint>
#include <string>

#include "flexctl/config/config.hpp"
#include "flexctl/config/model_file.hpp"
#include "fuzz.hpp"

namespace {

using flexctl::config::ConfigError;
using flexctl::config::ModelFile;

const std::string kName = "fuzz-model.yaml";

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  ModelFile model;
  if (!flexctl::fuzz::accepted<ConfigError>([&] {
        model = flexctl::config::parse_model_file(flexctl::fuzz::as_text(data, size), kName);
      })) {
    return 0;
  }
  std::string written;
  ModelFile again;
  try {
    written = flexctl::config::format_model_file(model.models, model.metadata, kName);
    again = flexctl::config::parse_model_file(written, kName);
  } catch (const ConfigError& e) {
    flexctl::fuzz::fuzz_bug("an accepted model file does not survive writing and reading",
                            e.what());
  }
  if (flexctl::config::format_model_file(again.models, again.metadata, kName) != written) {
    flexctl::fuzz::fuzz_bug("an accepted model file changes when written a second time", written);
  }
  return 0;
}
