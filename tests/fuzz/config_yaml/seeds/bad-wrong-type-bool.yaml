# expect: controller.constraints.enabled (yes) must be true or false ({file}:4)
controller:
  constraints:
    enabled: yes
