# expect: plant.pzt.sites.1.start_m + length_m (0.175) must be <= plant.beam.length_m (0.16) ({file}:4)
plant:
  beam:
    length_m: 0.16
  strain_gauge: {station_m: 0.05}
