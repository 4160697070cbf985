#pragma once

// FNV-1a 64, the checksum of the model file and the fingerprint of a configuration: not
// cryptographic, it catches edits and mix-ups, not tampering.

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string_view>

namespace flexctl::config::detail {

class Fnv1a64 {
 public:
  void text(std::string_view s) noexcept { bytes(s.data(), s.size()); }
  void bytes(const void* data, std::size_t n) noexcept {
    const auto* p = static_cast<const unsigned char*>(data);
    for (std::size_t i = 0; i < n; ++i) {
      h_ ^= p[i];
      h_ *= 1099511628211ull;
    }
  }
  /// Little-endian, so the value does not depend on the host's byte order.
  void u64(std::uint64_t v) noexcept {
    unsigned char b[8];
    for (int i = 0; i < 8; ++i) b[i] = static_cast<unsigned char>(v >> (8 * i));
    bytes(b, 8);
  }
  void real(double v) noexcept {
    std::uint64_t bits = 0;
    std::memcpy(&bits, &v, sizeof bits);
    u64(bits);
  }
  [[nodiscard]] std::uint64_t value() const noexcept { return h_; }

 private:
  std::uint64_t h_ = 14695981039346656037ull;
};

}  // namespace flexctl::config::detail
