preset: paper-simulation
plant:
  pzt:
    sites:
      - {start_m: 0.05, length_m: 0.02, films: 1, polarity: -1}
  modes: 3
controller:
  constraints:
    enabled: true
