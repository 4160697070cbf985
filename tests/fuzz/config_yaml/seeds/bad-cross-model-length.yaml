# expect: controller.model_length_s (0.015) must hold at least 2 samples of loop.period_ms (10) ({file}:3)
controller:
  model_length_s: 0.015
