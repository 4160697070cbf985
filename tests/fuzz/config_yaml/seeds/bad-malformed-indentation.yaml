# expect: malformed YAML: 
plant:
  beam:
    length_m: 1
   width_m: 2
