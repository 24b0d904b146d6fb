# dam_break scaled by 1.5 at the same spacing: box 6 x 2.25 x 4.5 m, a block
# of 30 x 30 x 30 = 27000 particles; all other settings as dam_break.
name: dam_break_27k
description: benchmark dam break scaled by 1.5, 27000 particles
container: {min: [0.0, 0.0, 0.0], max: [6.0, 2.25, 4.5]}
fluid:
  spacing: 0.05
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [1.5, 1.5, 1.5]}
solver:
  rest_density: 1000.0
  stiffness: 50000.0
  exponent: 7.0
  h_factor: 2.0
  dt: 0.001
  viscosity_model: artificial
  viscosity: 0.01
seed: 1
