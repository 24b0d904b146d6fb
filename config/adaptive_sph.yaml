# adaptive_sph_node: every parameter at its default (embedded `default` scene).
# Use with: adaptive_sph_node --ros-args --params-file config/adaptive_sph.yaml
# Units and meaning: docs/node.md. Read-only at run time: scene, h_factor,
# cloud_reliable, seed, calibrate.
/**:
  ros__parameters:
    scene: default            # built-in scene name or YAML file
    adaptive: true            # controller may change the particle count
    transition_time: 2.0      # T_b [s]
    mass_compensation: paper_viscous # off | paper | paper_all | paper_viscous | kernel
    ramp: smoothstep          # transition ramp: linear | smoothstep | smootherstep
    selection: even           # vanishing particles: random | even
    min_particles: 500        # [particles]
    max_particles: 0          # [particles], 0 = the scene's initial count
    target_particles: 0       # [particles] when adaptive is false, 0 = keep
    budget: 0.7               # fraction of dt the compute time per step may use [-]
    decision_period: 1.0      # wall time between controller decisions [s]
    filter_time: 0.5          # time constant of the compute-time filter [s]
    hysteresis: 0.1           # paper controller's dead band on n_new/n - 1 [-]
    max_change: 0.5           # largest relative count change per transition [-]
    controller: model         # model (cost model, default) | paper (eq 6)
    dwell: 2.0                # wall time after a transition before the next decision [s]
    calibrate: true           # time the scene at start-up, start at the count the budget holds
    dt: 0.001                 # time step [s]
    stiffness: 50000.0        # beta [Pa]
    exponent: 7.0             # gamma [-]
    rest_density: 1000.0      # rho0 [kg/m^3]
    viscosity: 0.02           # alpha (artificial viscosity) [-]
    h_factor: 2.0             # support radius / spacing [-]
    gravity: [0.0, 0.0, -9.81] # [m/s^2]
    threads: 0                # solver threads, 0 = all cores
    tick_rate: 100.0          # simulation ticks per wall second [Hz]
    max_lag: 0.25             # simulated-time debt kept at most [s]
    publish_rate: 30.0        # cloud and scalar topics [Hz]
    frame_id: world           # frame of cloud, state and tf parent
    cloud_fields: []          # extra float32 cloud fields: speed, density
    cloud_reliable: false     # reliable ~/particles instead of best effort
    seed: 1                   # seed of random choices
    pose_margin: 0.5          # poses farther outside the container are dropped [m]
    pose_timeout: 0.5         # dead-man: no pose for this long -> the tool holds still [s], 0 = never
