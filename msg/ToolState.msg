# One tool after one simulation step, on ~/tools/<name>/state every
# wrench_every-th step (with ~/tools/<name>/wrench). World frame (frame_id),
# torques about the tool origin.
std_msgs/Header header
# Simulation steps since start or reset.
uint64 step
# Simulated time at the end of the step [s].
float64 sim_time
# Stamp of the newest pose applied before this step (zero: none yet).
builtin_interfaces/Time pose_stamp
# The tool's pose in the simulation.
geometry_msgs/Pose pose
# The tool's velocity [m/s, rad/s].
geometry_msgs/Twist twist
# The fluid's wrench on the tool over this step [N, N*m], saturated at
# max_force / max_torque.
geometry_msgs/Wrench wrench
# wrench low-passed with time constant wrench_filter_tau, saturated the same way.
geometry_msgs/Wrench wrench_filtered
# Whether the saturation cut wrench or wrench_filtered.
bool saturated
# Local model of the force: f(x, v) = model_force + stiffness (x - pose.position)
# + damping (v - twist.linear), least squares over the last 64 steps.
geometry_msgs/Vector3 model_force
# d f / d x, row-major 3x3 [N/m].
float64[9] stiffness
# d f / d v, row-major 3x3 [N*s/m].
float64[9] damping
# Local model of the torque about the tool origin, the same fit:
# tau(x, v) = model_torque + torque_stiffness (x - pose.position)
# + torque_damping (v - twist.linear). (Here, not at the end, so the model's
# fields stay together and model_valid follows all of them.)
geometry_msgs/Vector3 model_torque
# d tau / d x, row-major 3x3 [N*m/m].
float64[9] torque_stiffness
# d tau / d v, row-major 3x3 [N*m*s/m].
float64[9] torque_damping
# The model (force and torque) has at least 32 steps behind it.
bool model_valid
