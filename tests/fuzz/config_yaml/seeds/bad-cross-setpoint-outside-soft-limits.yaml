# expect: motion.setpoint_deg (105) must lie within controller.constraints.theta_min_deg..theta_max_deg (-10..100) while controller.constraints.enabled is true ({file}:3)
motion:
  setpoint_deg: 105
