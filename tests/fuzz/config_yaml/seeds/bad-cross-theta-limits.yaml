# expect: controller.constraints.theta_min_deg (50) must be < controller.constraints.theta_max_deg (40) ({file}:5)
controller:
  constraints:
    theta_max_deg: 40
    theta_min_deg: 50
