# A resting water column 0.4 x 0.4 x 0.8 m (spacing 0.04 m, 10 x 10 x 20 =
# 2000 particles) in a closed box: the hydrostatic validation case.
name: hydrostatic
description: resting column 0.8 m deep, 2000 particles, for hydrostatic pressure
container: {min: [0.0, 0.0, 0.0], max: [0.4, 0.4, 1.0]}
fluid:
  spacing: 0.04
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.4, 0.4, 0.8]}
solver:
  rest_density: 1000.0
  stiffness: 50000.0
  exponent: 7.0
  h_factor: 2.0
  dt: 0.001
  viscosity_model: artificial
  viscosity: 0.1
seed: 1
