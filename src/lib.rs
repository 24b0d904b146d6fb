//! adaptive_sph: a real-time weakly compressible SPH fluid whose particle
//! count follows the compute time available (Komatsu & Kawai), for robotic
//! VR and haptic teleoperation.
//!
//! The floors, from the physics up (docs/ARCHITECTURE.md): `kernel`, `grid`,
//! `params`; `scene`, `boundary`; `solver` (pure WCSPH); `adapt` (the
//! adaptive count: controllers, transitions, compensation policy); `live`
//! (the simulation against the wall clock, and the node's parameters); the
//! offline `experiments` behind `sph`; and `ros`, the node (cargo feature
//! `ros`), which is the only module that touches DDS.

#![allow(clippy::needless_range_loop)] // xyz-axis index loops read best as they are

pub mod adapt;
pub mod boundary;
pub mod experiments;
pub mod grid;
pub mod kernel;
pub mod live;
pub mod params;
pub mod scene;
pub mod solver;

pub use adapt::compensation;
pub use adapt::simulation as sim;
pub use scene::Scene;
pub use sim::{SimReport, Simulation};
pub use solver::{Solver, StepError, StepReport};
#[cfg(feature = "ros")]
pub mod ros;
