# expect: plant.pzt.sites (empty) must be a sequence of at most 16 mappings {start_m, length_m, films, polarity}; write [] for no sites ({file}:4)
plant:
  pzt:
    sites:
