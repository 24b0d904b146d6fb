# The default tank with its stylus on a scripted path: an ellipse through
# the fluid in the x-z plane, period 8 s, looped (keyframes every second,
# linear between them). Offline runs and the node move the tool along it;
# in the node a pose on ~/tools/stylus/pose takes over.
name: stirring
description: the default tank, its sphere tool stirring on a looped 8-s path, adaptive count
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
    path:
      loop: true
      keyframes:
        - {t: 0.0, position: [0.95, 0.3, 0.15]}
        - {t: 1.0, position: [0.85, 0.3, 0.22]}
        - {t: 2.0, position: [0.6, 0.3, 0.25]}
        - {t: 3.0, position: [0.35, 0.3, 0.22]}
        - {t: 4.0, position: [0.25, 0.3, 0.15]}
        - {t: 5.0, position: [0.35, 0.3, 0.08]}
        - {t: 6.0, position: [0.6, 0.3, 0.05]}
        - {t: 7.0, position: [0.85, 0.3, 0.08]}
        - {t: 8.0, position: [0.95, 0.3, 0.15]}
adaptation:
  enabled: true
  min_particles: 500
  transition_time: 2.0
  compensation: paper_viscous
seed: 1
