#pragma once

/// @file
/// The last N cycle records, kept for the fault report.

#include <cstddef>
#include <vector>

#include "flexctl/runtime/record.hpp"

namespace flexctl::runtime {

/// The last N cycle records, oldest overwritten; preallocated at construction.
class CycleHistory {
 public:
  /// @throws std::invalid_argument when capacity < 1 (`supervisor.history_cycles`).
  explicit CycleHistory(int capacity);

  /// @note Real-time safe: copies into the preallocated ring.
  void push(const CycleRecord& rec) noexcept;
  /// Records held, oldest first. @note Not real-time safe (allocates the result).
  [[nodiscard]] std::vector<CycleRecord> snapshot() const;
  [[nodiscard]] std::size_t size() const noexcept { return size_; }
  [[nodiscard]] std::size_t capacity() const noexcept { return ring_.size(); }

 private:
  std::vector<CycleRecord> ring_;
  std::size_t next_ = 0;
  std::size_t size_ = 0;
};

}  // namespace flexctl::runtime
