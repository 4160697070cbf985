#pragma once

/// @file
/// Private: "did you mean" for what a user misspelt: a key, a key of a PZT site, a choice.

#include <string>
#include <string_view>

#include "fields.hpp"

namespace flexctl::config::detail {

/// "unknown key P, did you mean Q?" for a path that names no key or section. Suggests, in order:
/// a close sibling, the same key name in another section, the closest full path; else lists the
/// keys of the deepest valid section. Without a location.
[[nodiscard]] std::string unknown_key_message(const std::string& path);

/// The same for `name` below the site element `element` (`plant.pzt.sites.1`).
[[nodiscard]] std::string unknown_site_key_message(const std::string& element,
                                                   std::string_view name);

/// "; did you mean X?" when `text` is close to one of `choices`, else "".
[[nodiscard]] std::string choice_suggestion(std::string_view text, Choices choices);

}  // namespace flexctl::config::detail
