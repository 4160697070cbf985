#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>
#include <unsupported/Eigen/MatrixFunctions>

#include "flexctl/hal/beam_model.hpp"

namespace flexctl::hal {

ZohPlant discretise_zoh(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, double dt_s) {
  if (!(dt_s > 0.0) || !std::isfinite(dt_s)) {
    std::ostringstream os;
    os << "discretise_zoh: dt_s (" << dt_s << ") must be finite and > 0";
    throw std::invalid_argument(os.str());
  }
  if (A.rows() != A.cols() || B.rows() != A.rows() || A.rows() == 0) {
    std::ostringstream os;
    os << "discretise_zoh: A (" << A.rows() << " x " << A.cols() << ") must be square and B ("
       << B.rows() << " x " << B.cols() << ") must have as many rows";
    throw std::invalid_argument(os.str());
  }
  if (!A.allFinite() || !B.allFinite()) {
    throw std::invalid_argument("discretise_zoh: A and B must be finite");
  }
  const Eigen::Index n = A.rows();
  const Eigen::Index m = B.cols();
  // expm([[A, B], [0, 0]] dt) = [[e^(A dt), int_0^dt e^(A s) ds B], [0, I]]: exact ZOH for any A,
  // singular (rigid mode) or not, by Pade scaling-and-squaring.
  Eigen::MatrixXd aug = Eigen::MatrixXd::Zero(n + m, n + m);
  aug.topLeftCorner(n, n) = A * dt_s;
  aug.topRightCorner(n, m) = B * dt_s;
  const Eigen::MatrixXd e = aug.exp();
  ZohPlant z;
  z.Ad = e.topLeftCorner(n, n);
  z.Bd = e.topRightCorner(n, m);
  z.dt_s = dt_s;
  return z;
}

Eigen::MatrixXd step_responses(const BeamModel& model, PlantInput input, double ts_s, int n) {
  if (input != kMotorInput && input != kPztInput) {
    throw std::invalid_argument("step_responses: input (" + std::to_string(input) +
                                ") must be kMotorInput or kPztInput");
  }
  if (n < 0) {
    throw std::invalid_argument("step_responses: n (" + std::to_string(n) + ") must be >= 0");
  }
  const ZohPlant z = discretise_zoh(model.A(), model.B(), ts_s);
  const Eigen::VectorXd bu = z.Bd.col(input);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(model.n_states());
  Eigen::VectorXd next(model.n_states());
  Eigen::MatrixXd y(n, 2);
  for (int k = 0; k < n; ++k) {
    next.noalias() = z.Ad * x;
    next += bu;
    x.swap(next);
    y.row(k).noalias() = (model.C() * x).transpose();
  }
  return y;
}

}  // namespace flexctl::hal
