# expect: loop.priority (0) must be in 1..99 ({file}:3)
loop:
  priority: 0
