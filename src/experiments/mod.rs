//! The offline experiments behind `sph`: headless runs, benchmarks, the
//! capacity and speed/accuracy measurements, the paper's reproduction, the
//! validation cases, snapshots, and the real-time loop measured without DDS.
//! They use the solver and the adaptation as a user would; nothing in the
//! solver depends on them.

pub mod bench;
pub mod capacity;
pub mod export;
pub mod forces;
pub mod progress;
pub mod realtime;
pub mod reproduce;
pub mod run;
pub mod snapshot;
pub mod tradeoff;
pub mod validate;

/// β × (1 + j·1e-12): the same run with other bits and nothing else, for a
/// reading's spread under round-off (the examples' `--perturb J`).
pub fn perturb_bits(scene: &mut crate::scene::Scene, j: i32) {
    scene.solver.stiffness *= 1.0 + j as f64 * 1e-12;
}
