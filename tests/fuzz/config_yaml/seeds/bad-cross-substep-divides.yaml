# expect: sim.substep_ms (3) must divide loop.period_ms (10) into whole sub-steps (it gives 3.33333333333333) ({file}:3)
sim:
  substep_ms: 3
