# expect: plant.beam.length_m (.nan) must be a finite number > 0 [m], not NaN or infinite ({file}:4)
plant:
  beam:
    length_m: .nan
