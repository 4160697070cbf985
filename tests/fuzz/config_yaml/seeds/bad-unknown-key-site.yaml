# expect: unknown key plant.pzt.sites.0.start, did you mean plant.pzt.sites.0.start_m? ({file}:5)
plant:
  pzt:
    sites:
      - {start: 0.1, length_m: 0.025, films: 2, polarity: 1}
