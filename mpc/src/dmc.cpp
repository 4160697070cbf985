#include "flexctl/mpc/dmc.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "flexctl/mpc/constrained.hpp"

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
  pdt_ak_ = Eigen::VectorXd::Zero(model.rows());
  pdt_growth_ = Eigen::VectorXd::Zero(model.rows());
  for (int i = 0; i < model.n_cv(); ++i) {
    const CvSpec& cv = model.cv(i);
    if (!(cv.pdt_alpha > 0.0)) continue;
    for (int k = 1; k <= cv.prediction_horizon; ++k) {
      const Eigen::Index row = model.row_offset(i) + k - 1;
      pdt_ak_(row) = std::pow(cv.pdt_alpha, k);
      const double x = -static_cast<double>(k) * std::log(cv.pdt_alpha);
      pdt_growth_(row) = 1.0 + x;
    }
  }
  for (int i = 0; i < model.n_cv(); ++i) {
    bool integ = false;
    for (int j = 0; j < model.n_mv(); ++j) integ = integ || model.slope(i, j) != 0.0;
    integrating_.push_back(integ);
  }
}

DmcController::DmcController(const DmcModel& model, DisturbanceObserver& observer,
                             std::vector<int> observed_cvs)
    : DmcController(model, Correction::kBias) {
  correction_ = Correction::kObserver;
  observer_ = &observer;
  observed_ = std::move(observed_cvs);
  r_ = Eigen::VectorXd::Zero(observer.n_cv());
  bias_sum_ = Eigen::VectorXd::Zero(model.n_cv());
  auto fail = [&](const std::string& what) {
    throw std::invalid_argument("observer correction: " + what);
  };
  if (observed_.size() != static_cast<std::size_t>(model.n_cv())) {
    fail(std::to_string(observed_.size()) + " entries in observed_cvs for " +
         std::to_string(model.n_cv()) + " CVs");
  }
  std::vector<bool> seen(static_cast<std::size_t>(observer.n_cv()), false);
  for (std::size_t i = 0; i < observed_.size(); ++i) {
    const int o = observed_[i];
    if (o < -1 || o >= observer.n_cv() || (o >= 0 && seen[static_cast<std::size_t>(o)])) {
      fail("CV " + std::to_string(i) + " maps to observer output " + std::to_string(o) +
           " (observer has " + std::to_string(observer.n_cv()) + ", each used once)");
    }
    if (o >= 0) {
      seen[static_cast<std::size_t>(o)] = true;
      if (observer.horizon() < model.cv(static_cast<int>(i)).prediction_horizon) {
        fail("observer horizon " + std::to_string(observer.horizon()) + " is shorter than CV " +
             std::to_string(i) + "'s prediction horizon " +
             std::to_string(model.cv(static_cast<int>(i)).prediction_horizon));
      }
    }
  }
  if (std::find(seen.begin(), seen.end(), false) != seen.end()) {
    fail("an observer output is not mapped to any CV");
  }
}

void DmcController::constrain(ConstrainedDmc& constrained) {
  if (&constrained.model() != model_) {
    throw std::invalid_argument("DmcController::constrain: the solver is built on another model");
  }
  constrained_ = &constrained;
}

DmcStatus DmcController::update(const Eigen::Ref<const Eigen::VectorXd>& y,
                                const Eigen::Ref<const Eigen::VectorXd>& y_sp,
                                const Eigen::Ref<const Eigen::VectorXd>& u_prev,
                                Eigen::Ref<Eigen::VectorXd> du) noexcept {
  correct(y);
  if (constrained_ == nullptr) {
    iterations_ = 0;
    compute(y, y_sp, du);
    return DmcStatus::kUnconstrained;
  }
  compute_error(y, y_sp);
  const DmcStatus status = constrained_->solve(e_, f_, u_prev, du);
  iterations_ = constrained_->iterations();
  return status;
}

void DmcController::reset(const Eigen::Ref<const Eigen::VectorXd>& y) noexcept {
  profiles_.reset(y);
  if (constrained_ != nullptr) constrained_->reset();
  iterations_ = 0;
  if (observer_ != nullptr) observer_->reset();
  d_.setZero();
  bias_sum_.setZero();
  ramp_.setZero();
  e_.setZero();
  f_.setZero();
}

void DmcController::correct(const Eigen::Ref<const Eigen::VectorXd>& y) noexcept {
  for (int i = 0; i < model_->n_cv(); ++i) {
    d_(i) = y(i) - profiles_.at(i, 0);
    profiles_.add_correction(i, d_(i));
    const int o = observed(i);
    if (o >= 0) {
      // Every bias added so far shifted the whole profile alike, so y - (profile - their sum)
      // is the deviation from the pure effect of the committed moves: the observer's input.
      bias_sum_(i) += d_(i);
      r_(o) = bias_sum_(i);
    } else if (correction_ == Correction::kSlope && integrating_[static_cast<std::size_t>(i)]) {
      ramp_(i) += kRampFilterGain * (d_(i) - ramp_(i));
    }
  }
  // A non-finite r leaves the estimate untouched; the scheme never passes one.
  if (observer_ != nullptr) static_cast<void>(observer_->update(r_));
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
    const int o = observed(i);
    // Observed CVs: the bias holds the present deviation and the observer adds how it will
    // change, C ((A^k - I) z + Gamma_k B_m w): a ramp under a constant input disturbance.
    // Otherwise the slope correction's ramp (0 for the bias correction).
    const double* corr = o >= 0 ? observer_->corrections(o) : nullptr;
    const double corr0 = o >= 0 ? corr[0] : 0.0;
    const double ramp = ramp_(i);
    for (int k = 1; k <= cv.prediction_horizon; ++k) {
      const Eigen::Index row = off + k - 1;
      const double f = o >= 0 ? profiles_.at(i, k) + corr[k] - corr0
                              : profiles_.at(i, k) + static_cast<double>(k) * ramp;
      f_(row) = f;
      e_(row) = pdt(cv, row, y(i), y_sp(i)) - f;
    }
  }
}

void DmcController::commit(const Eigen::Ref<const Eigen::VectorXd>& du) noexcept {
  profiles_.commit(du);
  if (observer_ != nullptr) observer_->advance();
}

}  // namespace flexctl::mpc
