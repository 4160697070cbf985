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
  const auto write = [](const ModelFile& m) {
    return flexctl::config::format_model_file(m.models, m.metadata, kName);
  };
  std::string written;
  try {
    written = write(model);
  } catch (const ConfigError& e) {
    flexctl::fuzz::fuzz_bug("the writer refuses a model file the reader accepted", e.what());
  }
  flexctl::fuzz::expect_round_trip<ConfigError>(
      written,
      [](const std::string& text) { return flexctl::config::parse_model_file(text, kName); }, write,
      "an accepted model file, written");
  return 0;
}
