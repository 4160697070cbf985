# expect: unknown key contoller, did you mean controller? ({file}:2)
contoller:
  scheme: MP
