//! The solver's surface besides stepping: accessors, run-time changes of
//! parameters, gravity and terms, the worker pools, and memory accounting.

use super::{FluidParticles, Solver, Tool, V3};
use crate::params::{ParamError, SolverParams, Terms};

/// Cores this process may run on (its CPU affinity and cgroup quota
/// included): the most workers a pool gets.
pub fn available_cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// A worker pool of `threads` threads (0: rayon's default, one per core),
/// at most [`available_cores`]: idle workers poll through a step, so a
/// worker beyond the cores only takes time from one that works (900 of
/// them on 2 cores made a step take seconds).
pub(super) fn build_pool(threads: usize) -> std::sync::Arc<rayon::ThreadPool> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if threads > 0 {
        b = b.num_threads(threads.min(available_cores()));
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
        let fr = &self.fsoa;
        let kernel_records = b(&fr.a) + b(&fr.b) + b(&fr.rho) + b(&fr.pk) + b(&self.gain_scratch);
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

    /// The spacing the tools' boundary particles are sampled at [m].
    pub fn tool_spacing(&self) -> f64 {
        self.tool_spacing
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
    /// Worker threads of the solver's pool (the `threads` parameter, at
    /// most the cores available).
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
        let n = n.clamp(1, available_cores());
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

    /// `pressure_gain: packing`: the filtered bulk K_i/K the pressure
    /// forces' K is scaled by (1 otherwise, and at the start).
    pub fn packing_ratio(&self) -> f64 {
        self.packing_ratio
    }

    // ----- run-time changes ------------------------------------------------

    /// Replaces the parameters between steps. `h_factor` (the scene's
    /// resolution) and `tool_inset` (the tools' sampling) cannot change at
    /// run time; the rest can. On error nothing
    /// changes.
    pub fn set_params(&mut self, p: SolverParams) -> Result<(), ParamError> {
        p.validate()?;
        if p.h_factor != self.params.h_factor {
            return Err(ParamError::new(
                "h_factor",
                "read-only at run time: it fixes the scene's resolution",
            ));
        }
        if p.tool_inset != self.params.tool_inset {
            return Err(ParamError::new(
                "tool_inset",
                "read-only at run time: the tools are sampled at construction",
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
        let volumes_changed = p.tool_volumes != self.params.tool_volumes;
        self.params = p;
        if volumes_changed {
            // the tools' volumes and Ψ are rebuilt at the next step
            self.bnd.volumes_h = f64::NAN;
        } else if rho_changed {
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

    /// The fluid's velocities, to set a velocity field between steps
    /// [m/s]. Nothing caches them between steps (each density pass copies
    /// them into the kernel records), and a non-finite one is quarantined
    /// at the next step, so any values keep the solver consistent.
    pub(crate) fn velocities_mut(&mut self) -> &mut [V3] {
        &mut self.fluid.vel
    }
}
