# expect: controller.move_horizon.motor (12) must be <= controller.prediction_horizon.theta (10) ({file}:7)
controller:
  prediction_horizon:
    theta: 10
  move_horizon:
    pzt: 2
    motor: 12
