//! Message types the interface crate does not provide: the fast
//! PointCloud2 twin, `adaptive_sph/msg/FluidState` (msg/FluidState.msg) and
//! `adaptive_sph/msg/ToolState` (msg/ToolState.msg).

use ros2_interfaces_jazzy_serde::builtin_interfaces::msg::Time;
use ros2_interfaces_jazzy_serde::geometry_msgs::msg::{Pose, Twist, Vector3, Wrench};
use ros2_interfaces_jazzy_serde::sensor_msgs::msg::PointField;
use ros2_interfaces_jazzy_serde::std_msgs::msg::Header;
use serde::{Deserialize, Serialize};

/// sensor_msgs/msg/PointCloud2 with `data` as bytes (serde_bytes): the same
/// CDR as the generated struct, serialised in one copy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointCloud2Fast {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub fields: Vec<PointField>,
    pub is_bigendian: bool,
    pub point_step: u32,
    pub row_step: u32,
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
    pub is_dense: bool,
}
impl ros2_client::Message for PointCloud2Fast {}

/// adaptive_sph/msg/FluidState; field order = msg/FluidState.msg.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct FluidState {
    pub header: Header,
    /// Fluid particles.
    pub count: u32,
    /// Particle count the adaptation is heading for.
    pub target_count: u32,
    /// Kernel support radius h [m].
    pub kernel_radius: f64,
    /// Stiffness β [Pa].
    pub stiffness: f64,
    /// ½ Σ m|v|² [J].
    pub kinetic_energy: f64,
    /// Σ |v|² [m²/s²].
    pub sum_v2: f64,
    /// Mean positive density error [%].
    pub density_error_mean_pct: f64,
    /// Max positive density error [%].
    pub density_error_max_pct: f64,
    /// Filtered compute time per step [s].
    pub compute_time: f64,
    /// Simulated time over wall time, last second [-].
    pub real_time_factor: f64,
    /// Progress of the running count transition, 1 when none [-].
    pub transition_progress: f64,
    /// Simulated time [s].
    pub sim_time: f64,
    /// Ticks that ended behind wall time, since start.
    pub deadline_misses: u64,
}
impl ros2_client::Message for FluidState {}

/// adaptive_sph/msg/ToolState; field order = msg/ToolState.msg.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct ToolState {
    pub header: Header,
    pub step: u64,
    pub sim_time: f64,
    pub pose_stamp: Time,
    pub pose: Pose,
    pub twist: Twist,
    pub wrench: Wrench,
    pub wrench_filtered: Wrench,
    pub saturated: bool,
    pub model_force: Vector3,
    /// Row-major 3×3 [N/m].
    pub stiffness: [f64; 9],
    /// Row-major 3×3 [N·s/m].
    pub damping: [f64; 9],
    /// Torque about the tool origin the model gives at the pose [N·m].
    pub model_torque: Vector3,
    /// ∂τ/∂x, row-major 3×3 [N·m/m].
    pub torque_stiffness: [f64; 9],
    /// ∂τ/∂v, row-major 3×3 [N·m·s/m].
    pub torque_damping: [f64; 9],
    pub model_valid: bool,
}
impl ros2_client::Message for ToolState {}

/// DDS type names (`pkg`, `Type`).
pub const FLUID_STATE_TYPE: (&str, &str) = ("adaptive_sph", "FluidState");
pub const TOOL_STATE_TYPE: (&str, &str) = ("adaptive_sph", "ToolState");
