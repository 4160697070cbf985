#pragma once

/// @file
/// Private: one YAML value into one field of the table, with its type and range checked.

#include <string>

#include "fields.hpp"
#include "yaml_tree.hpp"

namespace flexctl::config::detail {

/// Parses `node` into `field` of `root` (a Config or a PztSite); `path` names the key in messages.
/// @throws ConfigError naming the key, the value as written and what the key accepts, located
/// at the value's line in `source`.
template <class Root>
void assign(Root& root, const Field<Root>& field, const std::string& path, const YamlNode& node,
            const Source& source);

}  // namespace flexctl::config::detail
