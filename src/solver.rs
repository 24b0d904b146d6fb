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

/// Fixed slices the report's sums are split into (thread-count independent).
const REPORT_PARTS: usize = 64;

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
    /// Density from the last step [kg/m³].
    pub density: Vec<f64>,
    /// Pressure from the last step [Pa].
    pub pressure: Vec<f64>,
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
        self.density.push(0.0);
        self.pressure.push(0.0);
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
        f(&mut self.density, keep);
        f(&mut self.pressure, keep);
        f(&mut self.id, keep);
    }

    /// Drops spare capacity (the pushes of construction leave up to half).
    fn shrink_to_fit(&mut self) {
        self.pos.shrink_to_fit();
        self.vel.shrink_to_fit();
        self.mass.shrink_to_fit();
        self.mass_start.shrink_to_fit();
        self.mass_target.shrink_to_fit();
        self.density.shrink_to_fit();
        self.pressure.shrink_to_fit();
        self.id.shrink_to_fit();
    }

    /// All of particle i's fields.
    #[inline]
    fn get(&self, i: usize) -> ParticleRow {
        ParticleRow {
            pos: self.pos[i],
            vel: self.vel[i],
            mass: self.mass[i],
            mass_start: self.mass_start[i],
            mass_target: self.mass_target[i],
            density: self.density[i],
            pressure: self.pressure[i],
            id: self.id[i],
        }
    }

    #[inline]
    fn set(&mut self, i: usize, r: ParticleRow) {
        self.pos[i] = r.pos;
        self.vel[i] = r.vel;
        self.mass[i] = r.mass;
        self.mass_start[i] = r.mass_start;
        self.mass_target[i] = r.mass_target;
        self.density[i] = r.density;
        self.pressure[i] = r.pressure;
        self.id[i] = r.id;
    }

    /// Reorders the particles so that new particle i is old particle
    /// `order[i]` (a permutation of 0..len), in place: each cycle of the
    /// permutation is followed once, with one particle held aside, so no
    /// array is copied. `order` is overwritten (entries become u32::MAX as
    /// they are done).
    fn permute_in_place(&mut self, order: &mut [u32]) {
        const DONE: u32 = u32::MAX;
        assert_eq!(order.len(), self.len());
        for i in 0..order.len() {
            let first = order[i];
            if first == DONE {
                continue;
            }
            if first as usize == i {
                order[i] = DONE;
                continue;
            }
            let held = self.get(i);
            let mut j = i;
            loop {
                let k = order[j] as usize;
                order[j] = DONE;
                if k == i {
                    self.set(j, held);
                    break;
                }
                let r = self.get(k);
                self.set(j, r);
                j = k;
            }
        }
    }
}

/// One particle's fields, while `FluidParticles::permute_in_place` moves it.
#[derive(Clone, Copy)]
struct ParticleRow {
    pos: V3,
    vel: V3,
    mass: f64,
    mass_start: f64,
    mass_target: f64,
    density: f64,
    pressure: f64,
    id: u32,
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

/// Lanes of the neighbour loops: lists are read LANES entries at a time,
/// and in a row's last, partial block the extra lanes get zero mass, so
/// their terms are exactly 0 (`pair_list`).
use lanes::LANES;

/// Verlet skin as a fraction of h: lists hold pairs closer than h·(1 + SKIN)
/// and are reused until a particle may have moved (or h grown) into the skin.
const SKIN: f64 = 0.2;

/// Cells scanned on each side in the list build (cells of R / REACH):
/// reach 2 (125 cells of R/2) measured no faster than 27 cells of R here.
const REACH: usize = 1;

/// Coordinate of the phantom neighbour [m].
const PHANTOM_POS: f64 = 1e30;

/// Neighbour lists of one chunk of fluid particles (CSR, 16-bit where the
/// chunk's indices allow: `pair_list`).
#[derive(Debug, Clone, Default)]
struct NbrChunk {
    start: usize,
    /// Fluid neighbours.
    f: PairList,
    /// Boundary neighbours (walls in wall-record order, then tools).
    b: PairList,
}

/// One worker's 32-bit lists of the chunk it is building, before they are
/// stored compactly: (fluid indices, fluid ends, boundary indices,
/// boundary ends). Kept per thread, so a build allocates only while they
/// grow to the largest chunk's size.
#[derive(Default)]
struct BuildScratch {
    f: Vec<u32>,
    f_end: Vec<u32>,
    b: Vec<u32>,
    b_end: Vec<u32>,
}

thread_local! {
    static BUILD_SCRATCH: std::cell::RefCell<BuildScratch> = std::cell::RefCell::default();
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
    /// Largest coordinate magnitude in the grids [m] (bounds the f32
    /// rounding of `pos32`).
    extent: f64,
    /// Tool particle positions at the build.
    ref_tool: Vec<V3>,
    /// Fluid positions at the build (cell order) and wall positions
    /// (wall-grid order) in f32, for the candidate scan and the validity
    /// test.
    pos32: lanes::Pos32,
    wall32: lanes::Pos32,
    /// Cell size the fluid and wall grids were shaped for.
    grid_cell: f64,
    wall_cell: f64,
    rebuilds: u64,
}

/// Appends to `out`, in slot order, the tool particles of the tool grid's
/// slots `run` (boundary index = `sorted[slot] + off`) closer than √r2 to
/// `q`. Branch-free: every candidate is written and the length only
/// advances for the accepted ones. (Fluid and walls are scanned in f32 by
/// `lanes::scan32`; tools are few and keep this scalar scan.)
#[inline(always)]
fn scan_tools(
    rec: &[R4],
    run: std::ops::Range<usize>,
    sorted: &[u32],
    off: u32,
    q: [f64; 3],
    r2: f64,
    out: &mut Vec<u32>,
) {
    lanes::reserve_list(out, run.len() + LANES);
    let base = out.len();
    let dst = out.spare_capacity_mut();
    let mut k = 0;
    for s in run {
        let j = (sorted[s] + off) as usize;
        let p = &rec[j].0;
        let (dx, dy, dz) = (q[0] - p[0], q[1] - p[1], q[2] - p[2]);
        let d2 = dx * dx + dy * dy + dz * dz;
        dst[k].write(j as u32);
        k += (d2 < r2) as usize;
    }
    // SAFETY: the first k spare slots were written above.
    unsafe { out.set_len(base + k) };
}

/// The (at most 3² with REACH 1) rows of cells around a point, as slot ranges.
#[derive(Default)]
struct Rows {
    r: [(usize, usize); (2 * REACH + 1) * (2 * REACH + 1)],
    n: usize,
}

impl Rows {
    #[inline(always)]
    fn push(&mut self, a: usize, b: usize) {
        self.r[self.n] = (a, b);
        self.n += 1;
    }
    fn get(&self) -> &[(usize, usize)] {
        &self.r[..self.n]
    }
}

/// Four f64 on a 32-byte boundary: one particle's record in the kernels.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C, align(32))]
struct R4([f64; 4]);

/// Particle data in the layout of the neighbour kernels, with one phantom
/// entry at the end: `a` = (x, y, z, m), `b` = (vx, vy, vz, P/ρ²/K) for
/// fluid, (vx, vy, vz, 0) for boundary, where m is the mass or Ψ. (The
/// kernels read the fluid's ρ from `FluidParticles::density`. No list
/// entry points at the phantom any more: the lanes past a row's end read
/// real records with their mass set to 0, `Lanes::load8`.)
#[derive(Debug, Clone, Default)]
struct Soa {
    a: Vec<R4>,
    b: Vec<R4>,
    /// Boundary generation the wall part was copied at.
    gen: u64,
}

impl Soa {
    /// Fluid records: `a` and `b`.
    fn resize(&mut self, len: usize) {
        self.a.resize(len, R4::default());
        self.b.resize(len, R4::default());
    }
    /// Boundary records: `a`, and `b` only if `with_b` (the kernels read
    /// boundary velocities only for boundary friction).
    fn resize_boundary(&mut self, len: usize, with_b: bool) {
        self.a.resize(len, R4::default());
        if with_b {
            self.b.resize(len, R4::default());
        } else {
            self.b = Vec::new();
        }
    }
    /// Records addressable by list indices (`a`; `b` is checked where it
    /// is read).
    fn len(&self) -> usize {
        self.a.len()
    }
    fn set_phantom(&mut self, k: usize) {
        self.a[k] = R4([PHANTOM_POS, PHANTOM_POS, PHANTOM_POS, 0.0]);
        if let Some(b) = self.b.get_mut(k) {
            *b = R4([0.0; 4]);
        }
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
    /// Velocities of the tool particles (boundary index − n_walls); the
    /// container's walls are at rest.
    vel: Vec<V3>,
    /// Pseudo-mass Ψ_b = ρ0 V_b of the tool particles (boundary index −
    /// n_walls) [kg]. A wall's Ψ is `wall_rho0 · wall_volumes[b]`, computed
    /// where its kernel record is written.
    psi: Vec<f64>,
    /// ρ0·κ of the last Ψ refresh [kg/m³].
    wall_rho0: f64,
    /// Tool of each tool particle (boundary index − n_walls).
    owner: Vec<u16>,
    n_walls: usize,
    wall_volumes: Vec<f64>,
    /// Wall pairs for the volumes while a transition changes h.
    wall_pairs: boundary::StaticVolumes,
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
    comp_k: Vec<f64>,
    time: f64,
    steps: u64,
    quarantined_total: u64,
    pub(crate) transition: TransitionTerms,
    pool: std::sync::Arc<rayon::ThreadPool>,
    /// Pools of other sizes kept by `use_threads`.
    spare_pools: Vec<std::sync::Arc<rayon::ThreadPool>>,
    next_id: u32,
}

/// What one chunk of the force pass reports.
#[derive(Debug, Clone, Copy, Default)]
struct ForceChunk {
    /// Largest finite |a|² [m²/s⁴].
    a2max: f64,
    quarantined: usize,
    clamped: usize,
}

impl ForceChunk {
    /// A count and a maximum: any reduction order gives the same result.
    fn merge(a: ForceChunk, b: ForceChunk) -> ForceChunk {
        ForceChunk {
            a2max: a.a2max.max(b.a2max),
            quarantined: a.quarantined + b.quarantined,
            clamped: a.clamped + b.clamped,
        }
    }
}

thread_local! {
    /// One worker's accelerations and XSPH corrections of the chunk it is
    /// integrating (CHUNK entries each, allocated once per thread).
    static FORCE_SCRATCH: std::cell::RefCell<(Vec<V3>, Vec<V3>)> = std::cell::RefCell::default();
}

/// The kernel-weighted reading of the velocity compensation (eq 14 with
/// w(r, h); the unweighted one runs in the force loop,
/// `lanes::force_chunk`), added to the chunk's accelerations `a_c`.
/// Positions and velocities come from the kernel records (the particles of
/// chunks already integrated have moved). `masses` = (m_start, m_target,
/// ramp rate): ṁ_j = rate·(m_target − m_start).
fn kernel_weighted_compensation(
    nc: &NbrChunk,
    fs: &Soa,
    rho: &[f64],
    masses: (&[f64], &[f64], f64),
    h: f64,
    dt: f64,
    a_c: &mut [V3],
) {
    let (m_start, m_target, ramp) = masses;
    let n = rho.len();
    let h2 = h * h;
    let xyz = |r: &R4| V3::new(r.0[0], r.0[1], r.0[2]);
    for (li, a) in a_c.iter_mut().enumerate() {
        let i = nc.start + li;
        let (pi, vi) = (xyz(&fs.a[i]), xyz(&fs.b[i]));
        let mut comp = V3::zeros();
        let mut comp_rate = 0.0;
        nc.f.for_each(li, |j| {
            let j = j as usize;
            if j >= n {
                return;
            }
            let d = pi - xyz(&fs.a[j]);
            let r2 = d.norm_squared();
            if r2 >= h2 {
                return;
            }
            let r = r2.sqrt();
            let vij = vi - xyz(&fs.b[j]);
            let mdot = ramp * (m_target[j] - m_start[j]);
            let k = 2.0 * mdot / rho[j] * kernel::w(r, h);
            comp -= vij * k;
            comp_rate += k.abs();
        });
        // Explicit stability limit of the velocity compensation: its rate
        // Σ|k| times dt is kept ≤ 0.5.
        if comp_rate * dt > 0.5 {
            comp *= 0.5 / (comp_rate * dt);
        }
        *a += comp;
    }
}

fn build_pool(threads: usize) -> std::sync::Arc<rayon::ThreadPool> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if threads > 0 {
        b = b.num_threads(threads);
    }
    std::sync::Arc::new(
        b.thread_name(|i| format!("sph-worker-{i}"))
            .build()
            .expect("thread pool"),
    )
}

impl Solver {
    /// Heap memory the solver holds, by owner [bytes] (capacities, so
    /// spare room counts): what `sph bench` reports beside the peak RSS.
    pub fn heap_bytes(&self) -> Vec<(&'static str, usize)> {
        fn b<T>(v: &Vec<T>) -> usize {
            v.capacity() * std::mem::size_of::<T>()
        }
        let f = &self.fluid;
        let fluid = b(&f.pos)
            + b(&f.vel)
            + b(&f.mass)
            + b(&f.mass_start)
            + b(&f.mass_target)
            + b(&f.density)
            + b(&f.pressure)
            + b(&f.id);
        let kernel_records = b(&self.fsoa.a) + b(&self.fsoa.b);
        let lists: usize = self
            .nbrs
            .iter()
            .map(|c| c.f.heap_bytes() + c.b.heap_bytes())
            .sum();
        let nl = &self.nl;
        let scan_copies = 12 * (nl.pos32.len() + nl.wall32.len()) + b(&nl.ref_tool);
        let bd = &self.bnd;
        let boundary = b(&bd.pos)
            + b(&bd.vel)
            + b(&bd.psi)
            + b(&bd.owner)
            + b(&bd.wall_volumes)
            + bd.wall_pairs.heap_bytes()
            + b(&self.bsoa.a)
            + b(&self.bsoa.b);
        let grids = self.grid.heap_bytes() + bd.wall_grid.heap_bytes() + bd.tool_grid.heap_bytes();
        vec![
            ("fluid_state", fluid),
            ("kernel_records", kernel_records),
            ("neighbour_lists", lists),
            ("scan_copies", scan_copies),
            ("boundary", boundary),
            ("grids", grids),
        ]
    }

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
            isa: Isa::detect(),
            wide_lists: false,
            amax: 0.0,
            disp_hint: None,
            records_fresh: false,
            comp_k: Vec::new(),
            time: 0.0,
            steps: 0,
            quarantined_total: 0,
            transition: TransitionTerms::default(),
            pool: build_pool(p.threads),
            spare_pools: Vec::new(),
            next_id,
        };
        s.refresh_boundary_volumes();
        s.update_tool_particles(0.0);
        s.compute_density_only();
        s.fluid.shrink_to_fit();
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
    /// The solver's worker pool. A caller that steps the solver many times
    /// can run its whole loop inside `pool().install(..)`: the solver's own
    /// parallel sections then start on a worker directly instead of handing
    /// each one over from the calling thread (with one thread, no hand-over
    /// at all). The pool is replaced when `threads` changes.
    pub fn pool(&self) -> std::sync::Arc<rayon::ThreadPool> {
        self.pool.clone()
    }

    /// Runs the next steps on a pool of `n` threads (≥ 1) without changing
    /// the `threads` parameter: the adaptation's thread choice. Pools are
    /// kept, so switching back and forth builds each once. The results are
    /// bitwise the same for any thread count.
    pub fn use_threads(&mut self, n: usize) {
        let n = n.max(1);
        if self.pool.current_num_threads() == n {
            return;
        }
        let pos = self
            .spare_pools
            .iter()
            .position(|p| p.current_num_threads() == n);
        let next = match pos {
            Some(i) => self.spare_pools.swap_remove(i),
            None => build_pool(n),
        };
        let prev = std::mem::replace(&mut self.pool, next);
        self.spare_pools.push(prev);
    }
    /// Entries of the current neighbour lists: (fluid–fluid, fluid–boundary)
    /// pairs as listed (within h·(1 + skin), each fluid–fluid pair once per
    /// particle). What a step's pair loops walk through.
    pub fn neighbour_pairs(&self) -> (usize, usize) {
        self.nbrs
            .iter()
            .fold((0, 0), |(f, b), c| (f + c.f.entries(), b + c.b.entries()))
    }

    /// Largest |a| of the last force pass (finite accelerations only; a
    /// particle with a non-finite one is quarantined) [m/s²].
    pub fn max_acceleration(&self) -> f64 {
        self.amax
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
            self.spare_pools.clear();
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
        self.bnd_gen += 1;
        self.bnd.wall_rho0 = rho0;
        let mut k = 0;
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
        let (bnd, tools) = (&mut self.bnd, &mut self.tools);
        let cached = self.transition.active;
        self.pool.install(|| {
            // While a transition runs, h changes at every step: the walls'
            // pairs are kept. Otherwise (the start, the end of a transition)
            // the grid sum, and the pairs are freed.
            if cached {
                bnd.wall_pairs
                    .volumes(&bnd.pos[..nw], h, &mut bnd.wall_volumes);
            } else {
                bnd.wall_pairs.clear();
                boundary::akinci_volumes(&bnd.pos[..nw], h, &mut bnd.wall_volumes);
            }
            for t in tools.iter_mut() {
                let mut v = std::mem::take(&mut t.volumes);
                boundary::akinci_volumes(&t.local_points, h, &mut v);
                t.volumes = v;
            }
        });
        let nt: usize = self.tools.iter().map(|t| t.local_points.len()).sum();
        self.bnd.psi.resize(nt, 0.0);
        self.bnd.pos.truncate(nw);
        self.bnd.vel.clear();
        self.bnd.owner.clear();
        for (k, t) in self.tools.iter().enumerate() {
            for p in &t.local_points {
                self.bnd
                    .pos
                    .push(t.pose.rotation * p + t.pose.translation.vector);
                self.bnd.vel.push(V3::zeros());
                self.bnd.owner.push(k as u16);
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
                self.bnd.vel[k - nw] = t.velocity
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

    fn step_on_pool(&mut self) -> Result<StepReport, StepError> {
        let t0 = Instant::now();
        let (pre, vmax, amax) = self.quarantine_state();
        let cfl = self.cfl_for_speed(vmax);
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
    /// The same pass measures the fluid's largest displacement from the
    /// lists' build positions, which the first sub-step's list validity test
    /// then uses instead of a pass of its own (`disp_hint`).
    /// Returns (particles fixed, max fluid speed, max acceleration magnitude
    /// of the last force pass).
    fn quarantine_state(&mut self) -> (usize, f64, f64) {
        let mid = (self.lo + self.hi) * 0.5;
        let f = &mut self.fluid;
        let (pos, vel, mass) = (&mut f.pos, &mut f.vel, &f.mass);
        let n_all = pos.len();
        let refp = &self.nl.pos32;
        let with_disp = refp.len() == n_all;
        // NaN → infinite: rebuild.
        let nan_inf = |d2: f64| if d2.is_nan() { f64::INFINITY } else { d2 };
        // One chunk: (fixed, max |v|², max displacement²), a count and
        // maxima, so any reduction order gives the same result; and the
        // kernels' position records (x, y, z, m) if `r_c` is given.
        let body = |c: usize, p_c: &mut [V3], v_c: &mut [V3], r_c: Option<&mut [R4]>| {
            let (mut n, mut v2m, mut d2m) = (0usize, 0.0f64, 0.0f64);
            for (k, (p, v)) in p_c.iter_mut().zip(v_c.iter_mut()).enumerate() {
                let mut bad = false;
                if !v.iter().all(|x| x.is_finite()) {
                    *v = V3::zeros();
                    bad = true;
                }
                for a in 0..3 {
                    if !p[a].is_finite() {
                        p[a] = mid[a];
                        bad = true;
                    }
                }
                n += bad as usize;
                v2m = v2m.max(v.norm_squared());
                if with_disp {
                    let [x, y, z] = refp.get(c * CHUNK + k);
                    let d = *p - V3::new(x as f64, y as f64, z as f64);
                    d2m = d2m.max(nan_inf(d.norm_squared()));
                }
            }
            if let Some(r_c) = r_c {
                let m_c = &mass[c * CHUNK..c * CHUNK + p_c.len()];
                for ((r, p), m) in r_c.iter_mut().zip(p_c.iter()).zip(m_c) {
                    *r = R4([p.x, p.y, p.z, *m]);
                }
            }
            (n, v2m, d2m)
        };
        let max3 =
            |x: (usize, f64, f64), y: (usize, f64, f64)| (x.0 + y.0, x.1.max(y.1), x.2.max(y.2));
        // The records are written here when they are sized for these
        // particles; the density pass then skips its own pass over them.
        let with_recs = n_all > 0 && self.fsoa.a.len() == n_all + 1;
        let recs = &mut self.fsoa.a;
        let (n, v2, d2) = self.pool.install(|| {
            let pv = pos
                .par_chunks_mut(CHUNK)
                .zip(vel.par_chunks_mut(CHUNK))
                .enumerate();
            if with_recs {
                pv.zip(recs[..n_all].par_chunks_mut(CHUNK))
                    .map(|((c, (p_c, v_c)), r_c)| body(c, p_c, v_c, Some(r_c)))
                    .reduce(|| (0, 0.0, 0.0), max3)
            } else {
                pv.map(|(c, (p_c, v_c))| body(c, p_c, v_c, None))
                    .reduce(|| (0, 0.0, 0.0), max3)
            }
        });
        self.disp_hint = with_disp.then_some(d2);
        self.records_fresh = with_recs;
        (n, v2.sqrt(), self.amax)
    }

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
            h: self.h,
            stiffness: self.stiffness,
            phases: PhaseTimes::default(),
        }
    }

    /// Makes the neighbour lists valid for the current state: reuses them
    /// (Verlet lists with a skin) unless a particle may have come within h
    /// of one not in its list, the particle set or h outgrew the lists.
    fn neighbour_search(&mut self) {
        let hint = self.disp_hint.take();
        if !self.lists_valid(hint) {
            self.rebuild_lists();
        }
    }

    /// True if the lists built at radius R still hold every pair closer than
    /// the current h: h + 2·max fluid displacement < R (fluid–fluid and
    /// fluid–wall), h + max fluid + max tool displacement < R (fluid–tool).
    /// `hint`: the largest squared fluid displacement, if already measured
    /// for the current positions (by `quarantine_state`).
    fn lists_valid(&self, hint: Option<f64>) -> bool {
        let nl = &self.nl;
        let n = self.fluid.len();
        if !nl.valid
            || nl.n != n
            || nl.boundaries != self.terms.boundaries
            || nl.nb != self.bnd.pos.len()
            || nl.nw != self.bnd.n_walls
            || nl.pos32.len() != n
        {
            return false;
        }
        let pos = &self.fluid.pos;
        let refp = &nl.pos32;
        // NaN → infinite: rebuild.
        let nan_inf = |d2: f64| if d2.is_nan() { f64::INFINITY } else { d2 };
        let max_d2 = |a: &[V3], b: &[V3]| -> f64 {
            a.iter()
                .zip(b)
                .fold(0.0f64, |m, (p, q)| m.max(nan_inf((p - q).norm_squared())))
        };
        // Fluid displacements are measured from the f32 copy of the build
        // positions, whose rounding (at most eps32·extent per particle) is
        // added to the largest one.
        let df2 = hint.unwrap_or_else(|| {
            self.pool.install(|| {
                pos.par_chunks(4 * CHUNK)
                    .enumerate()
                    .map(|(c, a)| {
                        a.iter().enumerate().fold(0.0f64, |m, (k, p)| {
                            let [x, y, z] = refp.get(c * 4 * CHUNK + k);
                            let d = p - V3::new(x as f64, y as f64, z as f64);
                            m.max(nan_inf(d.norm_squared()))
                        })
                    })
                    .reduce(|| 0.0, f64::max)
            })
        });
        let df = df2.sqrt() + f32::EPSILON as f64 * nl.extent;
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
    /// neighbour lists of all pairs closer than R (`pair_list`).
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
        let fluid = &mut self.fluid;
        self.grid.apply_order(|order| fluid.permute_in_place(order));
        let use_bnd = self.terms.boundaries;
        let nw = self.bnd.n_walls;
        let nb = self.bnd.pos.len();
        if use_bnd {
            if self.nl.wall_cell != rad || self.nl.nw != nw {
                self.bnd.wall_grid.reshape_for_radius(glo, ghi, rad, REACH);
                self.bnd.wall_grid.build(&self.bnd.pos[..nw]);
                self.nl.wall_cell = rad;
                // The kernels' wall records follow the grid's cell order.
                self.bsoa.gen = 0;
                let walls = &self.bnd.pos;
                let order = self.bnd.wall_grid.sorted();
                self.nl.wall32.set(order.iter().map(|&k| walls[k as usize]));
            }
            // (No tools, no tool grid: its cells would span the domain.)
            if self.bnd.pos.len() > nw {
                self.bnd.tool_grid.reshape_for_radius(glo, ghi, rad, REACH);
                self.bnd.tool_grid.build(&self.bnd.pos[nw..]);
            }
        }
        let n = self.fluid.len();
        self.nl.pos32.set(self.fluid.pos.iter().copied());
        // The scan runs in f32. Its radius is widened by the f32 round-off
        // of coordinates up to `extent` (a few ulp) so that the lists hold
        // every pair closer than R in exact arithmetic; the extra pairs lie
        // beyond h, where every kernel term is exactly 0.
        let extent = glo.abs().max().max(ghi.abs().max());
        let slack = 8.0 * f32::EPSILON as f64 * (extent + rad);
        let r2_32 = ((rad + slack) * (rad + slack)) as f32;
        let nchunks = n.div_ceil(CHUNK);
        self.nbrs.resize_with(nchunks, NbrChunk::default);
        self.nbrs.truncate(nchunks);
        // Positions and masses in the kernels' layout, in the new order.
        self.fsoa.resize(n + 1);
        let f = &self.fluid;
        for ((r, p), m) in self.fsoa.a.iter_mut().zip(&f.pos).zip(&f.mass) {
            *r = R4([p.x, p.y, p.z, *m]);
        }
        self.fsoa.set_phantom(n);
        self.records_fresh = true;
        self.refresh_boundary_soa();
        let pos = &self.fluid.pos;
        let (p32, w32) = (&self.nl.pos32, &self.nl.wall32);
        let brec = &self.bsoa.a;
        let grid = &self.grid;
        let bnd = &self.bnd;
        let (isa, wide_lists) = (self.isa, self.wide_lists);
        self.pool.install(|| {
            self.nbrs.par_iter_mut().enumerate().for_each(|(c, nc)| {
                let start = c * CHUNK;
                let end = (start + CHUNK).min(n);
                nc.start = start;
                BUILD_SCRATCH.with(|s| {
                    let s = &mut *s.borrow_mut();
                    s.f.clear();
                    s.f_end.clear();
                    s.b.clear();
                    s.b_end.clear();
                    for i in start..end {
                        let p = pos[i];
                        let q = [p.x, p.y, p.z];
                        let q32 = p32.get(i);
                        // Fluid is in cell order: slots are indices.
                        let mut rows = Rows::default();
                        grid.for_each_row(&p, |a, b| rows.push(a, b));
                        lanes::scan32(isa, p32, rows.get(), q32, r2_32, i, &mut s.f);
                        s.f_end.push(s.f.len() as u32);
                        if use_bnd {
                            // Wall records are in cell order too: slots are indices.
                            let mut rows = Rows::default();
                            bnd.wall_grid.for_each_row(&p, |a, b| rows.push(a, b));
                            lanes::scan32(isa, w32, rows.get(), q32, r2_32, usize::MAX, &mut s.b);
                            if nb > nw {
                                let sorted = bnd.tool_grid.sorted();
                                bnd.tool_grid.for_each_row(&p, |a, b| {
                                    scan_tools(brec, a..b, sorted, nw as u32, q, r2, &mut s.b)
                                });
                            }
                        }
                        s.b_end.push(s.b.len() as u32);
                    }
                    nc.f.set(&s.f, &s.f_end, !wide_lists);
                    nc.b.set(&s.b, &s.b_end, !wide_lists);
                });
            });
        });
        let nl = &mut self.nl;
        nl.extent = extent;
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
    /// when they, their Ψ or their grid changed; tools every sub-step), plus
    /// the phantom. Wall slot k holds wall `wall_grid.sorted()[k]` (cell
    /// order, so the list build scans contiguous runs); tool slots are
    /// boundary indices.
    fn refresh_boundary_soa(&mut self) {
        let nb = self.bnd.pos.len();
        let nw = self.bnd.n_walls;
        let b = &mut self.bsoa;
        let with_b = self.params.boundary_friction > 0.0;
        let from = if b.gen == self.bnd_gen && b.len() == nb + 1 && with_b != b.b.is_empty() {
            nw
        } else {
            0
        };
        b.resize_boundary(nb + 1, with_b);
        let order = self.bnd.wall_grid.sorted();
        let order = (order.len() == nw).then_some(order);
        for k in from..nb {
            let src = match order {
                Some(o) if k < nw => o[k] as usize,
                _ => k,
            };
            let p = self.bnd.pos[src];
            let v = if k < nw {
                V3::zeros()
            } else {
                self.bnd.vel[k - nw]
            };
            let psi = if k < nw {
                self.bnd.wall_rho0 * self.bnd.wall_volumes[src]
            } else {
                self.bnd.psi[k - nw]
            };
            b.a[k] = R4([p.x, p.y, p.z, psi]);
            if with_b {
                b.b[k] = R4([v.x, v.y, v.z, 0.0]);
            }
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
        if !std::mem::take(&mut self.records_fresh) || self.fsoa.a.len() != n + 1 {
            let s = &mut self.fsoa;
            s.resize(n + 1);
            let f = &self.fluid;
            self.pool.install(|| {
                s.a[..n]
                    .par_chunks_mut(CHUNK)
                    .zip(f.pos.par_chunks(CHUNK).zip(f.mass.par_chunks(CHUNK)))
                    .for_each(|(a, (p, m))| {
                        for ((r, p), m) in a.iter_mut().zip(p).zip(m) {
                            *r = R4([p.x, p.y, p.z, *m]);
                        }
                    })
            });
            s.set_phantom(n);
        }
        let kc = KernelConsts::new(h);
        let inv_k = 1.0 / self.grad_gain;
        let f = &mut self.fluid;
        let (fa, fb, bs) = (&self.fsoa.a, &mut self.fsoa.b, &self.bsoa);
        let nbrs = &self.nbrs;
        let isa = self.isa;
        let (density, pressure, vel) = (&mut f.density, &mut f.pressure, &f.vel);
        self.pool.install(|| {
            density
                .par_chunks_mut(CHUNK)
                .zip(pressure.par_chunks_mut(CHUNK))
                .zip(fb[..n].par_chunks_mut(CHUNK))
                .zip(nbrs.par_iter())
                .for_each(|(((rho_c, p_c), b_c), nc)| {
                    lanes::density_chunk(isa, nc, fa, bs, &kc, w0, rho_c);
                    for li in 0..rho_c.len() {
                        // A particle of vanishing mass alone could have ρ → 0.
                        let rho = rho_c[li].max(1e-6 * rho0);
                        rho_c[li] = rho;
                        let mut p = beta * ((rho / rho0).powf(gamma) - 1.0);
                        if clamp && p < 0.0 {
                            p = 0.0;
                        }
                        p_c[li] = p;
                        // The force pass's velocity record (no pass of its own).
                        let v = vel[nc.start + li];
                        b_c[li] = R4([v.x, v.y, v.z, p / (rho * rho) * inv_k]);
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
    /// viscosity, gravity, compensation; XSPH velocity correction; and, if
    /// `integrate`, the time integration of each chunk right after its
    /// accelerations (the pair loops read the kernel records, not the
    /// particles, so moving a chunk does not change what the others see).
    /// One parallel section per sub-step for forces and integration, and no
    /// acceleration array. Returns (quarantined, clamped, milliseconds of
    /// integration, summed over the chunks and divided by the threads).
    fn force_pass(&mut self, dt: f64, integrate: bool) -> (usize, usize, f64) {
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
        let n = self.fluid.len();
        debug_assert_eq!(self.nl.n, n);
        // (The velocity records `fsoa.b` were written by the density pass.)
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
        if let VelocityTerm::Unweighted { vanishing } = vterm {
            // k_j = 2ṁ_j/m_j of eq 14 for every particle the reading counts:
            // growing ones always, shrinking ones only in `paper_all` (see
            // compensation.rs); 0 for the rest and for the phantom.
            let f = &self.fluid;
            self.comp_k.clear();
            self.comp_k.extend((0..n).map(|j| {
                let m = f.mass[j].max(PAPER_MASS_FLOOR * f.mass_start[j].max(f.mass_target[j]));
                let mdot = tr.ramp_rate * (f.mass_target[j] - f.mass_start[j]);
                if (mdot >= 0.0 || vanishing) && m > 0.0 {
                    2.0 * mdot / m
                } else {
                    0.0
                }
            }));
            self.comp_k.push(0.0);
        }
        let kj = &self.comp_k;
        let cp = lanes::Comp { kj, h2, dt };
        let unweighted = matches!(vterm, VelocityTerm::Unweighted { .. }).then_some(&cp);
        let (lo, hi) = (self.lo, self.hi);
        let walls = self.terms.boundaries;
        let f = &mut self.fluid;
        let rho = &f.density;
        let (m_start, m_target, ramp) = (&f.mass_start, &f.mass_target, tr.ramp_rate);
        let (fs, bs) = (&self.fsoa, &self.bsoa);
        let nbrs = &self.nbrs;
        let isa = self.isa;
        let integrate_ns = std::sync::atomic::AtomicU64::new(0);
        let chunk = |p_c: &mut [V3], v_c: &mut [V3], nc: &NbrChunk| -> ForceChunk {
            FORCE_SCRATCH.with(|s| {
                let (a_c, x_c) = &mut *s.borrow_mut();
                a_c.clear();
                a_c.resize(p_c.len(), V3::zeros());
                x_c.clear();
                if eps_xsph > 0.0 {
                    x_c.resize(p_c.len(), V3::zeros());
                }
                lanes::force_chunk(isa, nc, fs, rho, bs, &fc, unweighted, a_c, x_c);
                if matches!(vterm, VelocityTerm::KernelWeighted) {
                    kernel_weighted_compensation(
                        nc,
                        fs,
                        rho,
                        (m_start, m_target, ramp),
                        h,
                        dt,
                        a_c,
                    );
                }
                // Largest |a| for the next step's force criterion (a
                // non-finite one counts as 0: its particle is quarantined
                // below, as the old separate pass zeroed it).
                let a2max = a_c.iter().fold(0.0f64, |m, a| {
                    let a2 = a.norm_squared();
                    if a2.is_finite() {
                        m.max(a2)
                    } else {
                        m
                    }
                });
                let mut out = ForceChunk {
                    a2max,
                    ..ForceChunk::default()
                };
                if !integrate {
                    return out;
                }
                let t0 = Instant::now();
                // Symplectic Euler: v += dt·a (+ XSPH), x += dt·v; clamp
                // into the container; a non-finite particle is restored to
                // its last position, at rest.
                for li in 0..p_c.len() {
                    // (+0 without XSPH, as the zero correction added before.)
                    let xs = if eps_xsph > 0.0 { x_c[li] } else { V3::zeros() };
                    let v = v_c[li] + a_c[li] * dt + xs;
                    let mut x = p_c[li] + v * dt;
                    let mut v = v;
                    if !(x.iter().all(|e| e.is_finite()) && v.iter().all(|e| e.is_finite())) {
                        x = p_c[li];
                        v = V3::zeros();
                        out.quarantined += 1;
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
                        out.clamped += clamped as usize;
                    }
                    p_c[li] = x;
                    v_c[li] = v;
                }
                integrate_ns.fetch_add(
                    t0.elapsed().as_nanos() as u64,
                    std::sync::atomic::Ordering::Relaxed,
                );
                out
            })
        };
        let (pos, vel) = (&mut f.pos, &mut f.vel);
        let r = self.pool.install(|| {
            pos.par_chunks_mut(CHUNK)
                .zip(vel.par_chunks_mut(CHUNK))
                .zip(nbrs.par_iter())
                .map(|((p_c, v_c), nc)| chunk(p_c, v_c, nc))
                .reduce(ForceChunk::default, ForceChunk::merge)
        });
        self.amax = r.a2max.sqrt();
        let threads = self.pool.current_num_threads().max(1);
        let integrate_ms = integrate_ns.into_inner() as f64 * 1e-6 / threads as f64;
        (r.quarantined, r.clamped, integrate_ms)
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
        let (bnd, tools, grad_gain) = (&self.bnd, &mut self.tools, self.grad_gain);
        for nc in &self.nbrs {
            for li in 0..nc.b.particles() {
                let i = nc.start + li;
                nc.b.for_each(li, |b| {
                    if b < nw || b >= nb {
                        return;
                    }
                    let b = b as usize;
                    let d = f.pos[i] - bnd.pos[b];
                    let r2 = d.norm_squared();
                    if r2 >= h2 {
                        return;
                    }
                    let r = r2.sqrt();
                    if r <= kernel::R_EPS {
                        return;
                    }
                    let ri = f.density[i];
                    let grad = d * (kernel::dw_dr(r, h) / r);
                    let mut coef = BOUNDARY_PRESSURE_FACTOR * f.pressure[i] / (ri * ri) / grad_gain;
                    if alpha_b > 0.0 {
                        let vr = (f.vel[i] - bnd.vel[b - nw as usize]).dot(&d);
                        if vr < 0.0 {
                            coef += -(alpha_b * h * c / ri) * vr / (r2 + eta2);
                        }
                    }
                    // Force on fluid i from b: −m_i Ψ_b coef ∇w; on the tool: the opposite.
                    let force_on_tool =
                        grad * (f.mass[i] * bnd.psi[b - nw as usize] * coef * weight);
                    let k = bnd.owner[b - nw as usize] as usize;
                    let t = &mut tools[k];
                    t.wrench.force += force_on_tool;
                    t.wrench.torque +=
                        (bnd.pos[b] - t.pose.translation.vector).cross(&force_on_tool);
                });
            }
        }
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
        // The tools' wrench reads the state before this sub-step moves it.
        self.wrench_pass(wrench_weight);
        let t4 = Instant::now();
        ph.boundaries += (t4 - t3).as_secs_f64() * 1e3;
        let (q, c, integrate_ms) = self.force_pass(dt, true);
        let total = t4.elapsed().as_secs_f64() * 1e3;
        ph.forces += (total - integrate_ms).max(0.0);
        ph.integration += integrate_ms.min(total);
        (q, c)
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
}

mod lanes;
mod pair_list;
mod pollers;
pub use lanes::Isa;
use pair_list::PairList;
use pollers::with_pollers;

/// Hooks for tests that must put the solver in states no valid input
/// produces (a non-finite velocity, to exercise the quarantine).
#[doc(hidden)]
pub mod testing {
    use super::{Isa, Solver};

    /// Runs the pair loops on build `isa` from now on (it must be one of
    /// `Isa::available()`).
    pub fn set_isa(s: &mut Solver, isa: Isa) {
        assert!(Isa::available().contains(&isa), "{isa:?} not on this CPU");
        s.isa = isa;
    }

    /// Stores the neighbour lists as 32-bit indices from the next build on
    /// (`wide`), instead of 16-bit offsets where a chunk's span allows.
    pub fn set_wide_lists(s: &mut Solver, wide: bool) {
        s.wide_lists = wide;
        s.nl.valid = false;
    }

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
        }
        s.nl.valid = false;
        s.compute_density_only();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solver(extra: &str) -> Solver {
        let text = format!(
            "name: t\ncontainer: {{min: [0,0,0], max: [0.6,0.4,0.6]}}\nfluid:\n  spacing: 0.04\n  blocks:\n    - {{min: [0,0,0], max: [0.32,0.4,0.32]}}\n{extra}"
        );
        Solver::new(&Scene::from_yaml(&text, "t").unwrap()).unwrap()
    }

    /// A step refused by the CFL check has already run the quarantine
    /// pass, which wrote the kernel records and measured displacements for
    /// that step only. Regression: nothing of it may be used later, after
    /// the particles changed (here a mass, as the adaptation changes them
    /// between steps).
    #[test]
    fn refused_step_leaves_no_stale_records_or_displacement() {
        let mut s = solver("solver: {dt: 0.05, max_substeps: 2}\n");
        assert!(s.step().is_err());
        assert!(s.disp_hint.is_none() && !s.records_fresh);
        s.fluid.mass[0] *= 2.0;
        s.density_pass();
        assert_eq!(s.fsoa.a[0].0[3], s.fluid.mass[0]);
    }

    /// The quarantine pass writes the kernel records the density pass would
    /// have written (the same bits), and its displacement equals the list
    /// test's own measurement.
    #[test]
    fn quarantine_pass_records_match_the_density_pass() {
        let mut s = solver("");
        for _ in 0..5 {
            s.step().unwrap();
        }
        s.quarantine_state();
        assert!(s.records_fresh);
        let from_quarantine = s.fsoa.a.clone();
        let hint = s.disp_hint.expect("lists built");
        s.records_fresh = false;
        s.density_pass();
        assert_eq!(s.fsoa.a, from_quarantine);
        // lists_valid with and without the hint agree.
        assert_eq!(s.lists_valid(Some(hint)), s.lists_valid(None));
    }
}
