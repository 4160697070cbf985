// The setpoint rules (check_setpoint) on their own, and config validation applying exactly them.

#include "flexctl/config/setpoint.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <limits>
#include <random>
#include <string>
#include <vector>

#include "config_test_util.hpp"
#include "fields.hpp"
#include "flexctl/config/config.hpp"

namespace flexctl::config {
namespace {

using test::load_error;
using test::set_request;
using ::testing::AnyOf;
using ::testing::StartsWith;

/// Limits as in lab-rig: the supervisor trips beyond 120 deg, soft joint limits -10..100 deg.
class SetpointRules : public ::testing::Test {
 protected:
  SetpointRules() {
    config_.supervisor.theta_limit_deg = 120.0;
    config_.controller.constraints.enabled = true;
    config_.controller.constraints.theta_min_deg = -10.0;
    config_.controller.constraints.theta_max_deg = 100.0;
  }

  Config config_;
};

TEST_F(SetpointRules, InsideEveryLimitIsOk) {
  const SetpointCheck check = check_setpoint(config_, 45.0);
  EXPECT_TRUE(check.ok());
  EXPECT_FALSE(check.beyond_theta_limit);
  EXPECT_FALSE(check.outside_constraints);
}

TEST_F(SetpointRules, ConstraintLimitsAreInsideTheInterval) {
  EXPECT_TRUE(check_setpoint(config_, -10.0).ok());
  EXPECT_TRUE(check_setpoint(config_, 100.0).ok());
  EXPECT_TRUE(check_setpoint(config_, 100.5).outside_constraints);
  EXPECT_TRUE(check_setpoint(config_, -10.5).outside_constraints);
  EXPECT_FALSE(check_setpoint(config_, 100.5).beyond_theta_limit);
}

TEST_F(SetpointRules, TheSupervisorLimitItselfIsBeyond) {
  config_.controller.constraints.enabled = false;
  EXPECT_TRUE(check_setpoint(config_, 119.5).ok());
  EXPECT_TRUE(check_setpoint(config_, 120.0).beyond_theta_limit);
  EXPECT_TRUE(check_setpoint(config_, -120.0).beyond_theta_limit);
  EXPECT_FALSE(check_setpoint(config_, 120.0).outside_constraints);
}

TEST_F(SetpointRules, DisabledConstraintsDoNotLimit) {
  config_.controller.constraints.enabled = false;
  EXPECT_TRUE(check_setpoint(config_, 110.0).ok());
}

TEST_F(SetpointRules, BothRulesCanBreakAtOnce) {
  const SetpointCheck check = check_setpoint(config_, 150.0);
  EXPECT_TRUE(check.beyond_theta_limit);
  EXPECT_TRUE(check.outside_constraints);
  EXPECT_FALSE(check.ok());
}

TEST_F(SetpointRules, NanBreaksTheSupervisorRule) {
  const SetpointCheck check = check_setpoint(config_, std::numeric_limits<double>::quiet_NaN());
  EXPECT_TRUE(check.beyond_theta_limit);
  EXPECT_FALSE(check.ok());
}

TEST_F(SetpointRules, TheConfiguredSetpointIsNotRead) {
  config_.motion.setpoint_deg = 1000.0;
  EXPECT_TRUE(check_setpoint(config_, 45.0).ok());
  config_.motion.setpoint_deg = 45.0;
  EXPECT_FALSE(check_setpoint(config_, 1000.0).ok());
}

// Validation of motion.setpoint_deg refuses exactly the setpoints check_setpoint refuses.
TEST(SetpointValidation, RefusesExactlyWhatTheRulesRefuse) {
  const Config base = load({});
  ASSERT_TRUE(base.controller.constraints.enabled) << "lab-rig exercises both rules";
  std::vector<double> setpoints = {-130.0, -120.0, -10.0, 0.0, 45.0, 100.0, 110.0, 119.0, 120.0};
  std::mt19937 rng{42};
  std::uniform_real_distribution<double> angle(-180.0, 180.0);
  for (int i = 0; i < 40; ++i) setpoints.push_back(angle(rng));
  for (const double sp : setpoints) {
    const LoadRequest request = set_request({"motion.setpoint_deg=" + detail::format_real(sp)});
    if (check_setpoint(base, sp).ok()) {
      EXPECT_EQ(load(request).motion.setpoint_deg, sp);
    } else {
      EXPECT_THAT(load_error(request),
                  AnyOf(StartsWith("motion.setpoint_deg ("), StartsWith("|motion.setpoint_deg| (")))
          << sp;
    }
  }
}

// When both rules break, validation reports the soft limits first (the service words its own).
TEST(SetpointValidation, ReportsTheSoftLimitsFirst) {
  EXPECT_THAT(load_error(set_request({"motion.setpoint_deg=150"})),
              StartsWith("motion.setpoint_deg (150) must lie within "
                         "controller.constraints.theta_min_deg..theta_max_deg (-10..100)"));
  EXPECT_THAT(
      load_error(set_request({"motion.setpoint_deg=150", "controller.constraints.enabled=false"})),
      StartsWith("|motion.setpoint_deg| (150) must be < supervisor.theta_limit_deg (120)"));
}

}  // namespace
}  // namespace flexctl::config
