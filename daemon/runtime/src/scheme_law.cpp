#include "flexctl/runtime/scheme_law.hpp"

#include <array>
#include <cstddef>
#include <limits>

namespace flexctl::runtime {

namespace {

const std::array<std::string_view, mpc::kDmcStatusCount> kDmcStatusNames = {
    mpc::to_string(mpc::DmcStatus::kUnconstrained), mpc::to_string(mpc::DmcStatus::kConstrained),
    mpc::to_string(mpc::DmcStatus::kIterationLimit),
    mpc::to_string(mpc::DmcStatus::kNonFiniteInput)};

}  // namespace

void SchemeLaw::reset(const mpc::Vec2& y, const mpc::Vec2& u_held) noexcept {
  scheme_->reset(y, u_held);
}

LawOutcome SchemeLaw::update(const mpc::Vec2& y, mpc::Vec2& u) noexcept {
  const mpc::DmcStatus s = scheme_->update(y, u);
  LawOutcome out;
  out.status = static_cast<std::uint8_t>(s);
  out.iterations = scheme_->last_qp_iterations();
  out.solver_limit = s == mpc::DmcStatus::kIterationLimit;
  if (s == mpc::DmcStatus::kNonFiniteInput) {
    out.fault = {.fault = Fault::kNonFiniteInput,
                 .value = std::numeric_limits<double>::quiet_NaN()};
  }
  return out;
}

void SchemeLaw::commit(const mpc::Vec2& u_applied) noexcept { scheme_->commit(u_applied); }

std::span<const std::string_view> SchemeLaw::status_names() const noexcept {
  return kDmcStatusNames;
}

}  // namespace flexctl::runtime
