# expect: plant.beam must be a mapping of its keys (density_kg_m3, youngs_modulus_pa, length_m, width_m, thickness_m), not a scalar ({file}:3)
plant:
  beam: 1.0
