# expect: YAML tags (tag:yaml.org,2002:float) are not accepted in a flexctl config; write the plain value ({file}:3)
plant:
  modal_damping: !!float 0.01
