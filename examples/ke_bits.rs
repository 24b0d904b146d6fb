//! Prints the kinetic-energy bits of every shipped scene after a fixed run:
//! the check that a refactor left behaviour unchanged (compare the output of
//! two builds with `diff`). Each scene runs (a) the bare solver for 150 steps
//! and (b) the adaptive simulation on a synthetic clock whose step cost is
//! proportional to the count, so that transitions (mass ramps, removals,
//! insertions, compensation) run too. Deterministic: one thread, no wall
//! clock, no calibration.
//!
//! `cargo run --release --example ke_bits [--threads N]`

use adaptive_sph::adapt::ControllerKind;
use adaptive_sph::scene::BUILTIN_SCENES;
use adaptive_sph::{Scene, Simulation, Solver};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

#[derive(clap::Parser)]
struct Args {
    /// Solver threads.
    #[arg(long, default_value_t = 1)]
    threads: usize,
}

fn main() -> anyhow::Result<()> {
    let threads = <Args as clap::Parser>::parse().threads;
    for (name, _) in BUILTIN_SCENES {
        let mut scene = Scene::builtin(name).expect("built-in");
        scene.solver.threads = threads;
        scene.adaptation.calibrate = false;
        let mut solver = Solver::new(&scene)?;
        let mut ke = 0.0;
        for _ in 0..150 {
            ke = solver.step()?.kinetic_energy;
        }
        println!(
            "{name:16} solver      n={:6} ke={:016x}",
            solver.fluid().len(),
            ke.to_bits()
        );

        for kind in [ControllerKind::Model, ControllerKind::Paper] {
            adaptive(name, &scene, kind)?;
        }
    }
    Ok(())
}

/// A cost of 2.5 µs per particle for 1 ms of dt makes the controller cut;
/// after 400 steps the cost falls to a quarter, so the paper controller
/// grows back (insertions) within the run.
fn adaptive(name: &str, scene: &Scene, kind: ControllerKind) -> anyhow::Result<()> {
    let mut scene = scene.clone();
    scene.adaptation.enabled = true;
    scene.adaptation.controller = kind;
    scene.adaptation.transition_time = 0.1;
    scene.adaptation.decision_period = 0.05;
    scene.adaptation.filter_time = 0.01;
    scene.adaptation.dwell = 0.1;
    let cost = Arc::new(AtomicU64::new(0));
    let clock = adaptive_sph::sim::synthetic_clock(&cost);
    let mut sim = Simulation::with_clock(&scene, clock)?;
    let per = 2.5e3 * scene.solver.dt / 1e-3;
    let (mut ke, mut changes) = (0.0, 0);
    let mut last = sim.solver().fluid().len();
    for k in 0..800 {
        let f = if k < 400 { 1.0 } else { 0.25 };
        cost.store(
            (f * per * sim.solver().fluid().len() as f64) as u64,
            Ordering::SeqCst,
        );
        let r = sim.step()?;
        ke = r.step.kinetic_energy;
        if r.step.particles != last {
            changes += 1;
            last = r.step.particles;
        }
    }
    println!(
        "{name:16} {kind:?}  n={:6} ke={:016x} mass={:016x} count_changes={changes}",
        sim.solver().fluid().len(),
        ke.to_bits(),
        sim.solver().total_mass().to_bits()
    );
    Ok(())
}
