# expect: plant.modes (4.5) must be an integer in 1..10 ({file}:3)
plant:
  modes: 4.5
