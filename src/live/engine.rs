//! The simulation the node drives: [`crate::sim::Simulation`] (solver,
//! adaptation controller, count transitions, mass compensation) plus the
//! mapping of the node's parameter set onto it, applied between steps.

use crate::adapt::AdaptParams;
use crate::params::ParamError;
use crate::sim::Simulation;
use crate::solver::{Solver, StepError, StepReport};
use crate::Scene;

use super::params::NodeParams;

/// One step's report plus the adaptation's figures.
#[derive(Debug, Clone, Default)]
pub struct EngineReport {
    pub step: StepReport,
    /// Count the fluid is heading to (the current count when no transition runs).
    pub target_particles: usize,
    /// Progress of the running transition, 1.0 when none runs.
    pub transition_progress: f64,
    /// Filtered compute time per step [s] (what the controller sees).
    pub compute_time_s: f64,
    /// The last step's compute time [s].
    pub step_compute_s: f64,
    /// Count waiting for the running transition to end.
    pub queued_particles: Option<usize>,
    /// The model controller's predicted steady cost per step [s].
    pub predicted_cost_s: f64,
    /// Sub-steps the model controller plans for [-].
    pub planned_substeps: f64,
    /// The model controller's dead band [-].
    pub dead_band: f64,
    /// Threads the solver runs on now.
    pub threads: usize,
}

/// The adaptive simulation and what the node asked of it.
pub struct Engine {
    sim: Simulation,
    /// The node parameters last applied (None before the first `apply`).
    applied: Option<NodeParams>,
    /// A stiffness change that waits for the running transition to end (the
    /// transition ramps β from the value it started with, so a change in the
    /// middle would be overwritten).
    pending_stiffness: Option<f64>,
}

impl Engine {
    pub fn new(scene: &Scene) -> Result<Engine, ParamError> {
        Ok(Engine::wrap(Simulation::new(scene)?))
    }

    /// The engine of a simulation built elsewhere (calibrated, say).
    pub fn wrap(sim: Simulation) -> Engine {
        Engine {
            sim,
            applied: None,
            pending_stiffness: None,
        }
    }

    /// Warnings from the simulation since the last call.
    pub fn take_warnings(&mut self) -> Vec<String> {
        self.sim.take_warnings()
    }

    pub fn sim(&self) -> &Simulation {
        &self.sim
    }

    pub fn solver(&self) -> &Solver {
        self.sim.solver()
    }

    pub fn solver_mut(&mut self) -> &mut Solver {
        self.sim.solver_mut()
    }

    /// A commanded pose takes tool `i` over from its scripted path.
    pub fn release_path(&mut self, i: usize) {
        self.sim.release_path(i);
    }

    /// The adaptation parameters in effect.
    pub fn adapt_params(&self) -> &AdaptParams {
        self.sim.adapt_params()
    }

    /// The current state as a report (no step timings).
    pub fn report(&self) -> EngineReport {
        EngineReport {
            step: self.sim.solver().report(),
            target_particles: self.sim.target_count(),
            transition_progress: self.sim.transition_progress(),
            compute_time_s: 0.0,
            step_compute_s: 0.0,
            queued_particles: self.sim.queued(),
            predicted_cost_s: 0.0,
            planned_substeps: 0.0,
            dead_band: self.sim.planner().dead_band(),
            threads: self.sim.solver().threads(),
        }
    }

    pub fn step(&mut self) -> Result<EngineReport, StepError> {
        let r = self.sim.step()?;
        if self.sim.transition().is_none() {
            if let Some(beta) = self.pending_stiffness.take() {
                let mut p = self.sim.solver().params().clone();
                p.stiffness = beta;
                if let Err(e) = self.sim.solver_mut().set_params(p) {
                    log::warn!("deferred stiffness not applied: {e}");
                }
            }
        }
        Ok(EngineReport {
            step: r.step,
            target_particles: r.target_particles,
            transition_progress: r.transition_progress,
            compute_time_s: r.compute_time_s,
            step_compute_s: r.step_compute_s,
            queued_particles: self.sim.queued(),
            predicted_cost_s: r.predicted_cost_s,
            planned_substeps: r.planned_substeps,
            dead_band: r.dead_band,
            threads: r.threads,
        })
    }

    /// Applies a node parameter set between steps. The solver parameters,
    /// gravity and adaptation parameters take effect at once (a stiffness
    /// change waits for a running transition to end). With `adaptive` false,
    /// a new `target_particles` (or switching `adaptive` off) requests that
    /// count; changed bounds move a count outside them to the nearest bound.
    /// On error the part that failed is unchanged.
    pub fn apply(&mut self, p: &NodeParams) -> Result<(), ParamError> {
        let prev = self.applied.clone();
        let mut sp = p.solver.clone();
        let stiffness_now = self.sim.solver().params().stiffness;
        self.pending_stiffness = None;
        if self.sim.transition().is_some() && sp.stiffness != stiffness_now {
            self.pending_stiffness = Some(sp.stiffness);
            sp.stiffness = stiffness_now;
        }
        let cores = crate::solver::available_cores();
        let threads_new = prev
            .as_ref()
            .is_none_or(|q| q.solver.threads != p.solver.threads);
        if *self.sim.solver().params() != sp {
            self.sim.solver_mut().set_params(sp)?;
        }
        if threads_new && p.solver.threads > cores {
            log::warn!(
                "threads {}: {cores} cores are available, so the solver runs {cores} workers \
                 (one beyond the cores only takes time from one that works)",
                p.solver.threads
            );
        }
        self.sim
            .solver_mut()
            .set_gravity(nalgebra::Vector3::from(p.gravity))?;
        if *self.sim.adapt_params() != p.adapt {
            self.sim.set_adapt_params(p.adapt.clone())?;
        }
        let target_changed = prev.as_ref().is_none_or(|q| {
            q.target_particles != p.target_particles || q.adapt.enabled != p.adapt.enabled
        });
        let bounds_changed = prev.as_ref().is_some_and(|q| {
            q.adapt.min_particles != p.adapt.min_particles
                || q.adapt.max_particles != p.adapt.max_particles
        });
        self.applied = Some(p.clone());
        if !p.adapt.enabled && p.target_particles != 0 && target_changed {
            self.sim.request_count(p.target_particles)?;
        } else if bounds_changed {
            let heading = self.sim.queued().unwrap_or(self.sim.target_count());
            let (lo, hi) = (p.adapt.min_particles, self.sim.max_particles());
            let clamped = heading.clamp(lo, hi.max(lo));
            if clamped != heading {
                self.sim.request_count(clamped)?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compensation::CompensationMode;

    fn small() -> (Scene, NodeParams) {
        let scene = Scene::load("hydrostatic").unwrap_or_else(|_| Scene::default_scene());
        let p = NodeParams::from_scene(&scene, "hydrostatic");
        (scene, p)
    }

    fn engine(scene: &Scene, p: &NodeParams) -> Engine {
        let mut s = scene.clone();
        s.adaptation = p.adapt.clone();
        let mut e = Engine::new(&s).unwrap();
        e.apply(p).unwrap();
        e
    }

    /// A target below the count with adaptive off: the count falls to exactly
    /// that value after T_b, with the mode and T_b the parameters set.
    #[test]
    fn target_count_reached_after_transition_time() {
        let (scene, mut p) = small();
        let n0 = scene.particle_count();
        p.adapt.enabled = false;
        p.adapt.min_particles = 1;
        let mut e = engine(&scene, &p);
        assert_eq!(e.report().target_particles, n0);
        let mut q = p.clone();
        q.adapt.transition_time = 0.02;
        q.adapt.compensation = CompensationMode::Kernel;
        q.target_particles = n0 * 3 / 4;
        q.validate().unwrap();
        e.apply(&q).unwrap();
        assert_eq!(e.adapt_params().compensation, CompensationMode::Kernel);
        assert_eq!(e.adapt_params().transition_time, 0.02);
        let dt = e.solver().params().dt;
        let steps = (0.02 / dt).round() as usize;
        let mut last = e.report();
        assert_eq!(last.target_particles, n0 * 3 / 4);
        assert!(last.transition_progress < 1.0);
        for _ in 0..steps + 2 {
            last = e.step().unwrap();
        }
        assert_eq!(last.step.particles, n0 * 3 / 4);
        assert_eq!(last.transition_progress, 1.0);
        // re-applying an unrelated change does not request again
        let mut r = q.clone();
        r.publish_rate = 10.0;
        e.apply(&r).unwrap();
        assert!(e.sim().transition().is_none());
    }

    /// A stiffness change during a transition is applied when it ends.
    #[test]
    fn stiffness_change_waits_for_transition() {
        let (scene, mut p) = small();
        let n0 = scene.particle_count();
        p.adapt.enabled = false;
        p.adapt.min_particles = 1;
        p.adapt.transition_time = 0.01;
        let mut e = engine(&scene, &p);
        let beta0 = e.solver().stiffness();
        let mut q = p.clone();
        q.target_particles = n0 / 2;
        e.apply(&q).unwrap();
        let mut r = q.clone();
        r.solver.stiffness *= 2.0;
        e.apply(&r).unwrap();
        for _ in 0..20 {
            e.step().unwrap();
        }
        assert!(e.sim().transition().is_none());
        assert_eq!(e.solver().params().stiffness, r.solver.stiffness);
        // β after the transition: β0 (h/h0)² times the factor 2
        let h_ratio = (n0 as f64 / (n0 / 2) as f64).cbrt();
        let want = beta0 * h_ratio * h_ratio * 2.0;
        assert!(
            (e.solver().stiffness() / want - 1.0).abs() < 1e-9,
            "{} vs {want}",
            e.solver().stiffness()
        );
    }

    /// Raising min_particles above the count moves the count up to it.
    #[test]
    fn bounds_clamp_the_count() {
        let (scene, mut p) = small();
        let n0 = scene.particle_count();
        p.adapt.enabled = true;
        p.adapt.min_particles = 1;
        p.adapt.max_particles = n0;
        let mut e = engine(&scene, &p);
        let mut q = p.clone();
        q.adapt.max_particles = n0 - 10;
        e.apply(&q).unwrap();
        assert_eq!(e.report().target_particles, n0 - 10);
    }
}
