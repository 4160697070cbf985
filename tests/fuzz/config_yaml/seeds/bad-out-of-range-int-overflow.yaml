# expect: telemetry.ring_capacity (99999999999999999999) must be in 16..16777216 [records] ({file}:3)
telemetry:
  ring_capacity: 99999999999999999999
