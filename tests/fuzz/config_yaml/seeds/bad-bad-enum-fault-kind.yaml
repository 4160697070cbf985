# expect: sim.fault.kind (timeout) must be one of none|stuck|rail|nan|read_error|write_error|slow_read ({file}:4)
sim:
  fault:
    kind: timeout
