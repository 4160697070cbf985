# expect: daq.pzt_out.channel (0) must differ from daq.motor_out.channel (0) ({file}:4)
daq:
  pzt_out:
    channel: 0
