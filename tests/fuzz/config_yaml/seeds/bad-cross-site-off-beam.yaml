# expect: plant.pzt.sites.1.start_m + length_m (1.025) must be <= plant.beam.length_m (1) ({file}:6)
plant:
  pzt:
    sites:
      - {start_m: 0.075, length_m: 0.025, films: 2, polarity: 1}
      - {start_m: 1.0, length_m: 0.025, films: 2, polarity: 1}
