# State of the adaptive SPH fluid, published on ~/state at publish_rate.
std_msgs/Header header
# Fluid particles now.
uint32 count
# Particle count the adaptation is heading for (= count when none runs).
uint32 target_count
# Kernel support radius h [m].
float64 kernel_radius
# Stiffness beta of the Tait equation of state [Pa].
float64 stiffness
# Kinetic energy 1/2 sum m |v|^2 [J].
float64 kinetic_energy
# sum |v|^2 over the particles [m^2/s^2].
float64 sum_v2
# Mean and max positive density error (rho - rho0)/rho0 [%].
float64 density_error_mean_pct
float64 density_error_max_pct
# Filtered compute time per step [s].
float64 compute_time
# Simulated time over wall time in the last second [-].
float64 real_time_factor
# Progress of the running count transition, 0..1; 1 when none runs [-].
float64 transition_progress
# Simulated time since start or reset [s].
float64 sim_time
# Ticks that ended behind wall time, since start.
uint64 deadline_misses
