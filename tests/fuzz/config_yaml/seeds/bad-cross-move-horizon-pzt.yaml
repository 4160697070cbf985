# expect: controller.move_horizon.pzt (20) must be <= controller.prediction_horizon.vibration (15) ({file}:3)
controller:
  move_horizon: {pzt: 20}
