# expect: amplifiers.pzt.limit_v (.inf) must be a finite number > 0 [V], not NaN or infinite ({file}:4)
amplifiers:
  pzt:
    limit_v: .inf
