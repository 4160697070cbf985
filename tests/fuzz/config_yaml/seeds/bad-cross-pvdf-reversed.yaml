# expect: plant.pvdf.start_m (0.5) must be < plant.pvdf.end_m (0.2) ({file}:6)
preset: paper-simulation
plant:
  pvdf:
    end_m: 0.2
    start_m: 0.5
