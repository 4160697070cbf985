# expect: plant.beam.length_m has no value: expected a finite number > 0 [m] ({file}:4)
plant:
  beam:
    length_m:
    width_m: 0.035
