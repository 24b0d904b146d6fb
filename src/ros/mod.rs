//! The ROS 2 node `adaptive_sph_node` (ros2-client 0.12 + rustdds).
//!
//! Everything that touches DDS is in [`node`] (endpoints, conversion,
//! scheduling of I/O). The simulation runs on its own thread ([`sim_thread`])
//! on a wall-clock schedule. The pure pieces — command-line and params-file
//! parsing ([`args`]), name resolution and remapping ([`names`]), parameter
//! validation ([`params`]), pose checks ([`pose`]), cloud packing ([`cloud`]),
//! diagnostics levels ([`diag`]) — are plain functions tested without DDS.
//! docs/node.md is the user-facing description.

pub mod args;
pub mod cloud;
pub mod deadman;
pub mod diag;
pub mod msgs;
pub mod names;
pub mod node;
pub mod param_dds;
pub mod pose;
pub mod security;

// The node's pure parts that the live loop shares, under their old paths.
pub use crate::live::{engine, params, sim_thread};
pub use node::{run, NodeConfig};
