#include "origins.hpp"

#include <cstddef>
#include <iterator>
#include <utility>

namespace flexctl::config::detail {

void Origins::record(const std::string& path, Origin origin) { origins_[path] = std::move(origin); }

void Origins::forget_below(std::string_view path) {
  const std::string prefix = std::string(path) + ".";
  for (auto it = origins_.begin(); it != origins_.end();) {
    it = it->first.starts_with(prefix) ? origins_.erase(it) : std::next(it);
  }
}

Origin Origins::of(std::string_view path) const {
  std::string p(path);
  while (true) {
    if (const auto it = origins_.find(p); it != origins_.end()) return it->second;
    const std::size_t dot = p.rfind('.');
    if (dot == std::string::npos) return {};
    p.resize(dot);
  }
}

}  // namespace flexctl::config::detail
