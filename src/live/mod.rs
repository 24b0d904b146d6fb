//! The simulation against the wall clock, without DDS: the loop the node and
//! `sph realtime` share. [`sim_thread`] runs a [`engine::Engine`] (the
//! simulation with the node's parameters applied) on its own thread, pays the
//! simulated-time debt of each tick in steps of dt, counts late steps, and
//! applies commands (poses, parameter changes, resets) between two steps;
//! [`params`] declares every node parameter once.

pub mod engine;
pub mod haptics;
pub mod params;
pub mod sim_thread;
