#include "errors.hpp"

#include "flexctl/config/config.hpp"

namespace flexctl::config::detail {

void fail_at(const Source& source, int line, const std::string& message) {
  throw ConfigError(message + " (" + source.at(line) + ")");
}

YamlNode parse_document(std::string_view text, const Source& source, std::size_t max_bytes) {
  try {
    return parse_yaml(text, source, max_bytes);
  } catch (const YamlError& e) {
    // what() already ends in the location, in the shape fail_at writes.
    throw ConfigError(e.what());
  }
}

}  // namespace flexctl::config::detail
