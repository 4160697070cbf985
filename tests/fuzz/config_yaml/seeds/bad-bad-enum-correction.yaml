# expect: controller.correction (observor) must be one of bias|slope|observer; did you mean observer? ({file}:3)
controller:
  correction: observor
