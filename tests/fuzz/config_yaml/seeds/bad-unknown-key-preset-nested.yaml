# expect: unknown key plant.preset, did you mean preset? ({file}:3)
plant:
  preset: lab-rig
