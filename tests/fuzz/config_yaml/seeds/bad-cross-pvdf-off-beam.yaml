# expect: plant.pvdf.end_m (1.5) must be <= plant.beam.length_m (1) ({file}:5)
preset: paper-simulation
plant:
  pvdf:
    end_m: 1.5
