# expect: malformed YAML: 
plant: {beam: {length_m: 1}
loop:
  period_ms: 10
