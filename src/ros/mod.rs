//! The ROS 2 node `adaptive_sph_node` (ros2-client 0.12 + rustdds).
//!
//! Everything that touches DDS is here, behind the cargo feature `ros`:
//! [`node`] (set-up, the `Endpoints`, the I/O loop, publishing frames and
//! diagnostics, shutdown), [`services`] (the parameter services and
//! `~/reset`, answering rmw_fastrtps and rmw_cyclonedds clients each in
//! their own wire form) and [`param_dds`] (parameter values on the wire).
//! The simulation thread it drives and the parameter declaration are in
//! `crate::live`, shared with `sph realtime`. The pure pieces here are plain
//! functions tested without DDS: ROS arguments and params files ([`args`]),
//! name resolution and remapping ([`names`]), pose checks ([`pose`]), the
//! dead-man ([`deadman`]), cloud packing ([`cloud`]), diagnostics levels
//! ([`diag`]). [`bag`] writes ROS 2 bags (MCAP) of offline runs.
//! docs/node.md is the user-facing description.

pub mod args;
pub mod bag;
pub mod cloud;
pub mod deadman;
pub mod diag;
pub mod msgs;
pub mod names;
pub mod node;
pub mod param_dds;
pub mod pose;
pub mod security;
pub mod services;

pub use node::{run, NodeConfig};
