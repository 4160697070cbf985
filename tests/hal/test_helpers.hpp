#pragma once

// Shared helpers of the hal tests: parameter sets and matrix comparisons that report the worst
// element and say whether the bound is absolute or relative.

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <cmath>
#include <sstream>
#include <string>

#include "flexctl/hal/plant_params.hpp"

namespace flexctl::hal::testing {

/// The paper-simulation plant: Tables 1-3, N = 4, zeta = 1 %, PVDF on [0, 0.5] m, full K_P.
inline PlantParams paper_plant() { return PlantParams{}; }

/// The lab rig: the same mechanics, strain gauge at 0.05 m (GF 2.1, 5 V, quarter bridge, x2000).
inline PlantParams lab_rig_plant() {
  PlantParams p;
  p.vibration_sensor = VibrationSensor::kStrainGauge;
  return p;
}

/// The bare beam on the hub: no PZT films (no passive stiffness, no actuation).
inline PlantParams bare_beam(int modes) {
  PlantParams p;
  p.modes = modes;
  p.pzt.sites.clear();
  return p;
}

/// max |a - b| / max(max |b|, floor) <= tol, reporting the worst element.
inline ::testing::AssertionResult near_relative(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b,
                                                double tol, double floor = 0.0) {
  if (a.rows() != b.rows() || a.cols() != b.cols()) {
    return ::testing::AssertionFailure()
           << "shape " << a.rows() << "x" << a.cols() << " vs " << b.rows() << "x" << b.cols();
  }
  const double scale = std::max(b.cwiseAbs().maxCoeff(), floor);
  Eigen::Index r = 0;
  Eigen::Index c = 0;
  const double worst = (a - b).cwiseAbs().maxCoeff(&r, &c);
  if (scale > 0.0 && worst <= tol * scale) return ::testing::AssertionSuccess();
  if (scale == 0.0 && worst == 0.0) return ::testing::AssertionSuccess();
  std::ostringstream os;
  os.precision(17);
  os << "relative error " << worst / scale << " > " << tol << " at (" << r << "," << c
     << "): " << a(r, c) << " vs " << b(r, c) << " (scale " << scale << ")";
  return ::testing::AssertionFailure() << os.str();
}

}  // namespace flexctl::hal::testing
