# expect: duplicate key plant.beam.length_m (first at line 4) ({file}:5)
plant:
  beam:
    length_m: 1
    length_m: 1.2
