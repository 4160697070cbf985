# expect: plant.modes (12) must be in 1..10 ({file}:3)
plant:
  modes: 12
