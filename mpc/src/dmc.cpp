#include "flexctl/mpc/dmc.hpp"

#include <stdexcept>

namespace flexctl::mpc {

namespace {
// Per-sample weight of the newest d in the ramp estimate of the slope correction: the one-step
// error of an integrating CV under an input disturbance settles to the ramp's slope; averaging
// over ~10 samples (100 ms at Ts = 10 ms) keeps sensor noise from being extrapolated over P.
constexpr double kRampFilterGain = 0.1;
}  // namespace

DmcController::DmcController(const DmcModel& model, Correction correction)
    : model_(&model),
      profiles_(model),
      correction_(correction),
      d_(Eigen::VectorXd::Zero(model.n_cv())),
      ramp_(Eigen::VectorXd::Zero(model.n_cv())),
      e_(Eigen::VectorXd::Zero(model.rows())),
      f_(Eigen::VectorXd::Zero(model.rows())) {
  if (correction == Correction::kObserver) {
    throw std::invalid_argument("the observer correction is built by the scheme, not here");
  }
  for (int i = 0; i < model.n_cv(); ++i) {
    bool integ = false;
    for (int j = 0; j < model.n_mv(); ++j) integ = integ || model.slope(i, j) != 0.0;
    integrating_.push_back(integ);
  }
}

void DmcController::reset(const Eigen::Ref<const Eigen::VectorXd>& y) noexcept {
  profiles_.reset(y);
  d_.setZero();
  ramp_.setZero();
  e_.setZero();
  f_.setZero();
}

double DmcController::predicted(int i, Eigen::Index k) const noexcept { return profiles_.at(i, k); }

void DmcController::correct(const Eigen::Ref<const Eigen::VectorXd>& y) noexcept {
  for (int i = 0; i < model_->n_cv(); ++i) {
    d_(i) = y(i) - profiles_.at(i, 0);
    profiles_.add_correction(i, d_(i));
    if (correction_ == Correction::kSlope && integrating_[static_cast<std::size_t>(i)]) {
      ramp_(i) += kRampFilterGain * (d_(i) - ramp_(i));
    }
  }
}

void DmcController::compute(const Eigen::Ref<const Eigen::VectorXd>& y,
                            const Eigen::Ref<const Eigen::VectorXd>& y_sp,
                            Eigen::Ref<Eigen::VectorXd> du) noexcept {
  compute_error(y, y_sp);
  du.noalias() = model_->first_move_gain() * e_;
}

void DmcController::compute_error(const Eigen::Ref<const Eigen::VectorXd>& y,
                                  const Eigen::Ref<const Eigen::VectorXd>& y_sp) noexcept {
  for (int i = 0; i < model_->n_cv(); ++i) {
    const CvSpec& cv = model_->cv(i);
    const Eigen::Index off = model_->row_offset(i);
    for (int k = 1; k <= cv.prediction_horizon; ++k) {
      const double f = predicted(i, k) + static_cast<double>(k) * ramp_(i);
      f_(off + k - 1) = f;
      e_(off + k - 1) = pdt_value(cv.pdt_shape, cv.pdt_alpha, k, y(i), y_sp(i)) - f;
    }
  }
}

void DmcController::commit(const Eigen::Ref<const Eigen::VectorXd>& du) noexcept {
  profiles_.commit(du);
}

}  // namespace flexctl::mpc
