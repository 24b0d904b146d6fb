# The paper's §4 setup (Komatsu & Kawai, Fig. 8): a container holding 800
# particles of fluid at rest. The paper gives no sizes; ours: a box
# 0.5 x 0.5 x 0.6 m filled to 0.4 m, spacing 0.05 m (10 x 10 x 8 particles),
# h = 0.1 m.
name: paper_box
description: the paper's experiment, 800 particles at rest in a 0.5 x 0.5 x 0.6 m box
container: {min: [0.0, 0.0, 0.0], max: [0.5, 0.5, 0.6]}
fluid:
  spacing: 0.05
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.5, 0.5, 0.4]}
solver:
  rest_density: 1000.0
  stiffness: 50000.0
  exponent: 7.0
  h_factor: 2.0
  dt: 0.001
  viscosity_model: artificial
  viscosity: 0.05
adaptation:
  enabled: false
  min_particles: 100
  max_particles: 800
  transition_time: 4.0
seed: 1
