# expect: unknown key plant.beam.lenght_m, did you mean plant.beam.length_m? ({file}:4)
plant:
  beam:
    lenght_m: 1.2
