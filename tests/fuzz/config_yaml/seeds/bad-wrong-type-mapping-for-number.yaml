# expect: motion.setpoint_deg (a mapping) must be a finite number in [-360, 360] [deg] ({file}:3)
motion:
  setpoint_deg: {deg: 45}
