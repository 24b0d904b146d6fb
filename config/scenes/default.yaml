# The node's embedded default scene: a small tank with one spherical tool
# ("stylus") that the node moves from ~/tools/stylus/pose. About 4000
# particles at the start; the adaptive controller lowers the count when a
# step takes longer than its budget.
name: default
description: tank 1.2 x 0.6 x 0.6 m, 4000 particles, one sphere tool, adaptive count
container: {min: [0.0, 0.0, 0.0], max: [1.2, 0.6, 0.6]}
fluid:
  spacing: 0.03
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.6, 0.6, 0.3]}
solver:
  rest_density: 1000.0
  stiffness: 50000.0
  exponent: 7.0
  h_factor: 2.0
  dt: 0.001
  viscosity_model: artificial
  viscosity: 0.02
tools:
  - name: stylus
    shape: {type: sphere, radius: 0.06}
    position: [0.9, 0.3, 0.45]
adaptation:
  enabled: true
  min_particles: 500
  transition_time: 2.0
  compensation: paper_viscous
seed: 1
