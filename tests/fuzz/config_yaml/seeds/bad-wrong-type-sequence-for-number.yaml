# expect: plant.beam.length_m (a sequence) must be a finite number > 0 [m] ({file}:3)
plant:
  beam: {length_m: [1, 2]}
