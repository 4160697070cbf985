# expect: plant.strain_gauge.station_m (1.2) must be <= plant.beam.length_m (1) ({file}:4)
plant:
  strain_gauge:
    station_m: 1.2
