# expect: unknown key plant.bem.length_m, did you mean plant.beam.length_m? ({file}:2)
plant.bem.length_m: 1.2
