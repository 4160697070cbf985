# expect: plant.modal_damping (1.5) must be in [0, 1] ({file}:3)
plant:
  modal_damping: 1.5
