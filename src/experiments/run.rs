//! Headless runs: step a scene's whole simulation (adaptation when the
//! scene turns it on, tools on their scripted paths) for a duration and
//! summarise.

use crate::scene::Scene;
use crate::sim::{SimReport, Simulation};
use crate::solver::{PhaseTimes, Solver};
use serde::Serialize;
use std::time::Instant;

/// Summary of a headless run (`sph run --json` prints this).
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    pub scene: String,
    /// Fluid particles at the end.
    pub particles: usize,
    /// Fluid particles at the start.
    pub particles_start: usize,
    /// Count transitions the adaptation started (0 unless it is on).
    pub transitions: u64,
    pub threads: usize,
    pub steps: u64,
    pub simulated_s: f64,
    pub wall_s: f64,
    /// Fluid particles × steps / wall seconds.
    pub particle_steps_per_s: f64,
    /// Mean over the steps of the mean compression [% of ρ0].
    pub density_error_mean_pct: f64,
    /// Max over the steps of the max compression [% of ρ0].
    pub density_error_max_pct: f64,
    /// Kinetic energy at the end [J].
    pub kinetic_energy: f64,
    pub max_speed: f64,
    /// Particles outside the container at the end.
    pub escaped: usize,
    /// Non-finite particles quarantined over the run.
    pub non_finite: u64,
    /// |Σm_end − Σm_start| / Σm_start.
    pub mass_drift_rel: f64,
    pub substeps_max: u32,
    /// Particles put back inside the container over the run.
    pub wall_clamps: u64,
    /// Particles put back out of a tool's boundary layer over the run.
    pub tool_clamps: u64,
    pub h: f64,
    pub stiffness: f64,
    /// Mean time per step per phase [ms].
    pub phases_ms: PhaseTimes,
}

/// Counts fluid particles outside the container or non-finite.
pub fn escaped(s: &Solver) -> usize {
    let (lo, hi) = s.container();
    let tol = 1e-9;
    s.fluid()
        .pos
        .iter()
        .filter(|p| !(0..3).all(|a| p[a].is_finite() && p[a] >= lo[a] - tol && p[a] <= hi[a] + tol))
        .count()
}

/// Runs `sim` for `duration` simulated seconds, calling `on_step` after
/// each step. Errors from the solver (CFL refusal) end the run.
pub fn run_simulation(
    sim: &mut Simulation,
    scene_name: &str,
    duration: f64,
    mut on_step: impl FnMut(&Simulation, &SimReport),
) -> anyhow::Result<RunSummary> {
    let steps = (duration / sim.solver().params().dt).round() as u64;
    // the mass the fluid carries through transitions (Σm = m_max throughout)
    let m0 = sim.total_mass_target();
    let n0 = sim.solver().fluid().len();
    let transitions0 = sim.transitions_started();
    let mut err_sum = 0.0;
    let mut err_max: f64 = 0.0;
    let mut psteps = 0.0;
    let mut subs = 0;
    let mut clamps = 0;
    let mut tool_clamps = 0;
    let mut phases = PhaseTimes::default();
    let t0 = Instant::now();
    let mut last = sim.solver().report();
    for _ in 0..steps {
        let sr = sim.step()?;
        on_step(sim, &sr);
        let r = sr.step;
        err_sum += r.density_error_mean_pct;
        err_max = err_max.max(r.density_error_max_pct);
        psteps += r.particles as f64;
        subs = subs.max(r.substeps);
        clamps += r.wall_clamps as u64;
        tool_clamps += r.tool_clamps as u64;
        phases.add(&r.phases);
        last = r;
    }
    let solver = sim.solver();
    let wall = t0.elapsed().as_secs_f64();
    if steps > 0 {
        phases.scale(1.0 / steps as f64);
    }
    Ok(RunSummary {
        scene: scene_name.to_string(),
        particles: solver.fluid().len(),
        particles_start: n0,
        transitions: sim.transitions_started() - transitions0,
        threads: rayon_threads(solver),
        steps,
        simulated_s: solver.time(),
        wall_s: wall,
        particle_steps_per_s: if wall > 0.0 { psteps / wall } else { 0.0 },
        density_error_mean_pct: if steps > 0 {
            err_sum / steps as f64
        } else {
            0.0
        },
        density_error_max_pct: err_max,
        kinetic_energy: last.kinetic_energy,
        max_speed: last.max_speed,
        escaped: escaped(solver),
        non_finite: solver.quarantined_total(),
        mass_drift_rel: (solver.total_mass() - m0).abs() / m0,
        substeps_max: subs,
        wall_clamps: clamps,
        tool_clamps,
        h: solver.h(),
        stiffness: solver.stiffness(),
        phases_ms: phases,
    })
}

fn rayon_threads(s: &Solver) -> usize {
    s.threads()
}

/// Builds the scene's simulation and runs it.
pub fn run_scene(scene: &Scene, duration: f64) -> anyhow::Result<(Simulation, RunSummary)> {
    let mut s = Simulation::new(scene)?;
    let r = run_simulation(&mut s, &scene.name, duration, |_, _| {})?;
    Ok((s, r))
}
