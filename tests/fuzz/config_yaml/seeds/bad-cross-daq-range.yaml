# expect: daq.strain_in.min_v (5) must be < daq.strain_in.max_v (-5) ({file}:3)
daq:
  strain_in: {min_v: 5, max_v: -5}
