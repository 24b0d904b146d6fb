//! What a step measured (`StepReport`, `PhaseTimes`) and why a step was
//! refused (`StepError`).

use super::Solver;
use rayon::prelude::*;
use thiserror::Error;

/// Fixed slices the report's sums are split into (thread-count independent).
pub(super) const REPORT_PARTS: usize = 64;

/// Wall-clock time spent per phase [ms].
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct PhaseTimes {
    /// Sorting particles by cell and building neighbour lists.
    pub neighbours: f64,
    /// Density and pressure.
    pub density: f64,
    /// Accelerations (pressure, viscosity, boundary, gravity, compensation).
    pub forces: f64,
    /// Moving tools, boundary volumes, boundary grids, wrenches.
    pub boundaries: f64,
    /// Time integration, wall clamp, quarantine.
    pub integration: f64,
    /// Whole step, including statistics.
    pub total: f64,
}

impl PhaseTimes {
    pub fn add(&mut self, o: &PhaseTimes) {
        self.neighbours += o.neighbours;
        self.density += o.density;
        self.forces += o.forces;
        self.boundaries += o.boundaries;
        self.integration += o.integration;
        self.total += o.total;
    }
    pub fn scale(&mut self, f: f64) {
        self.neighbours *= f;
        self.density *= f;
        self.forces *= f;
        self.boundaries *= f;
        self.integration *= f;
        self.total *= f;
    }
}

/// What one step did and measured.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct StepReport {
    /// Simulated time after the step [s].
    pub time: f64,
    /// Fluid particles.
    pub particles: usize,
    /// Sub-steps taken (1 unless the CFL check split the step).
    pub substeps: u32,
    /// Σ m_i [kg].
    pub total_mass: f64,
    /// ½ Σ m_i |v_i|² [J].
    pub kinetic_energy: f64,
    /// Σ |v_i|² [m²/s²] (the paper's measure).
    pub sum_v2: f64,
    /// max |v_i| [m/s].
    pub max_speed: f64,
    /// Mean over particles of max(ρ_i − ρ0, 0)/ρ0 [%].
    pub density_error_mean_pct: f64,
    /// Max over particles of max(ρ_i − ρ0, 0)/ρ0 [%].
    pub density_error_max_pct: f64,
    /// CFL number dt·(c + v_max)/h at the start of the step (whole dt) [-].
    pub cfl: f64,
    /// Particles found non-finite this step and restored (quarantined).
    pub quarantined: usize,
    /// Particles pushed back inside the container this step.
    pub wall_clamps: usize,
    /// Particles put back out of a tool's boundary layer this step.
    pub tool_clamps: usize,
    /// Kernel support radius h [m].
    pub h: f64,
    /// Stiffness β [Pa].
    pub stiffness: f64,
    /// Time per phase [ms].
    pub phases: PhaseTimes,
}

/// Why a step was refused. The state is unchanged when this is returned.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum StepError {
    #[error(
        "CFL violated: dt·(c+v_max)/h = {cfl:.3} needs {needed} sub-steps of dt (cfl_max {cfl_max}), more than max_substeps = {max_substeps}; lower dt or stiffness"
    )]
    Cfl {
        cfl: f64,
        cfl_max: f64,
        needed: u64,
        max_substeps: u32,
    },
}

impl Solver {
    /// Statistics of the current state (no phase times). Sums are taken
    /// over REPORT_PARTS fixed slices of the particles in parallel and the
    /// partial sums added in slice order, so the bits do not depend on the
    /// number of threads.
    pub fn report(&self) -> StepReport {
        let f = &self.fluid;
        let rho0 = self.params.rest_density;
        let n = f.len();
        let per = n.div_ceil(REPORT_PARTS).max(1);
        // [kinetic energy, Σv², max v², mass, Σ density error, max density error]
        let mut parts = [[0.0f64; 6]; REPORT_PARTS];
        self.pool.install(|| {
            parts.par_iter_mut().enumerate().for_each(|(k, acc)| {
                for i in (k * per).min(n)..((k + 1) * per).min(n) {
                    let v2 = f.vel[i].norm_squared();
                    acc[0] += 0.5 * f.mass[i] * v2;
                    acc[1] += v2;
                    acc[2] = acc[2].max(v2);
                    acc[3] += f.mass[i];
                    let e = (f.density[i] - rho0).max(0.0) / rho0;
                    acc[4] += e;
                    acc[5] = acc[5].max(e);
                }
            })
        });
        let mut t = [0.0f64; 6];
        for p in &parts {
            for c in [0, 1, 3, 4] {
                t[c] += p[c];
            }
            t[2] = t[2].max(p[2]);
            t[5] = t[5].max(p[5]);
        }
        let nf = n.max(1) as f64;
        StepReport {
            time: self.time,
            particles: n,
            substeps: 0,
            total_mass: t[3],
            kinetic_energy: t[0],
            sum_v2: t[1],
            max_speed: t[2].sqrt(),
            density_error_mean_pct: 100.0 * t[4] / nf,
            density_error_max_pct: 100.0 * t[5],
            cfl: self.cfl_for_speed(t[2].sqrt()),
            quarantined: 0,
            wall_clamps: 0,
            tool_clamps: 0,
            h: self.h,
            stiffness: self.stiffness,
            phases: PhaseTimes::default(),
        }
    }
}
