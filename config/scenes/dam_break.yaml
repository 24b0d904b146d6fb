# Benchmark scene (fixed: other work compares against it). A closed box
# 4 x 1.5 x 3 m, spacing 0.05 m, a water block of 20 x 20 x 20 = 8000
# particles in the corner at minimum x, y, z; h = 2 spacings; dt = 1 ms;
# beta = 50000 Pa, gamma = 7; artificial viscosity 0.01.
name: dam_break
description: benchmark dam break, 8000 particles in a 4 x 1.5 x 3 m box
container: {min: [0.0, 0.0, 0.0], max: [4.0, 1.5, 3.0]}
fluid:
  spacing: 0.05
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [1.0, 1.0, 1.0]}
solver:
  rest_density: 1000.0
  stiffness: 50000.0
  exponent: 7.0
  h_factor: 2.0
  dt: 0.001
  viscosity_model: artificial
  viscosity: 0.01
seed: 1
