# expect: unknown key sim.xyzzy_frobnicate; keys under sim: substep_ms, seed, noise, motor_disturbance_v, motor_disturbance_start_s, fault ({file}:3)
sim:
  xyzzy_frobnicate: 1
