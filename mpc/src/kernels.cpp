#include "kernels.hpp"

namespace flexctl::mpc::detail {

// The avx2 clone has no FMA (a separate target flag), so every clone rounds alike.
__attribute__((target_clones("avx2", "default"))) void axpy(
    double* __restrict y, const double* __restrict x, double alpha, std::size_t n) noexcept {
  for (std::size_t i = 0; i < n; ++i) y[i] += alpha * x[i];
}

}  // namespace flexctl::mpc::detail
