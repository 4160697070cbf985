#pragma once

/// @file
/// Private: where each key's value came from, so that a rule involving several keys can blame
/// the one set most recently.

#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <string_view>

namespace flexctl::config::detail {

/// Precedence of where a value came from (later layers win, and are blamed first).
enum class Layer : std::uint8_t { kDefault, kPreset, kFile, kOverride };

struct Origin {
  Layer layer = Layer::kDefault;
  std::string where;  ///< "rig.yaml:41", "--set plant.modes=12"; empty for struct defaults
};

/// The origin of every key path a layer set.
class Origins {
 public:
  /// `path` was set at `origin` (a later call for the same path wins).
  void record(const std::string& path, Origin origin);
  /// Forgets the paths below `path`: its elements, when a list is replaced as a whole.
  void forget_below(std::string_view path);
  /// Where the value at `path` came from: its own origin or that of the nearest enclosing path
  /// that was set as a whole (a replaced list); the default Origin if no layer set it.
  [[nodiscard]] Origin of(std::string_view path) const;

 private:
  std::map<std::string, Origin, std::less<>> origins_;
};

}  // namespace flexctl::config::detail
