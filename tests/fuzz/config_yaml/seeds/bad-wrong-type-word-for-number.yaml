# expect: loop.period_ms (fast) must be a finite number in (0, 1000] [ms] ({file}:3)
loop:
  period_ms: fast
