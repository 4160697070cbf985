# expect: plant.pzt.sites (a mapping) must be a sequence of at most 16 mappings {start_m, length_m, films, polarity} ({file}:4)
plant:
  pzt:
    sites: {start_m: 0.1}
