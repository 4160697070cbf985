# expect: malformed YAML: quoted string is not closed before the end of the text ({file}:2)
rig_name: "lab
plant:
  modes: 4
