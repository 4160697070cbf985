#include "flexctl/mpc/profile.hpp"

#include <algorithm>
#include <cassert>

#include "kernels.hpp"

namespace flexctl::mpc {

namespace {

constexpr auto kBlock = static_cast<Eigen::Index>(detail::kFarBlock);

Eigen::Index longest_horizon(const DmcModel& model) {
  int p = 0;
  for (int i = 0; i < model.n_cv(); ++i) p = std::max(p, model.cv(i).prediction_horizon);
  return p;
}

/// y[first + e] += alpha x[e] for e in [0, n) on a ring of `length` samples.
void ring_axpy(double* y, Eigen::Index length, Eigen::Index first, const double* x, double alpha,
               Eigen::Index n) noexcept {
  const Eigen::Index n1 = std::min(n, length - first);
  detail::axpy(y + first, x, alpha, static_cast<std::size_t>(n1));
  if (n1 < n) detail::axpy(y, x + n1, alpha, static_cast<std::size_t>(n - n1));
}

}  // namespace

PredictedProfiles::PredictedProfiles(const DmcModel& model)
    : model_(&model),
      length_(model.model_length() + 1),
      read_limit_(std::min(longest_horizon(model) + 1, model.model_length())),
      // Chunk c of block [tau0, tau0 + B) runs at the commit of tau0 + B + c and starts at lead
      // D + 1 + c chunk_ from tau0, i.e. D + 1 - B + c (chunk_ - 1) from that commit; it lands
      // before its first sample is read if D + 1 - B > read_limit_.
      near_(std::min(read_limit_ + kBlock, model.model_length())),
      far_count_(near_ < model.model_length() ? model.model_length() + kBlock - 1 - near_ : 0),
      chunk_((far_count_ + kBlock - 1) / kBlock),
      profile_(Eigen::MatrixXd::Zero(length_, model.n_cv())),
      bias_(Eigen::VectorXd::Zero(model.n_cv())),
      tail_(Eigen::VectorXd::Zero(model.n_cv())),
      moves_sum_(Eigen::VectorXd::Zero(model.n_mv())),
      far_coef_(Eigen::MatrixXd::Zero(far_count_ > 0 ? far_count_ + kBlock - 1 : 0,
                                      model.n_cv() * model.n_mv())),
      block_moves_(Eigen::MatrixXd::Zero(kBlock, 2 * model.n_mv())) {
  const Eigen::Index nm = model.model_length();
  for (int i = 0; i < model.n_cv(); ++i) {
    for (int j = 0; j < model.n_mv(); ++j) {
      const Eigen::VectorXd& a = model.padded(i, j);
      for (Eigen::Index x = 0; x < far_coef_.rows(); ++x) {
        const Eigen::Index d = near_ + 2 - kBlock + x;
        if (d > near_ && d <= nm) far_coef_(x, i * model.n_mv() + j) = a(d);
      }
    }
  }
}

void PredictedProfiles::reset(const Eigen::Ref<const Eigen::VectorXd>& y) noexcept {
  head_ = 0;
  phase_ = 0;
  filling_ = 0;
  block_slot_ = 0;
  profile_.setZero();
  block_moves_.setZero();
  moves_sum_.setZero();
  tail_.setZero();
  bias_ = y;
}

void PredictedProfiles::add_correction(int i, double d) noexcept { bias_(i) += d; }

void PredictedProfiles::commit(const Eigen::Ref<const Eigen::VectorXd>& du) noexcept {
  const int n_mv = model_->n_mv();
  const Eigen::Index nm = model_->model_length();
  moves_sum_ += du;
  const Eigen::Index next = head_ + 1 == length_ ? 0 : head_ + 1;
  for (int i = 0; i < model_->n_cv(); ++i) {
    double* p = profile_.col(i).data();
    double tail = tail_(i);
    for (int j = 0; j < n_mv; ++j) {
      const double* a = model_->padded(i, j).data();
      ring_axpy(p, length_, next, a + 1, du(j), near_);
      // Beyond Nm every past move of MV j adds the slope of its step model per sample (0 for a
      // held tail), so the newest sample is the previous one, completed by a_ij(Nm) du_j, plus
      // slope_ij times the sum of all moves of j: exact for any mix, and independent of the far
      // work still pending on the stored previous sample.
      tail += a[nm] * du(j) + model_->slope(i, j) * moves_sum_(j);
    }
    tail_(i) = tail;
  }
  if (far_count_ > 0) spread_far_chunk();
  for (int j = 0; j < n_mv; ++j) block_moves_(kBlock - 1 - phase_, filling_ * n_mv + j) = du(j);
  if (++phase_ == kBlock) {
    phase_ = 0;
    filling_ = 1 - filling_;
    block_slot_ = ((head_ - (kBlock - 1)) % length_ + length_) % length_;
  }
  // Shift one sample: the slot of yhat(t) becomes the new end of the horizon, t + Nm + 1, which
  // no pending far chunk reaches (they end at lead Nm + B - 1 from a block start before t - B).
  for (int i = 0; i < model_->n_cv(); ++i) profile_(head_, i) = tail_(i);
  head_ = next;
}

void PredictedProfiles::spread_far_chunk() noexcept {
  const Eigen::Index first = phase_ * chunk_;
  if (first >= far_count_) return;
  const Eigen::Index n = std::min(chunk_, far_count_ - first);
  // Sample at lead near_ + 1 + first from the block's first move.
  const Eigen::Index slot = (block_slot_ + near_ + 1 + first) % length_;
  const auto n1 = static_cast<std::size_t>(std::min(n, length_ - slot));
  const auto n2 = static_cast<std::size_t>(n) - n1;
  const int n_mv = model_->n_mv();
  const int spreading = 1 - filling_;
  for (int i = 0; i < model_->n_cv(); ++i) {
    double* p = profile_.col(i).data();
    for (int j = 0; j < n_mv; ++j) {
      const double* c = far_coef_.col(i * n_mv + j).data() + first;
      const double* w = block_moves_.col(spreading * n_mv + j).data();
      detail::block_correlate(p + slot, c, w, n1);
      if (n2 > 0) detail::block_correlate(p, c + n1, w, n2);
    }
  }
}

}  // namespace flexctl::mpc
