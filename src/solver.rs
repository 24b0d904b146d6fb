//! The weakly compressible SPH solver (method.md §1): density by summation
//! (eq 3), Tait equation of state (eq 5), symmetric pressure acceleration
//! (eq 4), viscosity, gravity and Akinci boundary particles, symplectic
//! Euler at a fixed dt with a CFL check and sub-steps. Pure: no ROS, no I/O.
//!
//! Every parallel loop is a per-particle gather over neighbours visited in a
//! fixed order, and every reduction runs serially, so a run gives the same
//! bits whatever the number of threads.

use crate::boundary;
use crate::compensation::{TransitionTerms, VelocityTerm, PAPER_MASS_FLOOR};
use crate::grid::CellGrid;
use crate::kernel;
use crate::params::{ParamError, SolverParams, Terms, ViscosityModel};
use crate::scene::{Scene, ToolSpec};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use rayon::prelude::*;
use std::time::Instant;
use thiserror::Error;

type V3 = Vector3<f64>;

/// Particles per chunk of the parallel loops (and of the neighbour lists).
const CHUNK: usize = 512;

/// Factor on P_i/ρ_i² in the boundary pressure force.
pub const BOUNDARY_PRESSURE_FACTOR: f64 = 1.0;

/// Fluid particle state, struct of arrays. Index order changes every step
/// (particles are sorted by grid cell for locality); `id` follows them.
#[derive(Debug, Clone, Default)]
pub struct FluidParticles {
    /// Position [m].
    pub pos: Vec<V3>,
    /// Velocity [m/s].
    pub vel: Vec<V3>,
    /// Mass [kg] (ramps during transitions).
    pub mass: Vec<f64>,
    /// Mass at the start of the running transition [kg].
    pub mass_start: Vec<f64>,
    /// Mass at the end of the running transition [kg].
    pub mass_target: Vec<f64>,
    /// ṁ [kg/s], set by the adaptation before each step.
    pub mass_rate: Vec<f64>,
    /// Density from the last step [kg/m³].
    pub density: Vec<f64>,
    /// Pressure from the last step [Pa].
    pub pressure: Vec<f64>,
    /// Acceleration from the last step [m/s²].
    pub acc: Vec<V3>,
    /// Stable identifier.
    pub id: Vec<u32>,
}

impl FluidParticles {
    pub fn len(&self) -> usize {
        self.pos.len()
    }
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Appends a particle at rest.
    pub fn push(&mut self, pos: V3, vel: V3, mass: f64, id: u32) {
        self.pos.push(pos);
        self.vel.push(vel);
        self.mass.push(mass);
        self.mass_start.push(mass);
        self.mass_target.push(mass);
        self.mass_rate.push(0.0);
        self.density.push(0.0);
        self.pressure.push(0.0);
        self.acc.push(V3::zeros());
        self.id.push(id);
    }

    /// Keeps the particles for which `keep` is true, in order.
    pub fn retain_by(&mut self, keep: &[bool]) {
        fn f<T: Copy>(v: &mut Vec<T>, keep: &[bool]) {
            let mut k = 0;
            for i in 0..v.len() {
                if keep[i] {
                    v[k] = v[i];
                    k += 1;
                }
            }
            v.truncate(k);
        }
        f(&mut self.pos, keep);
        f(&mut self.vel, keep);
        f(&mut self.mass, keep);
        f(&mut self.mass_start, keep);
        f(&mut self.mass_target, keep);
        f(&mut self.mass_rate, keep);
        f(&mut self.density, keep);
        f(&mut self.pressure, keep);
        f(&mut self.acc, keep);
        f(&mut self.id, keep);
    }

    fn permute(&mut self, perm: &[u32], s3: &mut Vec<V3>, s1: &mut Vec<f64>, su: &mut Vec<u32>) {
        fn p<T: Copy>(v: &mut Vec<T>, perm: &[u32], s: &mut Vec<T>) {
            s.clear();
            s.extend(perm.iter().map(|&k| v[k as usize]));
            std::mem::swap(v, s);
        }
        p(&mut self.pos, perm, s3);
        p(&mut self.vel, perm, s3);
        p(&mut self.acc, perm, s3);
        p(&mut self.mass, perm, s1);
        p(&mut self.mass_start, perm, s1);
        p(&mut self.mass_target, perm, s1);
        p(&mut self.mass_rate, perm, s1);
        p(&mut self.density, perm, s1);
        p(&mut self.pressure, perm, s1);
        p(&mut self.id, perm, su);
    }
}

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

/// Force and torque the fluid exerts on a tool, world frame; the torque is
/// about the tool frame's origin.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Wrench {
    /// Force [N].
    pub force: V3,
    /// Torque [N·m].
    pub torque: V3,
}

/// A kinematic tool and its boundary particles.
#[derive(Debug, Clone)]
pub struct Tool {
    pub spec: ToolSpec,
    /// Current pose (world ← tool).
    pub pose: Isometry3<f64>,
    /// Commanded pose, approached at the speed limits.
    pub target: Isometry3<f64>,
    /// Linear velocity of the tool origin [m/s].
    pub velocity: V3,
    /// Angular velocity [rad/s].
    pub angular_velocity: V3,
    /// Surface sample points in the tool frame.
    pub local_points: Vec<V3>,
    /// Akinci volumes of the samples for the current h [m³].
    pub volumes: Vec<f64>,
    /// Fluid's wrench on the tool, mean over the last step's sub-steps.
    pub wrench: Wrench,
}

/// Largest rotation rate of a tool approaching its commanded orientation [rad/s].
pub const MAX_TOOL_ANGULAR_SPEED: f64 = 20.0;

/// Lanes of the neighbour loops: every particle's lists are padded to a
/// multiple of this with a phantom neighbour (index n for fluid, n_b for
/// boundary) that sits far away with zero mass, so its terms are exactly 0.
const LANES: usize = 4;

/// Verlet skin as a fraction of h: lists hold pairs closer than h·(1 + SKIN)
/// and are reused until a particle may have moved (or h grown) into the skin.
const SKIN: f64 = 0.2;

/// Cells scanned on each side in the list build (cells of R / REACH):
/// reach 2 (125 cells of R/2) measured no faster than 27 cells of R here.
const REACH: usize = 1;

/// Coordinate of the phantom neighbour [m].
const PHANTOM_POS: f64 = 1e30;

/// Neighbour lists of one chunk of fluid particles (CSR), padded to LANES.
#[derive(Debug, Clone, Default)]
struct NbrChunk {
    start: usize,
    f_off: Vec<u32>,
    f_idx: Vec<u32>,
    b_off: Vec<u32>,
    b_idx: Vec<u32>,
    /// 1 + the largest index in `f_idx` / `b_idx` (0 if empty).
    f_bound: u32,
    b_bound: u32,
}

/// What the current neighbour lists were built for.
#[derive(Debug, Clone, Default)]
struct ListState {
    valid: bool,
    /// List radius R = h·(1 + SKIN) at the build [m].
    radius: f64,
    n: usize,
    nb: usize,
    nw: usize,
    boundaries: bool,
    /// Fluid positions at the build.
    ref_pos: Vec<V3>,
    /// Tool particle positions at the build.
    ref_tool: Vec<V3>,
    /// Cell size the fluid and wall grids were shaped for.
    grid_cell: f64,
    wall_cell: f64,
    rebuilds: u64,
}

/// Appends to `out`, in slot order, the points of slots `run` (mapped to
/// indices by `map` = (sorted list, offset), or the identity) closer than
/// √r2 to `q`, except index `skip`. Branch-free: every candidate is written
/// and the length only advances for the accepted ones.
#[inline(always)]
fn scan_run(
    rec: &[R4],
    run: std::ops::Range<usize>,
    map: Option<(&[u32], u32)>,
    q: [f64; 3],
    r2: f64,
    skip: usize,
    out: &mut Vec<u32>,
) {
    out.reserve(run.len());
    let base = out.len();
    let dst = out.spare_capacity_mut();
    let mut k = 0;
    for s in run {
        let j = match map {
            Some((sorted, off)) => (sorted[s] + off) as usize,
            None => s,
        };
        let p = &rec[j].0;
        let (dx, dy, dz) = (q[0] - p[0], q[1] - p[1], q[2] - p[2]);
        let d2 = dx * dx + dy * dy + dz * dz;
        dst[k].write(j as u32);
        k += (d2 < r2 && j != skip) as usize;
    }
    // SAFETY: the first k spare slots were written above.
    unsafe { out.set_len(base + k) };
}

/// Four f64 on a 32-byte boundary: one particle's record in the kernels.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C, align(32))]
struct R4([f64; 4]);

/// Particle data in the layout of the neighbour kernels, with one phantom
/// entry at the end: `a` = (x, y, z, m), `b` = (vx, vy, vz, P/ρ²/K) for
/// fluid, (vx, vy, vz, 0) for boundary, where m is the mass or Ψ.
#[derive(Debug, Clone, Default)]
struct Soa {
    a: Vec<R4>,
    b: Vec<R4>,
    rho: Vec<f64>,
    /// Boundary generation the wall part was copied at.
    gen: u64,
}

impl Soa {
    fn resize(&mut self, len: usize) {
        self.a.resize(len, R4::default());
        self.b.resize(len, R4::default());
        self.rho.resize(len, 0.0);
    }
    fn len(&self) -> usize {
        self.a.len().min(self.b.len()).min(self.rho.len())
    }
    fn set_phantom(&mut self, k: usize) {
        self.a[k] = R4([PHANTOM_POS, PHANTOM_POS, PHANTOM_POS, 0.0]);
        self.b[k] = R4([0.0; 4]);
        self.rho[k] = 1.0;
    }
}

/// The spiky kernel's constants for one h, in the form the kernels use:
/// q = max(1 − r/h, 0), w = wc·q³, dw/dr = dwc·q².
#[derive(Debug, Clone, Copy)]
struct KernelConsts {
    inv_h: f64,
    wc: f64,
    dwc: f64,
}

impl KernelConsts {
    fn new(h: f64) -> Self {
        KernelConsts {
            inv_h: 1.0 / h,
            wc: 15.0 / (std::f64::consts::PI * h * h * h),
            dwc: -45.0 / (std::f64::consts::PI * h * h * h * h),
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct ForceConsts {
    k: KernelConsts,
    g: V3,
    alpha: f64,
    /// 2αhc.
    knu: f64,
    eps_xsph: f64,
    /// 2ε (XSPH).
    e2: f64,
    alpha_b: f64,
    /// α_b·h·c.
    knu_b: f64,
    eta2: f64,
}

/// Boundary particles: the container's (static, first) then the tools'.
#[derive(Debug, Clone, Default)]
struct Boundary {
    pos: Vec<V3>,
    vel: Vec<V3>,
    /// Pseudo-mass Ψ_b = ρ0 V_b [kg].
    psi: Vec<f64>,
    /// 0 for the container, k + 1 for tool k.
    owner: Vec<u16>,
    n_walls: usize,
    wall_volumes: Vec<f64>,
    wall_grid: CellGrid,
    tool_grid: CellGrid,
    /// h the volumes were computed for.
    volumes_h: f64,
}

/// The solver: state, parameters and scratch memory.
pub struct Solver {
    params: SolverParams,
    terms: Terms,
    gravity: V3,
    lo: V3,
    hi: V3,
    spacing: f64,
    h: f64,
    stiffness: f64,
    rest_mass: f64,
    /// K of `kernel::gradient_gain`: pressure forces are divided by it.
    grad_gain: f64,
    pub(crate) fluid: FluidParticles,
    tools: Vec<Tool>,
    bnd: Boundary,
    grid: CellGrid,
    nbrs: Vec<NbrChunk>,
    nl: ListState,
    fsoa: Soa,
    bsoa: Soa,
    /// Bumped whenever boundary Ψ or wall data change.
    bnd_gen: u64,
    /// Run the AVX2 build of the neighbour loops.
    simd: bool,
    xsph: Vec<V3>,
    perm: Vec<u32>,
    s3: Vec<V3>,
    s1: Vec<f64>,
    su: Vec<u32>,
    time: f64,
    steps: u64,
    quarantined_total: u64,
    pub(crate) transition: TransitionTerms,
    pool: rayon::ThreadPool,
    next_id: u32,
}

fn build_pool(threads: usize) -> rayon::ThreadPool {
    let mut b = rayon::ThreadPoolBuilder::new();
    if threads > 0 {
        b = b.num_threads(threads);
    }
    b.thread_name(|i| format!("sph-worker-{i}"))
        .build()
        .expect("thread pool")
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
                    local_points: boundary::sample_tool(&spec.shape, dx),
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
        for x in scene.fluid_positions() {
            // Fluid that would start inside a tool is not created.
            let inside = tools.iter().any(|t| {
                boundary::tool_contains(
                    &t.spec.shape,
                    &t.pose.inverse_transform_point(&x.into()).coords,
                    dx * 0.5,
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
        bnd.n_walls = bnd.pos.len();
        bnd.vel = vec![V3::zeros(); bnd.n_walls];
        bnd.owner = vec![0; bnd.n_walls];
        let margin = V3::repeat(2.0 * h + dx);
        let mut s = Solver {
            grid: CellGrid::new(lo - margin, hi + margin, h),
            params: p.clone(),
            terms: scene.terms,
            gravity: V3::from(scene.gravity),
            lo,
            hi,
            spacing: dx,
            h,
            stiffness: p.stiffness,
            rest_mass,
            grad_gain: kernel::gradient_gain(dx, h),
            fluid,
            tools,
            bnd,
            nbrs: Vec::new(),
            nl: ListState::default(),
            fsoa: Soa::default(),
            bsoa: Soa::default(),
            bnd_gen: 1,
            simd: lanes::detect(),
            xsph: Vec::new(),
            perm: Vec::new(),
            s3: Vec::new(),
            s1: Vec::new(),
            su: Vec::new(),
            time: 0.0,
            steps: 0,
            quarantined_total: 0,
            transition: TransitionTerms::default(),
            pool: build_pool(p.threads),
            next_id,
        };
        s.refresh_boundary_volumes();
        s.update_tool_particles(0.0);
        s.compute_density_only();
        Ok(s)
    }

    // ----- accessors -------------------------------------------------------

    pub fn params(&self) -> &SolverParams {
        &self.params
    }
    pub fn terms(&self) -> &Terms {
        &self.terms
    }
    pub fn fluid(&self) -> &FluidParticles {
        &self.fluid
    }
    pub fn tools(&self) -> &[Tool] {
        &self.tools
    }
    /// Simulated time [s].
    pub fn time(&self) -> f64 {
        self.time
    }
    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }
    /// Current kernel support radius h [m].
    pub fn h(&self) -> f64 {
        self.h
    }
    /// Current stiffness β [Pa].
    pub fn stiffness(&self) -> f64 {
        self.stiffness
    }
    /// Initial particle spacing dx [m].
    pub fn spacing(&self) -> f64 {
        self.spacing
    }
    /// Mass of an initial lattice particle, ρ0 / Σ_lattice w [kg].
    pub fn rest_mass(&self) -> f64 {
        self.rest_mass
    }
    /// Container [lo, hi].
    pub fn container(&self) -> (V3, V3) {
        (self.lo, self.hi)
    }
    pub fn gravity(&self) -> V3 {
        self.gravity
    }
    /// Worker threads of the solver's pool.
    pub fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }
    /// Neighbour-list builds since the start (the lists are reused between
    /// steps while no particle can have entered another's support).
    pub fn neighbour_rebuilds(&self) -> u64 {
        self.nl.rebuilds
    }
    /// Particles quarantined since the start.
    pub fn quarantined_total(&self) -> u64 {
        self.quarantined_total
    }
    /// Boundary particle positions (container first, then tools) [m].
    pub fn boundary_positions(&self) -> &[V3] {
        &self.bnd.pos
    }
    /// Number of container wall particles.
    pub fn wall_particle_count(&self) -> usize {
        self.bnd.n_walls
    }
    /// Total fluid mass Σ m_i [kg].
    pub fn total_mass(&self) -> f64 {
        self.fluid.mass.iter().sum()
    }
    /// Total momentum Σ m_i v_i [kg·m/s].
    pub fn momentum(&self) -> V3 {
        self.fluid
            .mass
            .iter()
            .zip(&self.fluid.vel)
            .fold(V3::zeros(), |a, (m, v)| a + v * *m)
    }

    /// Effective speed of sound √(βγ/(ρ0 K)) at the current β [m/s]: the
    /// pressure forces are divided by the lattice gradient gain K.
    pub fn sound_speed(&self) -> f64 {
        self.params.sound_speed(self.stiffness) / self.grad_gain.sqrt()
    }

    /// Gradient gain K of the lattice (see `kernel::gradient_gain`).
    pub fn gradient_gain(&self) -> f64 {
        self.grad_gain
    }

    /// A fresh particle identifier.
    pub(crate) fn new_id(&mut self) -> u32 {
        let id = self.next_id;
        self.next_id += 1;
        id
    }

    // ----- run-time changes ------------------------------------------------

    /// Replaces the parameters between steps. `h_factor` cannot change at run
    /// time (it is the scene's resolution); the rest can. On error nothing
    /// changes.
    pub fn set_params(&mut self, p: SolverParams) -> Result<(), ParamError> {
        p.validate()?;
        if p.h_factor != self.params.h_factor {
            return Err(ParamError::new(
                "h_factor",
                "read-only at run time: it fixes the scene's resolution",
            ));
        }
        if p.threads != self.params.threads {
            self.pool = build_pool(p.threads);
        }
        if p.stiffness != self.params.stiffness {
            // Keep the current β/β_base ratio (the adaptation scales β with h²).
            self.stiffness *= p.stiffness / self.params.stiffness;
        }
        let rho_changed = p.rest_density != self.params.rest_density;
        self.params = p;
        if rho_changed {
            self.refresh_psi();
        }
        Ok(())
    }

    /// Sets gravity [m/s²]; rejects non-finite values.
    pub fn set_gravity(&mut self, g: V3) -> Result<(), ParamError> {
        if !g.iter().all(|x| x.is_finite()) {
            return Err(ParamError::new(
                "gravity",
                format!("must be finite, got {g:?}"),
            ));
        }
        self.gravity = g;
        Ok(())
    }

    /// Switches terms on or off between steps.
    pub fn set_terms(&mut self, t: Terms) {
        self.terms = t;
    }

    /// Restores a saved fluid state, h, β and time (checkpoints of the
    /// reproduction: every arm starts from the same settled state).
    pub(crate) fn restore_state(
        &mut self,
        fluid: &FluidParticles,
        h: f64,
        stiffness: f64,
        time: f64,
    ) {
        self.fluid = fluid.clone();
        self.h = h;
        self.stiffness = stiffness;
        self.time = time;
        self.compute_density_only();
    }

    /// Sets the shared kernel radius h and stiffness β (the adaptation's
    /// ramps). Boundary volumes follow h at the next step.
    pub(crate) fn set_h_and_stiffness(&mut self, h: f64, stiffness: f64) {
        self.h = h;
        self.stiffness = stiffness;
    }

    /// Commands a tool pose. The tool moves there at most at
    /// `max_tool_speed` and `MAX_TOOL_ANGULAR_SPEED`; its velocity is the
    /// motion per step. Non-finite poses are refused.
    pub fn set_tool_target(&mut self, tool: usize, pose: Isometry3<f64>) -> Result<(), ParamError> {
        let t = self
            .tools
            .get_mut(tool)
            .ok_or_else(|| ParamError::new("tool", format!("no tool with index {tool}")))?;
        let ok = pose.translation.vector.iter().all(|x| x.is_finite())
            && pose.rotation.coords.iter().all(|x| x.is_finite());
        if !ok {
            return Err(ParamError::new("pose", "non-finite pose"));
        }
        t.target = pose;
        Ok(())
    }

    /// Index of the tool with this name.
    pub fn tool_index(&self, name: &str) -> Option<usize> {
        self.tools.iter().position(|t| t.spec.name == name)
    }

    // ----- boundaries ------------------------------------------------------

    /// Ψ_b = κ·ρ0·V_b with κ = Σ_plane w / Σ_lattice w at the wall spacing
    /// and current h: calibrates Akinci's volumes so that a flat wall layer
    /// sampled at the fluid spacing stands in exactly for the missing fluid
    /// layer (the initial lattice then has ρ0 next to flat walls, instead of
    /// ~8 % over-density and a pressure burst at t = 0).
    fn refresh_psi(&mut self) {
        let kappa = kernel::plane_lattice_sum(self.spacing, self.h)
            / kernel::lattice_sum(self.spacing, self.h);
        let rho0 = self.params.rest_density * kappa;
        let nw = self.bnd.n_walls;
        self.bnd_gen += 1;
        for b in 0..nw {
            self.bnd.psi[b] = rho0 * self.bnd.wall_volumes[b];
        }
        let mut k = nw;
        for t in &self.tools {
            for v in &t.volumes {
                self.bnd.psi[k] = rho0 * v;
                k += 1;
            }
        }
    }

    /// Recomputes Akinci volumes and the wall grid for the current h.
    fn refresh_boundary_volumes(&mut self) {
        let h = self.h;
        let nw = self.bnd.n_walls;
        boundary::akinci_volumes(&self.bnd.pos[..nw], h, &mut self.bnd.wall_volumes);
        let nt: usize = self.tools.iter().map(|t| t.local_points.len()).sum();
        for t in &mut self.tools {
            let mut v = std::mem::take(&mut t.volumes);
            boundary::akinci_volumes(&t.local_points, h, &mut v);
            t.volumes = v;
        }
        self.bnd.psi.resize(nw + nt, 0.0);
        self.bnd.pos.truncate(nw);
        self.bnd.vel.truncate(nw);
        self.bnd.owner.truncate(nw);
        for (k, t) in self.tools.iter().enumerate() {
            for p in &t.local_points {
                self.bnd
                    .pos
                    .push(t.pose.rotation * p + t.pose.translation.vector);
                self.bnd.vel.push(V3::zeros());
                self.bnd.owner.push(k as u16 + 1);
            }
        }
        self.refresh_psi();
        self.bnd.volumes_h = h;
    }

    /// Moves tools one sub-step of length `dt` toward their targets and
    /// places their boundary particles; rebuilds the tool grid.
    fn update_tool_particles(&mut self, dt: f64) {
        if self.tools.is_empty() {
            return;
        }
        let vmax = self.params.max_tool_speed;
        for t in &mut self.tools {
            if dt > 0.0 {
                let d = t.target.translation.vector - t.pose.translation.vector;
                let dist = d.norm();
                let step = if dist > vmax * dt {
                    d * (vmax * dt / dist)
                } else {
                    d
                };
                let rel: UnitQuaternion<f64> = t.target.rotation * t.pose.rotation.inverse();
                let angle = rel.angle();
                let max_a = MAX_TOOL_ANGULAR_SPEED * dt;
                let rot = if angle > max_a {
                    UnitQuaternion::identity().slerp(&rel, max_a / angle)
                } else {
                    rel
                };
                t.velocity = step / dt;
                t.angular_velocity = rot.scaled_axis() / dt;
                t.pose.translation.vector += step;
                t.pose.rotation = rot * t.pose.rotation;
                t.pose.rotation.renormalize();
            }
        }
        let nw = self.bnd.n_walls;
        let mut k = nw;
        for t in &self.tools {
            for p in &t.local_points {
                let world = t.pose.rotation * p + t.pose.translation.vector;
                self.bnd.pos[k] = world;
                self.bnd.vel[k] = t.velocity
                    + t.angular_velocity
                        .cross(&(world - t.pose.translation.vector));
                k += 1;
            }
        }
    }

    // ----- the step --------------------------------------------------------

    /// CFL number dt·(c + v_max)/h for the whole dt [-].
    pub fn cfl_number(&self) -> f64 {
        let vmax = self.fluid.vel.iter().map(|v| v.norm()).fold(0.0, f64::max);
        let tool_v = self
            .tools
            .iter()
            .map(|t| t.velocity.norm() + t.angular_velocity.norm() * t.spec.bounding_radius())
            .fold(0.0, f64::max);
        self.params.dt * (self.sound_speed() + vmax.max(tool_v)) / self.h
    }

    /// Advances the simulation by dt (in sub-steps if the CFL check asks for
    /// them). Returns the step's report, or an error with the state unchanged.
    pub fn step(&mut self) -> Result<StepReport, StepError> {
        let t0 = Instant::now();
        let pre = self.quarantine_state();
        let cfl = self.cfl_number();
        let amax = self.fluid.acc.iter().map(|a| a.norm()).fold(0.0, f64::max);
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
        let needed = by_speed.max(by_force).max(by_visc).max(1.0);
        if !needed.is_finite() || needed > self.params.max_substeps as f64 {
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
        let mut clamps = 0;
        let sub = dt / n as f64;
        for t in &mut self.tools {
            t.wrench = Wrench::default();
        }
        for _ in 0..n {
            let (q, c) = self.substep(sub, 1.0 / n as f64, &mut phases);
            quarantined += q;
            clamps += c;
        }
        self.time += dt;
        self.steps += 1;
        self.quarantined_total += quarantined as u64;
        let mut r = self.report();
        r.substeps = n;
        r.cfl = cfl;
        r.quarantined = quarantined;
        r.wall_clamps = clamps;
        phases.total = t0.elapsed().as_secs_f64() * 1e3;
        r.phases = phases;
        Ok(r)
    }

    /// Quarantines non-finite state that entered between steps (through the
    /// public API or the adaptation): a non-finite velocity becomes zero, a
    /// non-finite position coordinate the container's centre on that axis,
    /// a non-finite mass is impossible by construction and is not touched.
    /// Returns the number of particles fixed.
    fn quarantine_state(&mut self) -> usize {
        let mid = (self.lo + self.hi) * 0.5;
        let mut n = 0;
        let f = &mut self.fluid;
        for i in 0..f.len() {
            let mut bad = false;
            if !f.vel[i].iter().all(|x| x.is_finite()) {
                f.vel[i] = V3::zeros();
                bad = true;
            }
            for a in 0..3 {
                if !f.pos[i][a].is_finite() {
                    f.pos[i][a] = mid[a];
                    bad = true;
                }
            }
            if !f.acc[i].iter().all(|x| x.is_finite()) {
                f.acc[i] = V3::zeros();
                bad = true;
            }
            n += bad as usize;
        }
        n
    }

    /// Statistics of the current state (no phase times).
    pub fn report(&self) -> StepReport {
        let f = &self.fluid;
        let rho0 = self.params.rest_density;
        let mut ke = 0.0;
        let mut sv2 = 0.0;
        let mut vmax2: f64 = 0.0;
        let mut err_sum = 0.0;
        let mut err_max: f64 = 0.0;
        let mut mass = 0.0;
        for i in 0..f.len() {
            let v2 = f.vel[i].norm_squared();
            ke += 0.5 * f.mass[i] * v2;
            sv2 += v2;
            vmax2 = vmax2.max(v2);
            mass += f.mass[i];
            let e = (f.density[i] - rho0).max(0.0) / rho0;
            err_sum += e;
            err_max = err_max.max(e);
        }
        let n = f.len().max(1) as f64;
        StepReport {
            time: self.time,
            particles: f.len(),
            substeps: 0,
            total_mass: mass,
            kinetic_energy: ke,
            sum_v2: sv2,
            max_speed: vmax2.sqrt(),
            density_error_mean_pct: 100.0 * err_sum / n,
            density_error_max_pct: 100.0 * err_max,
            cfl: self.cfl_number(),
            quarantined: 0,
            wall_clamps: 0,
            h: self.h,
            stiffness: self.stiffness,
            phases: PhaseTimes::default(),
        }
    }

    /// Makes the neighbour lists valid for the current state: reuses them
    /// (Verlet lists with a skin) unless a particle may have come within h
    /// of one not in its list, the particle set or h outgrew the lists.
    fn neighbour_search(&mut self) {
        if !self.lists_valid() {
            self.rebuild_lists();
        }
    }

    /// True if the lists built at radius R still hold every pair closer than
    /// the current h: h + 2·max fluid displacement < R (fluid–fluid and
    /// fluid–wall), h + max fluid + max tool displacement < R (fluid–tool).
    fn lists_valid(&self) -> bool {
        let nl = &self.nl;
        let n = self.fluid.len();
        if !nl.valid
            || nl.n != n
            || nl.boundaries != self.terms.boundaries
            || nl.nb != self.bnd.pos.len()
            || nl.nw != self.bnd.n_walls
            || nl.ref_pos.len() != n
        {
            return false;
        }
        let pos = &self.fluid.pos;
        let refp = &nl.ref_pos;
        // Max of squared displacements (NaN → infinite: rebuild).
        let max_d2 = |a: &[V3], b: &[V3]| -> f64 {
            a.iter().zip(b).fold(0.0f64, |m, (p, q)| {
                let d2 = (p - q).norm_squared();
                if d2.is_nan() {
                    f64::INFINITY
                } else {
                    m.max(d2)
                }
            })
        };
        let df2 = self.pool.install(|| {
            pos.par_chunks(4 * CHUNK)
                .zip(refp.par_chunks(4 * CHUNK))
                .map(|(a, b)| max_d2(a, b))
                .reduce(|| 0.0, f64::max)
        });
        let df = df2.sqrt();
        let lim = nl.radius * (1.0 - 1e-9);
        // (NaN displacements were mapped to ∞ above, so ≥ also catches them.)
        if self.h + 2.0 * df >= lim {
            return false;
        }
        if self.terms.boundaries && self.bnd.pos.len() > self.bnd.n_walls {
            let dt = max_d2(&self.bnd.pos[self.bnd.n_walls..], &nl.ref_tool).sqrt();
            if self.h + df + dt >= lim {
                return false;
            }
        }
        true
    }

    /// Sorts particles by cell (radius R = h·(1 + skin)) and builds the
    /// padded neighbour lists of all pairs closer than R.
    fn rebuild_lists(&mut self) {
        let h = self.h;
        let rad = h * (1.0 + SKIN);
        let r2 = rad * rad;
        let margin = V3::repeat(2.0 * rad + self.spacing);
        let (glo, ghi) = (self.lo - margin, self.hi + margin);
        if self.nl.grid_cell != rad {
            self.grid.reshape_for_radius(glo, ghi, rad, REACH);
            self.nl.grid_cell = rad;
        }
        self.grid.build(&self.fluid.pos);
        self.perm.clear();
        self.perm.extend_from_slice(self.grid.sorted());
        self.fluid
            .permute(&self.perm, &mut self.s3, &mut self.s1, &mut self.su);
        self.grid.assume_sorted();
        let use_bnd = self.terms.boundaries;
        let nw = self.bnd.n_walls;
        let nb = self.bnd.pos.len();
        if use_bnd {
            if self.nl.wall_cell != rad || self.nl.nw != nw {
                self.bnd.wall_grid.reshape_for_radius(glo, ghi, rad, REACH);
                self.bnd.wall_grid.build(&self.bnd.pos[..nw]);
                self.nl.wall_cell = rad;
            }
            self.bnd.tool_grid.reshape_for_radius(glo, ghi, rad, REACH);
            self.bnd.tool_grid.build(&self.bnd.pos[nw..]);
        }
        let n = self.fluid.len();
        let nchunks = n.div_ceil(CHUNK);
        self.nbrs.resize_with(nchunks, NbrChunk::default);
        self.nbrs.truncate(nchunks);
        // Positions in the kernels' layout (the density pass refreshes them).
        self.fsoa.resize(n + 1);
        for (r, p) in self.fsoa.a.iter_mut().zip(&self.fluid.pos) {
            *r = R4([p.x, p.y, p.z, 0.0]);
        }
        self.fsoa.set_phantom(n);
        self.refresh_boundary_soa();
        let pos = &self.fluid.pos;
        let (frec, brec) = (&self.fsoa.a, &self.bsoa.a);
        let grid = &self.grid;
        let bnd = &self.bnd;
        let (fpad, bpad) = (n as u32, nb as u32);
        let simd = self.simd;
        self.pool.install(|| {
            self.nbrs.par_iter_mut().enumerate().for_each(|(c, nc)| {
                let start = c * CHUNK;
                let end = (start + CHUNK).min(n);
                nc.start = start;
                nc.f_off.clear();
                nc.f_idx.clear();
                nc.b_off.clear();
                nc.b_idx.clear();
                nc.f_off.push(0);
                nc.b_off.push(0);
                for i in start..end {
                    let p = pos[i];
                    let f0 = nc.f_idx.len();
                    let q = [p.x, p.y, p.z];
                    // Fluid is in cell order: slots are indices.
                    grid.for_each_row(&p, |a, b| {
                        lanes::scan_identity(simd, frec, a..b, q, r2, i, &mut nc.f_idx)
                    });
                    while (nc.f_idx.len() - f0) % LANES != 0 {
                        nc.f_idx.push(fpad);
                    }
                    nc.f_off.push(nc.f_idx.len() as u32);
                    if use_bnd {
                        let b0 = nc.b_idx.len();
                        let walls = Some((bnd.wall_grid.sorted(), 0));
                        bnd.wall_grid.for_each_row(&p, |a, b| {
                            scan_run(brec, a..b, walls, q, r2, usize::MAX, &mut nc.b_idx)
                        });
                        let tools = Some((bnd.tool_grid.sorted(), nw as u32));
                        bnd.tool_grid.for_each_row(&p, |a, b| {
                            scan_run(brec, a..b, tools, q, r2, usize::MAX, &mut nc.b_idx)
                        });
                        while (nc.b_idx.len() - b0) % LANES != 0 {
                            nc.b_idx.push(bpad);
                        }
                    }
                    nc.b_off.push(nc.b_idx.len() as u32);
                }
                nc.f_bound = nc.f_idx.iter().max().map_or(0, |&j| j + 1);
                nc.b_bound = nc.b_idx.iter().max().map_or(0, |&j| j + 1);
            });
        });
        let nl = &mut self.nl;
        nl.ref_pos.clear();
        nl.ref_pos.extend_from_slice(&self.fluid.pos);
        nl.ref_tool.clear();
        nl.ref_tool.extend_from_slice(&self.bnd.pos[nw..]);
        nl.radius = rad;
        nl.n = n;
        nl.nb = nb;
        nl.nw = nw;
        nl.boundaries = use_bnd;
        nl.valid = true;
        nl.rebuilds += 1;
    }

    /// Copies the boundary particles into the kernels' layout (walls only
    /// when they or their Ψ changed; tools every sub-step), plus the phantom.
    fn refresh_boundary_soa(&mut self) {
        let nb = self.bnd.pos.len();
        let nw = self.bnd.n_walls;
        let b = &mut self.bsoa;
        let from = if b.gen == self.bnd_gen && b.len() == nb + 1 {
            nw
        } else {
            0
        };
        b.resize(nb + 1);
        for k in from..nb {
            let (p, v) = (self.bnd.pos[k], self.bnd.vel[k]);
            b.a[k] = R4([p.x, p.y, p.z, self.bnd.psi[k]]);
            b.b[k] = R4([v.x, v.y, v.z, 0.0]);
            b.rho[k] = 1.0;
        }
        b.set_phantom(nb);
        b.gen = self.bnd_gen;
    }

    /// Density (eq 3, with the boundary's Ψ) and pressure (eq 5).
    fn density_pass(&mut self) {
        let h = self.h;
        let w0 = kernel::w(0.0, h);
        let rho0 = self.params.rest_density;
        let beta = self.stiffness;
        let gamma = self.params.exponent;
        let clamp = self.params.clamp_negative_pressure;
        let n = self.fluid.len();
        debug_assert_eq!(self.nl.n, n);
        self.refresh_boundary_soa();
        {
            let s = &mut self.fsoa;
            s.resize(n + 1);
            let f = &self.fluid;
            for i in 0..n {
                let p = f.pos[i];
                s.a[i] = R4([p.x, p.y, p.z, f.mass[i]]);
            }
            s.set_phantom(n);
        }
        let kc = KernelConsts::new(h);
        let f = &mut self.fluid;
        let (fs, bs) = (&self.fsoa, &self.bsoa);
        let nbrs = &self.nbrs;
        let simd = self.simd;
        let (density, pressure) = (&mut f.density, &mut f.pressure);
        self.pool.install(|| {
            density
                .par_chunks_mut(CHUNK)
                .zip(pressure.par_chunks_mut(CHUNK))
                .zip(nbrs.par_iter())
                .for_each(|((rho_c, p_c), nc)| {
                    lanes::density_chunk(simd, nc, fs, bs, &kc, w0, rho_c);
                    for li in 0..rho_c.len() {
                        // A particle of vanishing mass alone could have ρ → 0.
                        let rho = rho_c[li].max(1e-6 * rho0);
                        rho_c[li] = rho;
                        let mut p = beta * ((rho / rho0).powf(gamma) - 1.0);
                        if clamp && p < 0.0 {
                            p = 0.0;
                        }
                        p_c[li] = p;
                    }
                });
        });
    }

    /// α of the artificial viscosity between fluid particles this step
    /// (the model's, plus the running transition's extra).
    fn artificial_alpha(&self) -> f64 {
        let mut alpha =
            if self.terms.viscosity && self.params.viscosity_model == ViscosityModel::Artificial {
                self.params.viscosity
            } else {
                0.0
            };
        if self.transition.active {
            alpha += self.transition.extra_viscosity;
        }
        alpha
    }

    /// Accelerations: pressure (eq 4), boundary pressure (mirrored),
    /// viscosity, gravity, compensation; XSPH velocity correction.
    fn force_pass(&mut self, dt: f64) {
        let h = self.h;
        let c = self.sound_speed();
        let g = if self.terms.gravity {
            self.gravity
        } else {
            V3::zeros()
        };
        let visc_on = self.terms.viscosity;
        let model = self.params.viscosity_model;
        let tr = self.transition;
        let alpha = self.artificial_alpha();
        let eps_xsph = if visc_on && model == ViscosityModel::Xsph {
            self.params.viscosity
        } else {
            0.0
        };
        let alpha_b = self.params.boundary_friction;
        let vterm = if tr.active {
            tr.mode.velocity_term()
        } else {
            VelocityTerm::None
        };
        let h2 = h * h;
        let inv_k = 1.0 / self.grad_gain;
        let n = self.fluid.len();
        debug_assert_eq!(self.nl.n, n);
        self.xsph.resize(n, V3::zeros());
        {
            let s = &mut self.fsoa;
            let f = &self.fluid;
            for i in 0..n {
                let (v, ri) = (f.vel[i], f.density[i]);
                s.b[i] = R4([v.x, v.y, v.z, f.pressure[i] / (ri * ri) * inv_k]);
                s.rho[i] = ri;
            }
        }
        let fc = ForceConsts {
            k: KernelConsts::new(h),
            g,
            alpha,
            knu: 2.0 * alpha * h * c,
            eps_xsph,
            e2: eps_xsph * 2.0,
            alpha_b,
            knu_b: alpha_b * h * c,
            eta2: 0.01 * h * h,
        };
        let f = &mut self.fluid;
        let (pos, vel, mass, rho) = (&f.pos, &f.vel, &f.mass, &f.density);
        let (rate, mstart, mtarget) = (&f.mass_rate, &f.mass_start, &f.mass_target);
        let (fs, bs) = (&self.fsoa, &self.bsoa);
        let nbrs = &self.nbrs;
        let simd = self.simd;
        let acc = &mut f.acc;
        let xsph = &mut self.xsph;
        self.pool.install(|| {
            acc.par_chunks_mut(CHUNK)
                .zip(xsph.par_chunks_mut(CHUNK))
                .zip(nbrs.par_iter())
                .for_each(|((a_c, x_c), nc)| {
                    lanes::force_chunk(simd, nc, fs, bs, &fc, a_c, x_c);
                    if vterm == VelocityTerm::None {
                        return;
                    }
                    for li in 0..a_c.len() {
                        let i = nc.start + li;
                        let (pi, vi) = (pos[i], vel[i]);
                        let mut comp = V3::zeros();
                        let mut comp_rate = 0.0;
                        let fr = nc.f_off[li] as usize..nc.f_off[li + 1] as usize;
                        for &j in &nc.f_idx[fr] {
                            let j = j as usize;
                            if j >= n {
                                continue;
                            }
                            let d = pi - pos[j];
                            let r2 = d.norm_squared();
                            if r2 >= h2 {
                                continue;
                            }
                            let r = r2.sqrt();
                            let vij = vi - vel[j];
                            match vterm {
                                VelocityTerm::None => {}
                                VelocityTerm::Unweighted { vanishing } => {
                                    // Growing neighbours always; shrinking ones only in
                                    // the `paper_all` reading (see compensation.rs).
                                    if rate[j] >= 0.0 || vanishing {
                                        let m = mass[j]
                                            .max(PAPER_MASS_FLOOR * mstart[j].max(mtarget[j]));
                                        if m > 0.0 {
                                            let k = 2.0 * rate[j] / m;
                                            comp -= vij * k;
                                            comp_rate += k.abs();
                                        }
                                    }
                                }
                                VelocityTerm::KernelWeighted => {
                                    let k = 2.0 * rate[j] / rho[j] * kernel::w(r, h);
                                    comp -= vij * k;
                                    comp_rate += k.abs();
                                }
                            }
                        }
                        // Explicit stability limit of the velocity compensation:
                        // its rate Σ|k| times dt is kept ≤ 0.5.
                        if comp_rate * dt > 0.5 {
                            comp *= 0.5 / (comp_rate * dt);
                        }
                        a_c[li] += comp;
                    }
                });
        });
    }

    /// Fluid's wrench on each tool: minus the sum of the boundary forces the
    /// tool's particles exert on fluid (same pair terms as `force_pass`).
    /// Adds this sub-step's wrench, weighted by `weight` = sub-step / dt, so
    /// a step's wrench is the mean over its sub-steps (impulse / dt).
    fn wrench_pass(&mut self, weight: f64) {
        if self.tools.is_empty() {
            return;
        }
        let h = self.h;
        let h2 = h * h;
        let c = self.sound_speed();
        let alpha_b = self.params.boundary_friction;
        let eta2 = 0.01 * h * h;
        let nw = self.bnd.n_walls as u32;
        let nb = self.bnd.pos.len() as u32;
        let f = &self.fluid;
        for nc in &self.nbrs {
            for li in 0..nc.b_off.len() - 1 {
                let br = nc.b_off[li] as usize..nc.b_off[li + 1] as usize;
                let i = nc.start + li;
                for &b in &nc.b_idx[br] {
                    if b < nw || b >= nb {
                        continue;
                    }
                    let b = b as usize;
                    let d = f.pos[i] - self.bnd.pos[b];
                    let r2 = d.norm_squared();
                    if r2 >= h2 {
                        continue;
                    }
                    let r = r2.sqrt();
                    if r <= kernel::R_EPS {
                        continue;
                    }
                    let ri = f.density[i];
                    let grad = d * (kernel::dw_dr(r, h) / r);
                    let mut coef =
                        BOUNDARY_PRESSURE_FACTOR * f.pressure[i] / (ri * ri) / self.grad_gain;
                    if alpha_b > 0.0 {
                        let vr = (f.vel[i] - self.bnd.vel[b]).dot(&d);
                        if vr < 0.0 {
                            coef += -(alpha_b * h * c / ri) * vr / (r2 + eta2);
                        }
                    }
                    // Force on fluid i from b: −m_i Ψ_b coef ∇w; on the tool: the opposite.
                    let force_on_tool = grad * (f.mass[i] * self.bnd.psi[b] * coef * weight);
                    let k = self.bnd.owner[b] as usize - 1;
                    let t = &mut self.tools[k];
                    t.wrench.force += force_on_tool;
                    t.wrench.torque +=
                        (self.bnd.pos[b] - t.pose.translation.vector).cross(&force_on_tool);
                }
            }
        }
    }

    /// Symplectic Euler: v += dt·a (+ XSPH), x += dt·v; clamp into the
    /// container; quarantine non-finite particles (restored to their last
    /// finite position, at rest). Returns (quarantined, clamped).
    fn integrate(&mut self, dt: f64) -> (usize, usize) {
        let (lo, hi) = (self.lo, self.hi);
        let walls = self.terms.boundaries;
        let f = &mut self.fluid;
        let xsph = &self.xsph;
        let acc = &f.acc;
        let (pos, vel) = (&mut f.pos, &mut f.vel);
        self.pool.install(|| {
            pos.par_chunks_mut(CHUNK)
                .zip(vel.par_chunks_mut(CHUNK))
                .enumerate()
                .map(|(c, (p_c, v_c))| {
                    let mut q = 0;
                    let mut cl = 0;
                    for li in 0..p_c.len() {
                        let i = c * CHUNK + li;
                        let v = v_c[li] + acc[i] * dt + xsph[i];
                        let mut x = p_c[li] + v * dt;
                        let mut v = v;
                        if !(x.iter().all(|e| e.is_finite()) && v.iter().all(|e| e.is_finite())) {
                            x = p_c[li];
                            v = V3::zeros();
                            q += 1;
                        }
                        if walls {
                            let mut clamped = false;
                            for a in 0..3 {
                                if x[a] < lo[a] {
                                    x[a] = lo[a];
                                    v[a] = v[a].max(0.0);
                                    clamped = true;
                                } else if x[a] > hi[a] {
                                    x[a] = hi[a];
                                    v[a] = v[a].min(0.0);
                                    clamped = true;
                                }
                            }
                            cl += clamped as usize;
                        }
                        p_c[li] = x;
                        v_c[li] = v;
                    }
                    (q, cl)
                })
                .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1))
        })
    }

    fn substep(&mut self, dt: f64, wrench_weight: f64, ph: &mut PhaseTimes) -> (usize, usize) {
        let t = Instant::now();
        if self.terms.boundaries && self.bnd.volumes_h != self.h {
            self.refresh_boundary_volumes();
        }
        self.update_tool_particles(dt);
        let t1 = Instant::now();
        ph.boundaries += (t1 - t).as_secs_f64() * 1e3;
        self.neighbour_search();
        let t2 = Instant::now();
        ph.neighbours += (t2 - t1).as_secs_f64() * 1e3;
        self.density_pass();
        let t3 = Instant::now();
        ph.density += (t3 - t2).as_secs_f64() * 1e3;
        self.force_pass(dt);
        let t4 = Instant::now();
        ph.forces += (t4 - t3).as_secs_f64() * 1e3;
        self.wrench_pass(wrench_weight);
        let t5 = Instant::now();
        ph.boundaries += (t5 - t4).as_secs_f64() * 1e3;
        let r = self.integrate(dt);
        ph.integration += t5.elapsed().as_secs_f64() * 1e3;
        r
    }

    /// Recomputes density, pressure and accelerations for the current
    /// positions (no motion): used at construction and after the adaptation
    /// adds or removes particles. The accelerations feed the next step's
    /// force criterion, which must see the state it will integrate.
    pub fn compute_density_only(&mut self) {
        if self.terms.boundaries && self.bnd.volumes_h != self.h {
            self.refresh_boundary_volumes();
        }
        self.neighbour_search();
        self.density_pass();
        self.force_pass(self.params.dt);
    }
}

/// The density and force loops over padded neighbour lists, LANES pairs at
/// a time with per-lane partial sums (added in a fixed order), written so
/// the compiler vectorises them; compiled twice, for AVX2 (chosen at run
/// time) and for the baseline target. Both builds do the same IEEE
/// operations in the same order (no FMA contraction), so they agree bitwise.
mod lanes {
    use super::{
        ForceConsts, KernelConsts, NbrChunk, Soa, BOUNDARY_PRESSURE_FACTOR, LANES, R4, V3,
    };
    use crate::kernel::R_EPS;

    /// True if this CPU runs the AVX2 build (`ADAPTIVE_SPH_SIMD=0` forbids it).
    pub(super) fn detect() -> bool {
        if std::env::var("ADAPTIVE_SPH_SIMD").is_ok_and(|v| v == "0") {
            return false;
        }
        #[cfg(target_arch = "x86_64")]
        {
            std::is_x86_feature_detected!("avx2")
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            false
        }
    }

    #[inline(always)]
    fn sum(a: [f64; LANES]) -> f64 {
        (a[0] + a[1]) + (a[2] + a[3])
    }

    fn check(nc: &NbrChunk, fs: &Soa, bs: &Soa) {
        // Every list index is below the bounds recorded at the build, so the
        // unchecked loads below stay in bounds.
        assert!(nc.f_bound as usize <= fs.len() && nc.b_bound as usize <= bs.len());
        assert!(nc.start + nc.f_off.len() - 1 <= fs.len());
    }

    // ----- portable build: LANES partial sums ----------------------------

    /// Σ_j m_j w(r_ij) over one padded list.
    ///
    /// # Safety
    /// Every index in `list` is < `s.len()`.
    #[inline(always)]
    unsafe fn kernel_sum(
        list: &[u32],
        s: &Soa,
        k: &KernelConsts,
        xi: f64,
        yi: f64,
        zi: f64,
    ) -> f64 {
        let mut acc = [0.0; LANES];
        for blk in list.chunks_exact(LANES) {
            for l in 0..LANES {
                let j = *blk.get_unchecked(l) as usize;
                let pa = &s.a.get_unchecked(j).0;
                let dx = xi - pa[0];
                let dy = yi - pa[1];
                let dz = zi - pa[2];
                let r = (dx * dx + dy * dy + dz * dz).sqrt();
                let q = (1.0 - r * k.inv_h).max(0.0);
                acc[l] += pa[3] * (k.wc * q * q * q);
            }
        }
        sum(acc)
    }

    /// # Safety
    /// List indices are < `fs.len()` (fluid) and < `bs.len()` (boundary).
    unsafe fn density_scalar(
        nc: &NbrChunk,
        fs: &Soa,
        bs: &Soa,
        k: &KernelConsts,
        w0: f64,
        rho_c: &mut [f64],
    ) {
        for li in 0..rho_c.len() {
            let i = nc.start + li;
            let [xi, yi, zi, mi] = fs.a[i].0;
            let fl = &nc.f_idx[nc.f_off[li] as usize..nc.f_off[li + 1] as usize];
            let bl = &nc.b_idx[nc.b_off[li] as usize..nc.b_off[li + 1] as usize];
            let mut rho = mi * w0 + kernel_sum(fl, fs, k, xi, yi, zi);
            if !bl.is_empty() {
                rho += kernel_sum(bl, bs, k, xi, yi, zi);
            }
            rho_c[li] = rho;
        }
    }

    /// # Safety
    /// As `density_scalar`.
    unsafe fn force_scalar<const VISC: bool, const XS: bool, const BF: bool>(
        nc: &NbrChunk,
        fs: &Soa,
        bs: &Soa,
        c: &ForceConsts,
        a_c: &mut [V3],
        x_c: &mut [V3],
    ) {
        let k = &c.k;
        for li in 0..a_c.len() {
            let i = nc.start + li;
            let [xi, yi, zi, _] = fs.a[i].0;
            let [vxi, vyi, vzi, pri] = fs.b[i].0;
            let ri = fs.rho[i];
            let fl = &nc.f_idx[nc.f_off[li] as usize..nc.f_off[li + 1] as usize];
            let bl = &nc.b_idx[nc.b_off[li] as usize..nc.b_off[li + 1] as usize];
            let (mut ax, mut ay, mut az) = ([0.0; LANES], [0.0; LANES], [0.0; LANES]);
            let (mut ux, mut uy, mut uz) = ([0.0; LANES], [0.0; LANES], [0.0; LANES]);
            for blk in fl.chunks_exact(LANES) {
                for l in 0..LANES {
                    let j = *blk.get_unchecked(l) as usize;
                    let pa = &fs.a.get_unchecked(j).0;
                    let pb = &fs.b.get_unchecked(j).0;
                    let dx = xi - pa[0];
                    let dy = yi - pa[1];
                    let dz = zi - pa[2];
                    let r2 = dx * dx + dy * dy + dz * dz;
                    let r = r2.sqrt();
                    let q = (1.0 - r * k.inv_h).max(0.0);
                    // dw/dr / r (zero for coincident particles)
                    let gs = if r > R_EPS { k.dwc * q * q / r } else { 0.0 };
                    let rj = *fs.rho.get_unchecked(j);
                    let mj = pa[3];
                    let mut coef = pri + pb[3];
                    let vx = vxi - pb[0];
                    let vy = vyi - pb[1];
                    let vz = vzi - pb[2];
                    if VISC {
                        // −ν·min(v·d, 0)/(r² + η²) with ν = 2αhc/(ρi + ρj), one division
                        let vr = vx * dx + vy * dy + vz * dz;
                        coef += -c.knu * vr.min(0.0) / ((ri + rj) * (r2 + c.eta2));
                    }
                    let f = mj * coef;
                    ax[l] -= dx * gs * f;
                    ay[l] -= dy * gs * f;
                    az[l] -= dz * gs * f;
                    if XS {
                        let s = c.e2 * mj / (ri + rj) * (k.wc * q * q * q);
                        ux[l] -= vx * s;
                        uy[l] -= vy * s;
                        uz[l] -= vz * s;
                    }
                }
            }
            let mut a = c.g + V3::new(sum(ax), sum(ay), sum(az));
            if !bl.is_empty() {
                let (mut bx, mut by, mut bz) = ([0.0; LANES], [0.0; LANES], [0.0; LANES]);
                let pbf = BOUNDARY_PRESSURE_FACTOR * pri;
                let nu = c.knu_b / ri;
                for blk in bl.chunks_exact(LANES) {
                    for l in 0..LANES {
                        let b = *blk.get_unchecked(l) as usize;
                        let pa = &bs.a.get_unchecked(b).0;
                        let pb = &bs.b.get_unchecked(b).0;
                        let dx = xi - pa[0];
                        let dy = yi - pa[1];
                        let dz = zi - pa[2];
                        let r2 = dx * dx + dy * dy + dz * dz;
                        let r = r2.sqrt();
                        let q = (1.0 - r * k.inv_h).max(0.0);
                        let gs = if r > R_EPS { k.dwc * q * q / r } else { 0.0 };
                        let mut coef = pbf;
                        if BF {
                            let vr = (vxi - pb[0]) * dx + (vyi - pb[1]) * dy + (vzi - pb[2]) * dz;
                            coef += -nu * vr.min(0.0) / (r2 + c.eta2);
                        }
                        let f = pa[3] * coef;
                        bx[l] -= dx * gs * f;
                        by[l] -= dy * gs * f;
                        bz[l] -= dz * gs * f;
                    }
                }
                a += V3::new(sum(bx), sum(by), sum(bz));
            }
            a_c[li] = a;
            x_c[li] = V3::new(sum(ux), sum(uy), sum(uz));
        }
    }

    // ----- AVX2 build: the same operations, one lane per pair ------------

    #[cfg(target_arch = "x86_64")]
    mod avx2 {
        use super::super::{
            ForceConsts, KernelConsts, NbrChunk, Soa, BOUNDARY_PRESSURE_FACTOR, LANES, R4, V3,
        };
        use crate::kernel::R_EPS;
        use std::arch::x86_64::*;

        /// Lane sum in the portable build's order: (l0 + l1) + (l2 + l3).
        #[inline(always)]
        unsafe fn hsum(v: __m256d) -> f64 {
            let mut a = [0.0; LANES];
            _mm256_storeu_pd(a.as_mut_ptr(), v);
            (a[0] + a[1]) + (a[2] + a[3])
        }

        /// Loads the records of four indices and transposes them into
        /// (field 0, field 1, field 2, field 3), each with one lane per index.
        #[inline(always)]
        unsafe fn load4(recs: *const R4, j: &[u32]) -> [__m256d; 4] {
            let r0 = _mm256_load_pd(recs.add(*j.get_unchecked(0) as usize) as *const f64);
            let r1 = _mm256_load_pd(recs.add(*j.get_unchecked(1) as usize) as *const f64);
            let r2 = _mm256_load_pd(recs.add(*j.get_unchecked(2) as usize) as *const f64);
            let r3 = _mm256_load_pd(recs.add(*j.get_unchecked(3) as usize) as *const f64);
            let t0 = _mm256_unpacklo_pd(r0, r1); // x0 x1 z0 z1
            let t1 = _mm256_unpackhi_pd(r0, r1); // y0 y1 m0 m1
            let t2 = _mm256_unpacklo_pd(r2, r3);
            let t3 = _mm256_unpackhi_pd(r2, r3);
            [
                _mm256_permute2f128_pd::<0x20>(t0, t2),
                _mm256_permute2f128_pd::<0x20>(t1, t3),
                _mm256_permute2f128_pd::<0x31>(t0, t2),
                _mm256_permute2f128_pd::<0x31>(t1, t3),
            ]
        }

        /// `scan_run` with the identity map, four candidates at a time; the
        /// same distance arithmetic, so the same lists.
        ///
        /// # Safety
        /// AVX2 present; `run.end <= rec.len()`.
        #[target_feature(enable = "avx2")]
        pub(in super::super) unsafe fn scan_identity(
            rec: &[R4],
            run: std::ops::Range<usize>,
            q: [f64; 3],
            r2: f64,
            skip: usize,
            out: &mut Vec<u32>,
        ) {
            out.reserve(run.len());
            let base = out.len();
            let dst = out.as_mut_ptr().add(base);
            let mut k = 0usize;
            let (qx, qy, qz) = (
                _mm256_set1_pd(q[0]),
                _mm256_set1_pd(q[1]),
                _mm256_set1_pd(q[2]),
            );
            let r2v = _mm256_set1_pd(r2);
            let mut s = run.start;
            let ptr = rec.as_ptr();
            while s + LANES <= run.end {
                let r0 = _mm256_load_pd(ptr.add(s) as *const f64);
                let r1 = _mm256_load_pd(ptr.add(s + 1) as *const f64);
                let r2_ = _mm256_load_pd(ptr.add(s + 2) as *const f64);
                let r3 = _mm256_load_pd(ptr.add(s + 3) as *const f64);
                let t0 = _mm256_unpacklo_pd(r0, r1);
                let t1 = _mm256_unpackhi_pd(r0, r1);
                let t2 = _mm256_unpacklo_pd(r2_, r3);
                let t3 = _mm256_unpackhi_pd(r2_, r3);
                let x = _mm256_permute2f128_pd::<0x20>(t0, t2);
                let y = _mm256_permute2f128_pd::<0x20>(t1, t3);
                let z = _mm256_permute2f128_pd::<0x31>(t0, t2);
                let dx = _mm256_sub_pd(qx, x);
                let dy = _mm256_sub_pd(qy, y);
                let dz = _mm256_sub_pd(qz, z);
                let d2 = _mm256_add_pd(
                    _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
                    _mm256_mul_pd(dz, dz),
                );
                let mut m = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(d2, r2v)) as u32;
                if skip >= s && skip < s + LANES {
                    m &= !(1u32 << (skip - s));
                }
                for l in 0..LANES {
                    *dst.add(k) = (s + l) as u32;
                    k += ((m >> l) & 1) as usize;
                }
                s += LANES;
            }
            out.set_len(base + k);
            super::super::scan_run(rec, s..run.end, None, q, r2, skip, out);
        }

        #[inline(always)]
        unsafe fn gather(v: *const f64, j: &[u32]) -> __m256d {
            let idx = _mm_loadu_si128(j.as_ptr() as *const __m128i);
            _mm256_i32gather_pd::<8>(v, idx)
        }

        #[inline(always)]
        unsafe fn kernel_sum(
            list: &[u32],
            s: &Soa,
            k: &KernelConsts,
            xi: __m256d,
            yi: __m256d,
            zi: __m256d,
        ) -> f64 {
            let (one, zero) = (_mm256_set1_pd(1.0), _mm256_setzero_pd());
            let (inv_h, wc) = (_mm256_set1_pd(k.inv_h), _mm256_set1_pd(k.wc));
            let mut acc = zero;
            for blk in list.chunks_exact(LANES) {
                let [x, y, z, m] = load4(s.a.as_ptr(), blk);
                let dx = _mm256_sub_pd(xi, x);
                let dy = _mm256_sub_pd(yi, y);
                let dz = _mm256_sub_pd(zi, z);
                let r2 = _mm256_add_pd(
                    _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
                    _mm256_mul_pd(dz, dz),
                );
                let r = _mm256_sqrt_pd(r2);
                let q = _mm256_max_pd(_mm256_sub_pd(one, _mm256_mul_pd(r, inv_h)), zero);
                let w = _mm256_mul_pd(_mm256_mul_pd(_mm256_mul_pd(wc, q), q), q);
                acc = _mm256_add_pd(acc, _mm256_mul_pd(m, w));
            }
            hsum(acc)
        }

        /// # Safety
        /// AVX2 present; list indices in bounds (see `check`).
        #[target_feature(enable = "avx2")]
        pub(in super::super) unsafe fn density(
            nc: &NbrChunk,
            fs: &Soa,
            bs: &Soa,
            k: &KernelConsts,
            w0: f64,
            rho_c: &mut [f64],
        ) {
            for li in 0..rho_c.len() {
                let i = nc.start + li;
                let [xi, yi, zi, mi] = fs.a[i].0;
                let (x, y, z) = (_mm256_set1_pd(xi), _mm256_set1_pd(yi), _mm256_set1_pd(zi));
                let fl = &nc.f_idx[nc.f_off[li] as usize..nc.f_off[li + 1] as usize];
                let bl = &nc.b_idx[nc.b_off[li] as usize..nc.b_off[li + 1] as usize];
                let mut rho = mi * w0 + kernel_sum(fl, fs, k, x, y, z);
                if !bl.is_empty() {
                    rho += kernel_sum(bl, bs, k, x, y, z);
                }
                rho_c[li] = rho;
            }
        }

        /// # Safety
        /// AVX2 present; list indices in bounds (see `check`).
        #[target_feature(enable = "avx2")]
        pub(in super::super) unsafe fn force<const VISC: bool, const XS: bool, const BF: bool>(
            nc: &NbrChunk,
            fs: &Soa,
            bs: &Soa,
            c: &ForceConsts,
            a_c: &mut [V3],
            x_c: &mut [V3],
        ) {
            let k = &c.k;
            let (one, zero) = (_mm256_set1_pd(1.0), _mm256_setzero_pd());
            let (inv_h, wc, dwc) = (
                _mm256_set1_pd(k.inv_h),
                _mm256_set1_pd(k.wc),
                _mm256_set1_pd(k.dwc),
            );
            let reps = _mm256_set1_pd(R_EPS);
            let (knu, eta2, e2) = (
                _mm256_set1_pd(c.knu),
                _mm256_set1_pd(c.eta2),
                _mm256_set1_pd(c.e2),
            );
            let sign = _mm256_set1_pd(-0.0);
            for li in 0..a_c.len() {
                let i = nc.start + li;
                let [xi, yi, zi, _] = fs.a[i].0;
                let [vxi, vyi, vzi, pri] = fs.b[i].0;
                let ri = fs.rho[i];
                let (xiv, yiv, ziv) = (_mm256_set1_pd(xi), _mm256_set1_pd(yi), _mm256_set1_pd(zi));
                let (vxiv, vyiv, vziv) = (
                    _mm256_set1_pd(vxi),
                    _mm256_set1_pd(vyi),
                    _mm256_set1_pd(vzi),
                );
                let (riv, priv_) = (_mm256_set1_pd(ri), _mm256_set1_pd(pri));
                let fl = &nc.f_idx[nc.f_off[li] as usize..nc.f_off[li + 1] as usize];
                let bl = &nc.b_idx[nc.b_off[li] as usize..nc.b_off[li + 1] as usize];
                let (mut ax, mut ay, mut az) = (zero, zero, zero);
                let (mut ux, mut uy, mut uz) = (zero, zero, zero);
                for blk in fl.chunks_exact(LANES) {
                    let [x, y, z, mj] = load4(fs.a.as_ptr(), blk);
                    let [vx, vy, vz, ptj] = load4(fs.b.as_ptr(), blk);
                    let dx = _mm256_sub_pd(xiv, x);
                    let dy = _mm256_sub_pd(yiv, y);
                    let dz = _mm256_sub_pd(ziv, z);
                    let r2 = _mm256_add_pd(
                        _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
                        _mm256_mul_pd(dz, dz),
                    );
                    let r = _mm256_sqrt_pd(r2);
                    let q = _mm256_max_pd(_mm256_sub_pd(one, _mm256_mul_pd(r, inv_h)), zero);
                    let gs = _mm256_div_pd(_mm256_mul_pd(_mm256_mul_pd(dwc, q), q), r);
                    let gs = _mm256_and_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(r, reps), gs);
                    let mut coef = _mm256_add_pd(priv_, ptj);
                    let vx = _mm256_sub_pd(vxiv, vx);
                    let vy = _mm256_sub_pd(vyiv, vy);
                    let vz = _mm256_sub_pd(vziv, vz);
                    let mut rirj = zero;
                    if VISC || XS {
                        rirj = _mm256_add_pd(riv, gather(fs.rho.as_ptr(), blk));
                    }
                    if VISC {
                        let vr = _mm256_add_pd(
                            _mm256_add_pd(_mm256_mul_pd(vx, dx), _mm256_mul_pd(vy, dy)),
                            _mm256_mul_pd(vz, dz),
                        );
                        let den = _mm256_mul_pd(rirj, _mm256_add_pd(r2, eta2));
                        let t = _mm256_div_pd(
                            _mm256_mul_pd(_mm256_xor_pd(knu, sign), _mm256_min_pd(vr, zero)),
                            den,
                        );
                        coef = _mm256_add_pd(coef, t);
                    }
                    let f = _mm256_mul_pd(mj, coef);
                    ax = _mm256_sub_pd(ax, _mm256_mul_pd(_mm256_mul_pd(dx, gs), f));
                    ay = _mm256_sub_pd(ay, _mm256_mul_pd(_mm256_mul_pd(dy, gs), f));
                    az = _mm256_sub_pd(az, _mm256_mul_pd(_mm256_mul_pd(dz, gs), f));
                    if XS {
                        let w = _mm256_mul_pd(_mm256_mul_pd(_mm256_mul_pd(wc, q), q), q);
                        let s = _mm256_mul_pd(_mm256_div_pd(_mm256_mul_pd(e2, mj), rirj), w);
                        ux = _mm256_sub_pd(ux, _mm256_mul_pd(vx, s));
                        uy = _mm256_sub_pd(uy, _mm256_mul_pd(vy, s));
                        uz = _mm256_sub_pd(uz, _mm256_mul_pd(vz, s));
                    }
                }
                let mut a = c.g + V3::new(hsum(ax), hsum(ay), hsum(az));
                if !bl.is_empty() {
                    let (mut bx, mut by, mut bz) = (zero, zero, zero);
                    let pbf = _mm256_set1_pd(BOUNDARY_PRESSURE_FACTOR * pri);
                    let nu = _mm256_set1_pd(c.knu_b / ri);
                    for blk in bl.chunks_exact(LANES) {
                        let [x, y, z, psi] = load4(bs.a.as_ptr(), blk);
                        let dx = _mm256_sub_pd(xiv, x);
                        let dy = _mm256_sub_pd(yiv, y);
                        let dz = _mm256_sub_pd(ziv, z);
                        let r2 = _mm256_add_pd(
                            _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
                            _mm256_mul_pd(dz, dz),
                        );
                        let r = _mm256_sqrt_pd(r2);
                        let q = _mm256_max_pd(_mm256_sub_pd(one, _mm256_mul_pd(r, inv_h)), zero);
                        let gs = _mm256_div_pd(_mm256_mul_pd(_mm256_mul_pd(dwc, q), q), r);
                        let gs = _mm256_and_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(r, reps), gs);
                        let mut coef = pbf;
                        if BF {
                            let [bvx, bvy, bvz, _] = load4(bs.b.as_ptr(), blk);
                            let vr = _mm256_add_pd(
                                _mm256_add_pd(
                                    _mm256_mul_pd(_mm256_sub_pd(vxiv, bvx), dx),
                                    _mm256_mul_pd(_mm256_sub_pd(vyiv, bvy), dy),
                                ),
                                _mm256_mul_pd(_mm256_sub_pd(vziv, bvz), dz),
                            );
                            let t = _mm256_div_pd(
                                _mm256_mul_pd(_mm256_xor_pd(nu, sign), _mm256_min_pd(vr, zero)),
                                _mm256_add_pd(r2, eta2),
                            );
                            coef = _mm256_add_pd(coef, t);
                        }
                        let f = _mm256_mul_pd(psi, coef);
                        bx = _mm256_sub_pd(bx, _mm256_mul_pd(_mm256_mul_pd(dx, gs), f));
                        by = _mm256_sub_pd(by, _mm256_mul_pd(_mm256_mul_pd(dy, gs), f));
                        bz = _mm256_sub_pd(bz, _mm256_mul_pd(_mm256_mul_pd(dz, gs), f));
                    }
                    a += V3::new(hsum(bx), hsum(by), hsum(bz));
                }
                a_c[li] = a;
                x_c[li] = V3::new(hsum(ux), hsum(uy), hsum(uz));
            }
        }
    }

    /// `scan_run` over slots that are indices (the fluid in cell order).
    pub(super) fn scan_identity(
        simd: bool,
        rec: &[R4],
        run: std::ops::Range<usize>,
        q: [f64; 3],
        r2: f64,
        skip: usize,
        out: &mut Vec<u32>,
    ) {
        assert!(run.end <= rec.len());
        #[cfg(target_arch = "x86_64")]
        if simd {
            // SAFETY: AVX2 detected at run time; run within rec (checked).
            return unsafe { avx2::scan_identity(rec, run, q, r2, skip, out) };
        }
        let _ = simd;
        super::scan_run(rec, run, None, q, r2, skip, out)
    }

    /// Summed density of one chunk (before the floor and the EOS).
    pub(super) fn density_chunk(
        simd: bool,
        nc: &NbrChunk,
        fs: &Soa,
        bs: &Soa,
        k: &KernelConsts,
        w0: f64,
        rho_c: &mut [f64],
    ) {
        check(nc, fs, bs);
        #[cfg(target_arch = "x86_64")]
        if simd {
            // SAFETY: AVX2 was detected at run time; indices checked above.
            return unsafe { avx2::density(nc, fs, bs, k, w0, rho_c) };
        }
        let _ = simd;
        // SAFETY: indices checked above.
        unsafe { density_scalar(nc, fs, bs, k, w0, rho_c) }
    }

    fn force_one<const VISC: bool, const XS: bool, const BF: bool>(
        simd: bool,
        nc: &NbrChunk,
        fs: &Soa,
        bs: &Soa,
        c: &ForceConsts,
        a_c: &mut [V3],
        x_c: &mut [V3],
    ) {
        check(nc, fs, bs);
        #[cfg(target_arch = "x86_64")]
        if simd {
            // SAFETY: AVX2 was detected at run time; indices checked above.
            return unsafe { avx2::force::<VISC, XS, BF>(nc, fs, bs, c, a_c, x_c) };
        }
        let _ = simd;
        // SAFETY: indices checked above.
        unsafe { force_scalar::<VISC, XS, BF>(nc, fs, bs, c, a_c, x_c) }
    }

    /// Accelerations (without the compensation terms) and the XSPH
    /// correction of one chunk.
    pub(super) fn force_chunk(
        simd: bool,
        nc: &NbrChunk,
        fs: &Soa,
        bs: &Soa,
        c: &ForceConsts,
        a_c: &mut [V3],
        x_c: &mut [V3],
    ) {
        match (c.alpha > 0.0, c.eps_xsph > 0.0, c.alpha_b > 0.0) {
            (false, false, false) => {
                force_one::<false, false, false>(simd, nc, fs, bs, c, a_c, x_c)
            }
            (false, false, true) => force_one::<false, false, true>(simd, nc, fs, bs, c, a_c, x_c),
            (false, true, false) => force_one::<false, true, false>(simd, nc, fs, bs, c, a_c, x_c),
            (false, true, true) => force_one::<false, true, true>(simd, nc, fs, bs, c, a_c, x_c),
            (true, false, false) => force_one::<true, false, false>(simd, nc, fs, bs, c, a_c, x_c),
            (true, false, true) => force_one::<true, false, true>(simd, nc, fs, bs, c, a_c, x_c),
            (true, true, false) => force_one::<true, true, false>(simd, nc, fs, bs, c, a_c, x_c),
            (true, true, true) => force_one::<true, true, true>(simd, nc, fs, bs, c, a_c, x_c),
        }
    }
}

/// Hooks for tests that must put the solver in states no valid input
/// produces (a non-finite velocity, to exercise the quarantine).
#[doc(hidden)]
pub mod testing {
    use super::Solver;

    /// Sets every component of particle `i`'s velocity to `v`.
    pub fn poison_velocity(s: &mut Solver, i: usize, v: f64) {
        s.fluid.vel[i] = nalgebra::Vector3::repeat(v);
    }

    /// Moves every fluid particle to `place(id)` (any point, even on top of
    /// another particle), at rest, and recomputes density and pressure.
    pub fn place_particles(s: &mut Solver, place: impl Fn(u32) -> nalgebra::Vector3<f64>) {
        let f = &mut s.fluid;
        for i in 0..f.len() {
            f.pos[i] = place(f.id[i]);
            f.vel[i] = nalgebra::Vector3::zeros();
            f.acc[i] = nalgebra::Vector3::zeros();
        }
        s.nl.valid = false;
        s.compute_density_only();
    }
}
