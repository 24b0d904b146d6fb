# Validation dam break after Koshizuka & Oka 1996 / Martin & Moyce 1952: a
# column of width L = 0.25 m and height 2L against the wall at x = 0, in a
# tank 5L long; a slice 0.05 m deep in y. The floor has friction (the
# experiments' floor was no-slip; from floor_friction 0.1 up to 1 the
# front no longer depends on it, docs/forces.md); the side walls are
# free-slip (the 2D flow the references describe has none). Spacing
# 0.0125 m (20 x 4 x 40 = 3200 particles); beta chosen so that
# c = sqrt(beta*gamma/rho0) = 55 m/s is over 10x the front speed.
name: dam_break_tall
description: validation dam break, column L x 2L with L = 0.25 m (Koshizuka & Oka geometry)
container: {min: [0.0, 0.0, 0.0], max: [1.25, 0.05, 0.75]}
fluid:
  spacing: 0.0125
  blocks:
    - {min: [0.0, 0.0, 0.0], max: [0.25, 0.05, 0.5]}
solver:
  rest_density: 1000.0
  stiffness: 300000.0
  exponent: 7.0
  h_factor: 2.0
  dt: 0.00015
  viscosity_model: artificial
  viscosity: 0.02
  floor_friction: 0.1
seed: 1
