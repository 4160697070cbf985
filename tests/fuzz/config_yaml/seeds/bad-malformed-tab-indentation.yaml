# expect: malformed YAML: 
plant:
	modes: 4
