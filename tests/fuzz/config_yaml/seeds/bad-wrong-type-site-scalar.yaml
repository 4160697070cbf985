# expect: plant.pzt.sites.1 must be a mapping of start_m, length_m, films, polarity, not a scalar ({file}:6)
plant:
  pzt:
    sites:
      - {start_m: 0.075, length_m: 0.025, films: 2, polarity: 1}
      - 0.15
