#include "kernels.hpp"

#include <cstring>

namespace flexctl::mpc::detail {

namespace {

// Four doubles as a GCC vector: one ymm register in the avx2 clone, two xmm in the default one.
// Lane-wise arithmetic, so both clones round every element the same way.
typedef double Vec4 __attribute__((vector_size(32)));

// By reference: a vector passed or returned by value would change the ABI between the clones.
inline void load(Vec4& v, const double* p) noexcept { std::memcpy(&v, p, sizeof v); }
inline void store(double* p, const Vec4& v) noexcept { std::memcpy(p, &v, sizeof v); }

}  // namespace

// The avx2 clone has no FMA (a separate target flag), so every clone rounds alike.
__attribute__((target_clones("avx2", "default"))) void axpy(double* __restrict y,
                                                            const double* __restrict x,
                                                            double alpha, std::size_t n) noexcept {
  for (std::size_t i = 0; i < n; ++i) y[i] += alpha * x[i];
}

__attribute__((target_clones("avx2", "default"))) void block_correlate(double* __restrict y,
                                                                       const double* __restrict c,
                                                                       const double* __restrict w,
                                                                       std::size_t n) noexcept {
  constexpr std::size_t B = kFarBlock;
  Vec4 wb[B];
  for (std::size_t q = 0; q < B; ++q) wb[q] = Vec4{w[q], w[q], w[q], w[q]};
  std::size_t e = 0;
  // One vector of four samples per step: the B adds of a sample form a dependent chain, but the
  // steps are independent and the out-of-order core overlaps them, which is faster than two or
  // four accumulators per step: those spill the broadcast moves out of AVX2's 16 registers
  // (docs/benchmarks.md, "Profile kernel").
  for (; e + 4 <= n; e += 4) {
    Vec4 a, cq;
    load(a, y + e);
#pragma GCC unroll 8
    for (std::size_t q = 0; q < B; ++q) {
      load(cq, c + e + q);
      a += cq * wb[q];
    }
    store(y + e, a);
  }
  for (; e < n; ++e) {
    double a = y[e];
    for (std::size_t q = 0; q < B; ++q) a += c[e + q] * w[q];
    y[e] = a;
  }
}

}  // namespace flexctl::mpc::detail
