# expect: plant.pzt.sites.0.films is missing: expected an integer in 1..2 (each site needs start_m, length_m, films, polarity) ({file}:5)
plant:
  pzt:
    sites:
      - {start_m: 0.075, length_m: 0.025, polarity: 1}
