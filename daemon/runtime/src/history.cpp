#include "flexctl/runtime/history.hpp"

#include <stdexcept>
#include <string>

namespace flexctl::runtime {

CycleHistory::CycleHistory(int capacity) {
  if (capacity < 1) {
    throw std::invalid_argument("supervisor.history_cycles (" + std::to_string(capacity) +
                                ") must be >= 1");
  }
  ring_.resize(static_cast<std::size_t>(capacity));
}

void CycleHistory::push(const CycleRecord& rec) noexcept {
  ring_[next_] = rec;
  next_ = next_ + 1 == ring_.size() ? 0 : next_ + 1;
  if (size_ < ring_.size()) ++size_;
}

std::vector<CycleRecord> CycleHistory::snapshot() const {
  std::vector<CycleRecord> out;
  out.reserve(size_);
  const std::size_t cap = ring_.size();
  std::size_t i = (next_ + cap - size_) % cap;
  for (std::size_t n = 0; n < size_; ++n) {
    out.push_back(ring_[i]);
    i = i + 1 == cap ? 0 : i + 1;
  }
  return out;
}

}  // namespace flexctl::runtime
