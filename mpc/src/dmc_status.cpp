#include "flexctl/mpc/dmc_status.hpp"

namespace flexctl::mpc {

std::string_view to_string(DmcStatus s) noexcept {
  switch (s) {
    case DmcStatus::kUnconstrained:
      return "unconstrained";
    case DmcStatus::kConstrained:
      return "constrained";
    case DmcStatus::kIterationLimit:
      return "iteration_limit";
    case DmcStatus::kNonFiniteInput:
      return "non_finite_input";
  }
  return "unknown";
}

}  // namespace flexctl::mpc
