# expect: daq.ideal (true) is a sim-only model and requires daq.backend sim, not comedi ({file}:4)
preset: paper-simulation
daq:
  backend: comedi
