# expect: daq.theta_in.min_v (-.Inf) must be a finite number [V], not NaN or infinite ({file}:3)
daq:
  theta_in: {min_v: -.Inf}
