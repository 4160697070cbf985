#include "errors.hpp"

#include "flexctl/config/config.hpp"

namespace flexctl::config::detail {

YamlNode parse_document(std::string_view text, const Source& source) {
  try {
    return parse_yaml(text, source);
  } catch (const YamlError& e) {
    // what() already ends in the location, as the config layer's own located messages do.
    throw ConfigError(e.what());
  }
}

}  // namespace flexctl::config::detail
