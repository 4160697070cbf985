# expect: plant.pzt.sites.1 ([0.09, 0.115] m) overlaps plant.pzt.sites.0 ([0.075, 0.1] m) ({file}:6)
plant:
  pzt:
    sites:
      - {start_m: 0.075, length_m: 0.025, films: 2, polarity: 1}
      - {start_m: 0.09, length_m: 0.025, films: 2, polarity: 1}
