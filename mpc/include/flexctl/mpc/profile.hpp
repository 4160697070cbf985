#pragma once

/// @file
/// The predicted-output profiles of one DMC controller (Eqs. 28-31 in recursive form): for each
/// CV, yhat(t + k | moves up to t - 1) for the leads k the controller reads, built from the step
/// models of its MVs, the accumulated disturbance corrections and the tail rule beyond Nm.

#include <Eigen/Core>
#include <cassert>

#include "flexctl/mpc/dmc_model.hpp"

namespace flexctl::mpc {

/// Owns the profiles of all CVs of one controller. Sized from the model at construction (may
/// allocate); every other method is noexcept and allocation-free, and `commit` does the same
/// work every sample: nothing is deferred into a burst.
///
/// Each CV's profile is a ring of Nm + 1 samples (stored without the corrections, which are one
/// scalar bias) plus a scalar tail: the exact value of the newest sample t + Nm, which the tail
/// rule extends every sample. A move du_j(t) adds a_ij(d) du_j(t) to sample t + d, d = 1..Nm,
/// split at D = min(R + B, Nm), with R = read_limit() and B = 8 moves per block:
/// - the near part d <= D (max P + 9 samples per pair) is added at the commit of the move;
/// - the far part d > D of the B moves of a block is added over the B commits after the block
///   completes, one chunk of ceil((Nm + B - 1 - D) / B) samples per commit, nearest first. The
///   first chunk starts at lead D + 1 - B from the commit that runs it, so every sample is
///   complete before it comes within R of the present; within a chunk the B moves are summed per
///   sample in registers (one read and write of each far sample per block instead of per move,
///   coefficients from a 3 kB slice), which makes the work compute-bound instead of bound by
///   L2 bandwidth: about Nm multiply-adds per pair per sample either way.
///
/// So at(i, k) equals the direct form of Eq. 29 up to rounding for 0 <= k <= read_limit().
/// Farther samples may still lack the far part of the last 2 B - 1 moves, so `at` does not
/// expose them.
class PredictedProfiles {
 public:
  explicit PredictedProfiles(const DmcModel& model);

  /// Every sample of every CV's profile equals y (n_cv); no past moves, no pending far work.
  /// @note Real-time safe (O(n_cv Nm)).
  void reset(const Eigen::Ref<const Eigen::VectorXd>& y) noexcept;

  /// Adds d to every sample of CV i's profile (Eq. 31). @note Real-time safe.
  void add_correction(int i, double d) noexcept;

  /// yhat_i(t + k | t - 1) for 0 <= k <= read_limit(). @note Real-time safe.
  [[nodiscard]] double at(int i, Eigen::Index k) const noexcept {
    assert(k >= 0 && k <= read_limit_);
    Eigen::Index r = head_ + k;
    if (r >= length_) r -= length_;
    return profile_(r, i) + bias_(i);
  }

  /// Longest lead `at` accepts: min(max_i P_i + 1, Nm) [samples].
  [[nodiscard]] Eigen::Index read_limit() const noexcept { return read_limit_; }

  /// Adds the step responses of the applied moves du (n_mv) and advances one sample.
  /// @note Real-time safe.
  void commit(const Eigen::Ref<const Eigen::VectorXd>& du) noexcept;

 private:
  void spread_far_chunk() noexcept;

  const DmcModel* model_;
  Eigen::Index length_;          // Nm + 1 samples per profile ring
  Eigen::Index read_limit_;      // largest k of at()
  Eigen::Index near_;            // D: leads applied at commit; far part d = D+1..Nm deferred
  Eigen::Index far_count_;       // profile samples one block's far part touches, 0 if D = Nm
  Eigen::Index chunk_;           // far samples per commit, ceil(far_count_ / B)
  Eigen::Index head_ = 0;        // ring index of yhat(t|.)
  Eigen::Index phase_ = 0;       // moves recorded in the block being filled
  int filling_ = 0;              // which half of block_moves_ is being filled
  Eigen::Index block_slot_ = 0;  // ring index of the first move time of the block being spread
  Eigen::MatrixXd profile_;      // length_ x n_cv, stored without the bias
  Eigen::VectorXd bias_;         // n_cv: accumulated corrections
  Eigen::VectorXd tail_;         // n_cv: newest sample t + Nm, complete for moves up to t - 1
  Eigen::VectorXd moves_sum_;    // n_mv: sum of all committed moves (drives the tails)
  // (far_count_ + B - 1) x (n_cv n_mv), column i n_mv + j: a_ij(D + 2 - B + x) at row x, zero
  // outside D < d <= Nm, so one kernel covers the ramp-in and ramp-out of a block.
  Eigen::MatrixXd far_coef_;
  // B x (2 n_mv): the block being filled and the block being spread, newest move first.
  Eigen::MatrixXd block_moves_;
};

}  // namespace flexctl::mpc
