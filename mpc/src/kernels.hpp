#pragma once

#include <cstddef>

namespace flexctl::mpc::detail {

/// y[0..n) += alpha * x[0..n). The profile update is the only O(Nm) work of a DMC sample
/// (3000 coefficients per pair on the rig), so it is compiled for AVX2 as well and dispatched
/// once at load time; the choice never changes the arithmetic order of an element.
/// @note Real-time safe.
void axpy(double* y, const double* x, double alpha, std::size_t n) noexcept;

}  // namespace flexctl::mpc::detail
