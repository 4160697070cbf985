# expect: plant.pzt.sites.0.polarity (0.5) must be -1 or 1 ({file}:5)
plant:
  pzt:
    sites:
      - {start_m: 0.075, length_m: 0.025, films: 2, polarity: 0.5}
