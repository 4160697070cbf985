# expect: the top level must be a mapping of keys (preset, rig_name, plant, amplifiers, daq, sim, loop, motion, controller, supervisor, telemetry, identification), not a sequence ({file}:2)
- plant
- modes
