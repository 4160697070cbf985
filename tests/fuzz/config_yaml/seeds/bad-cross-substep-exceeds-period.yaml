# expect: sim.substep_ms (2) must be <= loop.period_ms (1) ({file}:5)
loop:
  period_ms: 1
sim:
  substep_ms: 2
