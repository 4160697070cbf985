# expect: sim.motor_disturbance_v (1e999) must be a finite number [V] (it is beyond the range of a double) ({file}:3)
sim:
  motor_disturbance_v: 1e999
