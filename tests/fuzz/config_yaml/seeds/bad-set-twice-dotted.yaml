# expect: plant.modes is set twice; first at line 2 ({file}:4)
plant.modes: 4
plant:
  modes: 5
