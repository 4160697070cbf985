# expect: daq.backend (nidaq) must be one of sim|comedi ({file}:3)
daq:
  backend: nidaq
