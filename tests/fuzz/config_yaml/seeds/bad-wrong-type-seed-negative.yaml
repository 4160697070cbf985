# expect: sim.seed (-1) must be an integer in 0..18446744073709551615 ({file}:3)
sim:
  seed: -1
