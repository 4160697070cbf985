# expect: YAML anchors and aliases are not accepted in a flexctl config (it needs none, and expanding them is how alias bombs exhaust memory); write the values out ({file}:3)
amplifiers:
  motor: &amp {gain_v_per_v: 2.4, limit_v: 24}
  pzt: *amp
