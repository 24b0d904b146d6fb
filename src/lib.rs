//! adaptive_sph: a real-time weakly compressible SPH fluid whose particle
//! count follows the compute time available (Komatsu & Kawai), for robotic
//! VR and haptic teleoperation. The solver here is pure Rust with no ROS;
//! the ROS 2 node lives in `ros` and the binaries.

#![allow(clippy::needless_range_loop)] // xyz-axis index loops read best as they are

pub mod adapt;
pub mod bench;
pub mod boundary;
pub mod capacity;
pub mod grid;
pub mod kernel;
pub mod params;
pub mod realtime;
pub mod reproduce;
pub mod run;
pub mod scene;
pub mod snapshot;
pub mod solver;
pub mod tradeoff;
pub mod validate;

pub use adapt::compensation;
pub use adapt::simulation as sim;
pub use scene::Scene;
pub use sim::{SimReport, Simulation};
pub use solver::{Solver, StepError, StepReport};
pub mod ros;
