#pragma once

#include <cstddef>

namespace flexctl::mpc::detail {

/// y[0..n) += alpha * x[0..n): the near part of a move, applied at once to the few profile
/// samples inside the read window (about max P + kFarBlock per pair). Compiled for AVX2 as well
/// and dispatched once at load time; the choice never changes the arithmetic order of an
/// element. @note Real-time safe.
void axpy(double* y, const double* x, double alpha, std::size_t n) noexcept;

/// Moves per deferred block B of the predicted profiles: the far part of B moves is applied
/// together, so each far profile sample is read and written once per B samples instead of once
/// per move. The arithmetic per sample is the same for any B; fewer moves leave the kernel bound
/// by profile traffic, more spill the broadcast moves out of AVX2's 16 vector registers, and 8
/// is fastest between the two (docs/benchmarks.md, "Profile kernel").
/// The exact read window grows by B samples (see PredictedProfiles).
inline constexpr std::size_t kFarBlock = 8;

/// y[e] += sum_{q < kFarBlock} c[e + q] * w[q] for e in [0, n), the sum taken in increasing q
/// for every element: the far part of one block of moves (w the moves, newest first, c the
/// step coefficients zero-padded outside the far range; c holds n + kFarBlock - 1 entries).
/// Register-blocked along e, so y is read and written once and c comes from L1: compute-bound
/// where one axpy per move is bound by L2 bandwidth. Every clone rounds alike (no FMA, and
/// the scalar remainder sums in the same order as the vector lanes).
/// @note Real-time safe.
void block_correlate(double* y, const double* c, const double* w, std::size_t n) noexcept;

}  // namespace flexctl::mpc::detail
