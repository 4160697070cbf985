# expect: more than one YAML document; a config file holds one ({file}:
plant:
  modes: 4
---
plant:
  modes: 5
