# expect: plant.modes ("4") must be an integer in 1..10, not a quoted string ({file}:3)
plant:
  modes: "4"
