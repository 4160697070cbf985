# expect: unknown key controller.setpoint_deg, did you mean motion.setpoint_deg? ({file}:4)
controller:
  scheme: MP
  setpoint_deg: 30
