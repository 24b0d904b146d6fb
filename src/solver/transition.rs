//! The solver's side of a change of the particle count (method.md §2,
//! eqs 7–9 and 12): the only way the adaptation changes masses, the
//! particle set, h and β. Each call leaves the solver's caches (boundary
//! volumes, neighbour lists, kernel records, density, pressure and the
//! force criterion) valid for the state it sets, so the caller keeps no
//! convention.
//!
//! A transition is `begin_transition`, then `ramp_transition` before each
//! step, then `finish_transition`; `restore_state` replaces the whole fluid.

use super::compensation::{RunningTransition, TransitionTerms};
use super::{FluidParticles, Solver, V3};

impl Solver {
    /// Starts a change of count (between steps, none running): the
    /// particles at `vanishing` (indices) will ramp to mass 0, the `new`
    /// ones (position, velocity) are appended at mass 0 with density
    /// `new_density`, and every other and every new particle will ramp to
    /// `m_n` (eq 8). The masses themselves move from `ramp_transition` on.
    pub(crate) fn begin_transition(
        &mut self,
        vanishing: &[usize],
        new: &[(V3, V3)],
        new_density: f64,
        m_n: f64,
    ) {
        let f = &mut self.fluid;
        for i in 0..f.len() {
            f.mass_start[i] = f.mass[i];
            f.mass_target[i] = m_n;
        }
        for &i in vanishing {
            f.mass_target[i] = 0.0;
        }
        for &(p, v) in new {
            let id = self.next_id;
            self.next_id += 1;
            let f = &mut self.fluid;
            f.push(p, v, 0.0, id);
            let last = f.len() - 1;
            f.mass_target[last] = m_n;
            f.density[last] = new_density;
        }
        if !new.is_empty() {
            self.nl.valid = false;
        }
    }

    /// Moves the running transition to ramp value `r` ∈ [0, 1]: masses
    /// m_start + r·(m_target − m_start), h and β; the passes add `terms`
    /// with ṁ_j = `ramp_rate`·(m_target,j − m_start,j) [1/s]. Boundary
    /// volumes follow h at the next step.
    pub(crate) fn ramp_transition(
        &mut self,
        r: f64,
        ramp_rate: f64,
        h: f64,
        stiffness: f64,
        terms: TransitionTerms,
    ) {
        let f = &mut self.fluid;
        for i in 0..f.len() {
            let dm = f.mass_target[i] - f.mass_start[i];
            f.mass[i] = f.mass_start[i] + r * dm;
        }
        self.h = h;
        self.stiffness = stiffness;
        self.transition = Some(RunningTransition { terms, ramp_rate });
    }

    /// Samples the tools' boundary particles afresh at spacing `dx` (their
    /// inset `tool_inset`·dx) if `dx` is finer than their sampling now, so
    /// that a fluid refined past it meets a layer as dense as itself.
    /// Coarser fluid keeps the finer sampling. Their volumes follow at the
    /// next step.
    pub(crate) fn resample_tools(&mut self, dx: f64) {
        if self.tools.is_empty()
            || !dx.is_finite()
            || dx <= 0.0
            || dx >= self.tool_spacing * (1.0 - 1e-9)
        {
            return;
        }
        let inset = self.params.tool_inset * dx;
        for t in &mut self.tools {
            t.layer = super::boundary::sample_tool(&t.spec.shape, dx, inset);
        }
        self.tool_spacing = dx;
        // the volumes, the boundary layout and Ψ are rebuilt at the next step
        self.bnd.volumes_h = f64::NAN;
        self.nl.valid = false;
    }

    /// Ends the running transition: masses at their targets exactly, the
    /// vanished particles removed, h and β at their final values, and
    /// density, pressure and accelerations recomputed for that state.
    pub(crate) fn finish_transition(&mut self, h: f64, stiffness: f64) {
        let f = &mut self.fluid;
        let keep: Vec<bool> = f.mass_target.iter().map(|&m| m > 0.0).collect();
        for i in 0..f.len() {
            f.mass[i] = f.mass_target[i];
            f.mass_start[i] = f.mass_target[i];
        }
        let before = f.len();
        f.retain_by(&keep);
        if f.len() != before {
            self.nl.valid = false;
        }
        self.h = h;
        self.stiffness = stiffness;
        self.transition = None;
        self.compute_density_only();
    }

    /// Restores a saved fluid state, h, β, time and the packing gain's
    /// ratio (checkpoints of the reproduction: every arm starts from the
    /// same settled state), and ends any running transition.
    pub(crate) fn restore_state(
        &mut self,
        fluid: &FluidParticles,
        h: f64,
        stiffness: f64,
        time: f64,
        packing_ratio: f64,
    ) {
        self.fluid = fluid.clone();
        self.h = h;
        self.stiffness = stiffness;
        self.time = time;
        self.packing_ratio = packing_ratio;
        // Lists built for the state left behind are not this state's.
        self.nl.valid = false;
        // The recompute runs with the terms of a transition this restore
        // cancels, and only then are they cleared: the order the
        // reproduction's results were measured with (its accelerations set
        // the next step's sub-step count).
        self.compute_density_only();
        self.transition = None;
    }
}
