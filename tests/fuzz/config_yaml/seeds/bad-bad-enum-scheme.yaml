# expect: controller.scheme (mimo) must be one of NC|MC|PC|MP|MIMO; did you mean MIMO? ({file}:3)
controller:
  scheme: mimo
