# expect: |motion.setpoint_deg| (130) must be < supervisor.theta_limit_deg (120) ({file}:4)
preset: paper-simulation
motion:
  setpoint_deg: -130
