# adaptive_sph_node: every parameter at its default (embedded `default` scene).
# Use with: adaptive_sph_node --ros-args --params-file config/adaptive_sph.yaml
# Read-only at run time: scene, calibrate, h_factor, cloud_reliable, seed, wrench_reliable, record, record_max_size_mb.
# Generated from the declaration in src/live/params.rs; regenerate with
#   cargo run --example print_params -- write
/**:
  ros__parameters:
    scene: default            # built-in scene name or YAML file
    adaptive: true            # let the controller change the particle count
    transition_time: 2.0      # transition time T_b of a count change [s]; [0, 600]
    mass_compensation: paper_viscous # mass-change compensation; one of off, paper, paper_all, paper_viscous, kernel
    ramp: smoothstep          # shape of the transition ramp; one of linear, smoothstep, smootherstep
    selection: even           # which particles vanish when the count falls; one of random, even
    min_particles: 500        # smallest count the controller may choose [particles]; [0, 100000000]
    max_particles: 0          # largest count; 0 = the scene's initial count [particles]; [0, 100000000]
    target_particles: 0       # count requested when adaptive is false; 0 = keep the current count [particles]; [0, 100000000]
    budget: 0.7               # fraction of dt the compute time per step may use; [0.05, 1]
    decision_period: 1.0      # wall time between controller decisions [s]; [0, 3600]
    filter_time: 0.5          # time constant of the filter on the measured compute time [s]; [0, 3600]
    hysteresis: 0.1           # dead band: no change while |n_new/n - 1| is below this; [0, 1)
    max_change: 0.5           # largest relative change of the count per transition; (0, 0.9]
    controller: model         # which controller picks the count: model (cost model) or paper (eq 6); one of paper, model
    dwell: 2.0                # wall time after a transition before the model controller decides again [s]; [0, 3600]
    calibrate: true           # with adaptive: time the scene at start-up and build the fluid at the count the budget holds
    dt: 0.001                 # time step [s]; (0, 0.1]
    stiffness: 50000.0        # stiffness beta of the Tait equation of state [Pa]; > 0
    exponent: 7.0             # exponent gamma of the Tait equation of state; [1, 20]
    rest_density: 1000.0      # rest density rho0 [kg/m^3]; > 0
    viscosity: 0.02           # viscosity coefficient (alpha, or epsilon for xsph); >= 0
    h_factor: 2.0             # kernel support radius in particle spacings; [1, 5]
    gravity: [0.0, 0.0, -9.81] # gravity vector [m/s^2]; finite
    threads: 0                # solver worker threads; 0 = auto; [0, 1024]
    tick_rate: 0.0            # simulation thread wake-ups per second; 0 = one per step, paced at dt [Hz]; [0, 2000]
    max_lag: 0.25             # largest simulated-time debt kept; beyond it time is dropped [s]; [0, 10]
    publish_rate: 30.0        # rate of the cloud and the scalar topics [Hz]; [0.1, 200]
    frame_id: world           # frame of the cloud, the wrenches and the state; not empty
    cloud_fields: []          # extra float32 cloud fields after x,y,z; any of speed, density
    cloud_reliable: false     # publish ~/particles reliable instead of best effort
    seed: 1                   # seed of every random choice; >= 0
    pose_margin: 0.5          # tool poses farther than this outside the container are dropped [m]; [0, 1000]
    wrench_every: 1           # publish each tool's wrench and state every k-th step; [1, 1000000]
    wrench_filter_tau: 0.005  # time constant of the low-pass on each tool's wrench_filtered; 0 = none [s]; [0, 1]
    max_force: 0.0            # saturation of the published tool force norm; 0 = none [N]; >= 0
    max_torque: 0.0           # saturation of the published tool torque norm; 0 = none [N*m]; >= 0
    wrench_reliable: false    # publish the wrenches and tool states reliable instead of best effort
    pose_timeout: 0.5         # dead-man: a tool with no accepted pose for this long holds still; 0 = never [s]; [0, 3600]
    record: ''                # record a ROS 2 bag (MCAP) of what the node publishes and the poses it takes to this file; empty = off
    record_max_size_mb: 1024  # size at which the bag continues in a new file [MB]; [1, 1000000]
