# expect: identification.pzt_amplitude_v (250) must be <= amplifiers.pzt.limit_v (200) ({file}:3)
identification:
  pzt_amplitude_v: 250
