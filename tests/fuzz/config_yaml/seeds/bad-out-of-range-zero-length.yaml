# expect: plant.beam.length_m (0) must be > 0 [m] ({file}:4)
plant:
  beam:
    length_m: 0
