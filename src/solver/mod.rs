//! The weakly compressible SPH solver (method.md §1): density by summation
//! (eq 3), Tait equation of state (eq 5), symmetric pressure acceleration
//! (eq 4), viscosity, gravity and Akinci boundary particles, symplectic
//! Euler at a fixed dt with a CFL check and sub-steps. Pure: no ROS, no I/O.
//!
//! Every parallel loop is a per-particle gather over neighbours visited in a
//! fixed order, and every reduction is a count, a maximum or a sum in a
//! fixed order, so a run gives the same bits whatever the number of
//! threads. A step has four parallel sections: the quarantine pass (which
//! also writes the kernels' position records and measures the lists'
//! displacement), the density pass, forces with integration, the report.
//!
//! This file holds the state and one step, top to bottom; each phase of a
//! sub-step lives in a file of its own:
//!
//! - `particles`: the fluid's state (struct of arrays, cell order);
//! - `bodies`: tools, their boundary particles, volumes and targets, and
//!   the container's walls;
//! - `neighbours`: the Verlet lists (validity test, rebuild, compact
//!   storage in `pair_list`, the f32 candidate scan in `scan`);
//! - `records`: the particle records and constants the pair loops read;
//! - `lanes`: the pair loops themselves, in SIMD (`isa` picks the build);
//! - `density`, `forces`: the density pass, the force pass with the time
//!   integration, the tools' wrench;
//! - `compensation`: the mass-change compensation term of transitions;
//! - `transition`: the only way the adaptation changes masses, the particle
//!   set, h and β;
//! - `quarantine`: non-finite state found at the start of a step;
//! - `report`: what a step measured, and why a step is refused;
//! - `api`: accessors, run-time parameter changes and worker pools.

mod api;
mod bodies;
mod compensation;
mod density;
mod forces;
mod isa;
mod lanes;
mod neighbours;
mod particles;
mod pollers;
mod quarantine;
mod records;
mod report;
#[doc(hidden)]
pub mod testing;
mod transition;

pub use api::available_cores;
pub use bodies::{Tool, Wrench, MAX_TOOL_ANGULAR_SPEED};
pub use compensation::{TransitionTerms, VelocityTerm, COMPENSATION_RATE_LIMIT, PAPER_MASS_FLOOR};
pub use isa::Isa;
pub use particles::FluidParticles;
pub use records::{BOUNDARY_PRESSURE_FACTOR, VISCOSITY_ETA2_PER_H2};
pub use report::{PhaseTimes, StepError, StepReport};

use crate::boundary;
use crate::grid::CellGrid;
use crate::kernel;
use crate::params::{ParamError, SolverParams, Terms};
use crate::scene::Scene;
use api::build_pool;
use bodies::Boundary;
use compensation::RunningTransition;
use nalgebra::Vector3;
use neighbours::{ListScratch, ListState, NbrChunk};
use pollers::with_pollers;
use records::{FluidRecs, Soa};
use std::time::Instant;

type V3 = Vector3<f64>;

/// Particles per chunk of the parallel loops (and of the neighbour lists).
const CHUNK: usize = 512;

/// The solver: state, parameters and scratch memory.
pub struct Solver {
    params: SolverParams,
    terms: Terms,
    gravity: V3,
    lo: V3,
    hi: V3,
    spacing: f64,
    /// The spacing the tools' boundary particles are sampled at [m]: the
    /// initial spacing, or the finest a transition has gone to since
    /// (`resample_tools`).
    tool_spacing: f64,
    h: f64,
    stiffness: f64,
    rest_mass: f64,
    /// K of `kernel::gradient_gain`: pressure forces are divided by it.
    grad_gain: f64,
    fluid: FluidParticles,
    tools: Vec<Tool>,
    bnd: Boundary,
    grid: CellGrid,
    nbrs: Vec<NbrChunk>,
    nl: ListState,
    list_scratch: ListScratch,
    fsoa: FluidRecs,
    bsoa: Soa,
    /// Bumped whenever boundary Ψ or wall data change.
    bnd_gen: u64,
    /// Build of the pair loops that runs (the widest this CPU has).
    isa: Isa,
    /// Lists stored as 32-bit indices even where 16-bit offsets would do
    /// (tests compare the two forms).
    wide_lists: bool,
    /// Largest |a| of the last force pass [m/s²] (the force criterion).
    amax: f64,
    /// Largest squared fluid displacement from the lists' build positions,
    /// measured by this step's quarantine pass for the first sub-step [m²].
    disp_hint: Option<f64>,
    /// `fsoa.a` holds the current positions and masses (written by the
    /// quarantine pass or a list build since the last density pass).
    records_fresh: bool,
    /// k_j of the unweighted compensation term (transitions only).
    comp_k: Vec<f32>,
    /// Each list chunk's part of the tools' wrench (`wrench_pass`): chunks
    /// × tools.
    wrench_parts: Vec<Wrench>,
    /// Each fluid particle's local gain sum of the last density pass
    /// (`PressureGain::Local` and `Packing`; empty otherwise).
    gain_scratch: Vec<f64>,
    /// `PressureGain::Packing`: the bulk's K_i/K, filtered; 1 at the start.
    packing_ratio: f64,
    time: f64,
    steps: u64,
    quarantined_total: u64,
    /// The running transition's terms and mass-ramp rate (`transition`).
    transition: Option<RunningTransition>,
    pool: std::sync::Arc<rayon::ThreadPool>,
    /// Pools of other sizes kept by `use_threads`.
    spare_pools: Vec<std::sync::Arc<rayon::ThreadPool>>,
    next_id: u32,
}

impl Solver {
    /// Builds the solver for a validated scene.
    pub fn new(scene: &Scene) -> Result<Solver, ParamError> {
        scene.validate()?;
        let p = scene.solver.clone();
        let dx = scene.fluid.spacing;
        let h = p.h_factor * dx;
        let rest_mass = p.rest_density / kernel::lattice_sum(dx, h);
        let lo = scene.container.lo();
        let hi = scene.container.hi();
        let mut tools: Vec<Tool> = scene
            .tools
            .iter()
            .map(|spec| {
                let pose = spec.pose();
                Tool {
                    spec: spec.clone(),
                    pose,
                    target: pose,
                    velocity: V3::zeros(),
                    angular_velocity: V3::zeros(),
                    layer: boundary::sample_tool(&spec.shape, dx, p.tool_inset * dx),
                    volumes: Vec::new(),
                    wrench: Wrench::default(),
                }
            })
            .collect();
        if !scene.terms.boundaries {
            tools.clear();
        }
        let mut fluid = FluidParticles::default();
        let mut next_id = 0;
        let margin = boundary::tool_seed_margin(dx, p.tool_inset * dx);
        for x in scene.fluid_positions() {
            // Fluid that would start inside a tool is not created.
            let inside = tools.iter().any(|t| {
                boundary::tool_contains(
                    &t.spec.shape,
                    &t.pose.inverse_transform_point(&x.into()).coords,
                    margin,
                )
            });
            if !inside {
                fluid.push(x, V3::zeros(), rest_mass, next_id);
                next_id += 1;
            }
        }
        let mut bnd = Boundary::default();
        if scene.terms.boundaries {
            bnd.pos = boundary::sample_container(lo, hi, dx);
        }
        // (The sampling's pushes leave spare capacity; tools are appended
        // later, a few hundred points.)
        bnd.pos.shrink_to_fit();
        bnd.n_walls = bnd.pos.len();
        let margin = V3::repeat(2.0 * h + dx);
        let mut s = Solver {
            grid: CellGrid::new(lo - margin, hi + margin, h),
            params: p.clone(),
            terms: scene.terms,
            gravity: V3::from(scene.gravity),
            lo,
            hi,
            spacing: dx,
            tool_spacing: dx,
            h,
            stiffness: p.stiffness,
            rest_mass,
            grad_gain: kernel::gradient_gain(dx, h),
            fluid,
            tools,
            bnd,
            nbrs: Vec::new(),
            nl: ListState::default(),
            list_scratch: ListScratch::default(),
            fsoa: FluidRecs::new(0.5 * (lo + hi), rest_mass),
            bsoa: Soa::default(),
            bnd_gen: 1,
            isa: Isa::detect(),
            wide_lists: false,
            amax: 0.0,
            disp_hint: None,
            records_fresh: false,
            comp_k: Vec::new(),
            wrench_parts: Vec::new(),
            gain_scratch: Vec::new(),
            packing_ratio: 1.0,
            time: 0.0,
            steps: 0,
            quarantined_total: 0,
            transition: None,
            pool: build_pool(p.threads),
            spare_pools: Vec::new(),
            next_id,
        };
        s.refresh_boundary_volumes();
        s.update_tool_particles(0.0, 1.0);
        s.compute_density_only();
        s.fluid.shrink_to_fit();
        Ok(s)
    }

    // ----- the step --------------------------------------------------------

    /// Advances the simulation by dt (in sub-steps if the CFL check asks for
    /// them). Returns the step's report, or an error with the state unchanged.
    pub fn step(&mut self) -> Result<StepReport, StepError> {
        // The whole step runs on a worker of the pool: its parallel sections
        // then start there, instead of each being handed over from the
        // calling thread and back (a futex wake and wait per section, which
        // at a few thousand particles cost a third of a one-thread step).
        // Called from a worker already (the node's loop), this is direct.
        // The pool's other workers poll for the step's jobs meanwhile
        // (`pollers`: no futex wake per section).
        let pool = self.pool.clone();
        pool.install(|| with_pollers(|| self.step_on_pool()))
    }

    /// The step, on a worker of the pool: quarantine, the sub-step count,
    /// the sub-steps, the report.
    fn step_on_pool(&mut self) -> Result<StepReport, StepError> {
        let t0 = Instant::now();
        let (pre, vmax, amax) = self.quarantine_state();
        let cfl = self.cfl_for_speed(vmax);
        let dt = self.params.dt;
        let needed = self.substeps_needed(cfl, amax);
        if !needed.is_finite() || needed > self.params.max_substeps as f64 {
            // What the quarantine pass measured is for this step only.
            self.disp_hint = None;
            self.records_fresh = false;
            return Err(StepError::Cfl {
                cfl,
                cfl_max: self.params.cfl_max,
                needed: if needed.is_finite() {
                    needed as u64
                } else {
                    u64::MAX
                },
                max_substeps: self.params.max_substeps,
            });
        }
        let n = needed as u32;
        let mut phases = PhaseTimes::default();
        let mut quarantined = pre;
        let (mut clamps, mut tool_clamps) = (0, 0);
        let sub = dt / n as f64;
        for t in &mut self.tools {
            t.wrench = Wrench::default();
        }
        for i in 0..n {
            let share = 1.0 / (n - i) as f64;
            let (q, c, tc) = self.substep(sub, 1.0 / n as f64, share, &mut phases);
            quarantined += q;
            clamps += c;
            tool_clamps += tc;
        }
        self.time += dt;
        self.steps += 1;
        self.quarantined_total += quarantined as u64;
        let mut r = self.report();
        r.substeps = n;
        r.cfl = cfl;
        r.quarantined = quarantined;
        r.wall_clamps = clamps;
        r.tool_clamps = tool_clamps;
        phases.total = t0.elapsed().as_secs_f64() * 1e3;
        r.phases = phases;
        Ok(r)
    }

    /// One sub-step of length `dt`: boundaries, lists, density, the tools'
    /// wrench (weighted by `wrench_weight`), forces and integration, fluid
    /// put back out of the tools. Adds its phase times to `ph`; returns
    /// (quarantined, clamped to the walls, clamped out of tools).
    fn substep(
        &mut self,
        dt: f64,
        wrench_weight: f64,
        tool_share: f64,
        ph: &mut PhaseTimes,
    ) -> (usize, usize, usize) {
        let t = Instant::now();
        if self.terms.boundaries && self.bnd.volumes_h != self.h {
            self.refresh_boundary_volumes();
        }
        self.update_tool_particles(dt, tool_share);
        let t1 = Instant::now();
        ph.boundaries += (t1 - t).as_secs_f64() * 1e3;
        self.neighbour_search();
        let t2 = Instant::now();
        ph.neighbours += (t2 - t1).as_secs_f64() * 1e3;
        self.density_pass();
        let t3 = Instant::now();
        ph.density += (t3 - t2).as_secs_f64() * 1e3;
        // The tools' wrench reads the state before this sub-step moves it.
        self.wrench_pass(wrench_weight);
        let t4 = Instant::now();
        ph.boundaries += (t4 - t3).as_secs_f64() * 1e3;
        let (q, c, integrate_ms) = self.force_pass(dt, true);
        let total = t4.elapsed().as_secs_f64() * 1e3;
        ph.forces += (total - integrate_ms).max(0.0);
        ph.integration += integrate_ms.min(total);
        let t5 = Instant::now();
        let tc = self.clamp_out_of_tools(dt, wrench_weight);
        ph.boundaries += t5.elapsed().as_secs_f64() * 1e3;
        (q, c, tc)
    }

    /// Recomputes density, pressure and accelerations for the current
    /// positions (no motion): used at construction and after the adaptation
    /// adds or removes particles. The accelerations feed the next step's
    /// force criterion, which must see the state it will integrate.
    pub fn compute_density_only(&mut self) {
        // Called between steps, after the particles may have changed: no
        // measurement of the last quarantine pass applies.
        self.disp_hint = None;
        self.records_fresh = false;
        if self.terms.boundaries && self.bnd.volumes_h != self.h {
            self.refresh_boundary_volumes();
        }
        self.neighbour_search();
        self.density_pass();
        self.force_pass(self.params.dt, false);
    }

    /// Sub-steps of dt the step needs (≥ 1; not finite if the state is
    /// not), for CFL number `cfl` and largest acceleration `amax`.
    fn substeps_needed(&self, cfl: f64, amax: f64) -> f64 {
        let dt = self.params.dt;
        // Speed (CFL) and force criteria: dt_sub·(c+v)/h ≤ cfl_max and
        // dt_sub ≤ 0.25·√(h/a_max) (Monaghan 1992).
        let by_speed = (cfl / self.params.cfl_max).ceil();
        let by_force = if amax > 0.0 {
            (dt / (0.25 * (self.h / amax).sqrt())).ceil()
        } else {
            1.0
        };
        // Viscous criterion (Monaghan 1992, dt·0.6·α·c/h ≤ cfl_max): binds
        // only for large α, where the explicit viscosity would otherwise blow up.
        let by_visc = (dt * 0.6 * self.artificial_alpha() * self.sound_speed()
            / (self.h * self.params.cfl_max))
            .ceil();
        by_speed.max(by_force).max(by_visc).max(1.0)
    }

    /// CFL number dt·(c + v_max)/h for the whole dt [-].
    pub fn cfl_number(&self) -> f64 {
        let vmax = self.fluid.vel.iter().map(|v| v.norm()).fold(0.0, f64::max);
        self.cfl_for_speed(vmax)
    }

    /// CFL number for the largest fluid speed `vmax` [m/s] (tools included).
    fn cfl_for_speed(&self, vmax: f64) -> f64 {
        let tool_v = self
            .tools
            .iter()
            .map(|t| t.velocity.norm() + t.angular_velocity.norm() * t.spec.bounding_radius())
            .fold(0.0, f64::max);
        self.params.dt * (self.sound_speed() + vmax.max(tool_v)) / self.h
    }
}
