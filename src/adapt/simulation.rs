//! `Simulation`: the solver with the adaptive particle count (method.md §2)
//! and the mass-change compensation (§4). Pure, no ROS: the node and the
//! offline tools drive it the same way. It decides when counts change,
//! which particles vanish, where new ones go and how masses, h and β ramp;
//! the solver's transition API applies each step of that.
//!
//! A change of count runs as a transition over T_b. Requests that arrive
//! while one runs are queued: the newest request waits and starts when the
//! running transition ends (earlier queued requests are replaced). The
//! controller makes no decision while a transition runs.

use super::calibrate::{calibrate, scene_at_count, Calibration};
use super::compensation::TransitionTerms;
use super::planner::{
    transition_time, work, Coefficients, CostSample, PlanParams, Planner, DANGER,
};
use super::threads::{
    machine_idle, others_idle, IdleSource, ThreadChooser, ThreadEvent, FEWER_THREADS_IDLE_PERIOD,
    PROBE_STEPS, PROBE_WARMUP,
};
use super::{morton3, AdaptParams, Controller, ControllerKind, Ramp, Selection};
use crate::boundary;
use crate::params::ParamError;
use crate::scene::Scene;
use crate::solver::{Solver, StepError, StepReport};
use nalgebra::Vector3;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

type V3 = Vector3<f64>;

/// In a transition, a mean step cost above this many dt on several threads
/// drops to one thread at once (a busy process on a core makes every
/// parallel section wait for a preempted worker; measured: steps of 3–10 ms
/// instead of 0.5 with 2 threads and a busy loop on 2 cores).
const FORCE_ONE_THREAD: f64 = 1.5;

/// A clock in seconds, injectable so tests get deterministic timings.
pub type Clock = Box<dyn FnMut() -> f64 + Send>;

/// The wall clock.
pub fn wall_clock() -> Clock {
    let t0 = Instant::now();
    Box::new(move || t0.elapsed().as_secs_f64())
}

/// A clock for tests and offline measurements that a step reads twice:
/// before it (the clock advances by 1 µs) and after it (by `cost_ns`, which
/// the caller sets). A step's measured compute time is then exactly that.
pub fn synthetic_clock(cost_ns: &Arc<AtomicU64>) -> Clock {
    let (c, now) = (cost_ns.clone(), Arc::new(AtomicU64::new(0)));
    let mut phase = false;
    Box::new(move || {
        let add = if phase {
            c.load(Ordering::SeqCst)
        } else {
            1_000
        };
        phase = !phase;
        (now.fetch_add(add, Ordering::SeqCst) + add) as f64 * 1e-9
    })
}

/// What the thread choice sees of the step just taken.
#[derive(Debug, Clone, Copy)]
struct StepLoad {
    /// Compute time [s].
    dtc: f64,
    /// Work units × sub-steps (`planner::work`).
    units: f64,
    in_transition: bool,
    /// The planner says real time is lost.
    far_now: bool,
    /// The filtered cost is over the budget less the dead band: a cut is near.
    over_budget: bool,
    /// The filtered cost is over the budget plus the dead band, or over the
    /// danger line: the planner is about to cut.
    cut_due: bool,
}

/// A running change of the particle count.
#[derive(Debug, Clone)]
pub struct Transition {
    /// Simulated time at the start [s].
    pub t0: f64,
    /// T_b [s].
    pub duration: f64,
    pub ramp: Ramp,
    pub n_from: usize,
    pub n_to: usize,
    pub h_from: f64,
    pub h_to: f64,
    pub beta_from: f64,
    pub beta_to: f64,
}

impl Transition {
    /// Progress s ∈ [0, 1] at simulated time t.
    pub fn progress(&self, t: f64) -> f64 {
        if self.duration <= 0.0 {
            1.0
        } else {
            ((t - self.t0) / self.duration).clamp(0.0, 1.0)
        }
    }
}

/// A saved fluid state (see `Simulation::checkpoint`).
#[derive(Debug, Clone)]
pub struct Checkpoint {
    fluid: crate::solver::FluidParticles,
    h: f64,
    stiffness: f64,
    time: f64,
    m_max: f64,
    /// The solver's `packing_ratio`: state, like the fluid's, that the
    /// next steps read.
    packing_ratio: f64,
}

impl Checkpoint {
    /// Particles in the saved state.
    pub fn particles(&self) -> usize {
        self.fluid.len()
    }
}

/// What one `Simulation::step` did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SimReport {
    pub step: StepReport,
    /// Count the fluid is heading to (the current count when no transition runs).
    pub target_particles: usize,
    /// Progress of the running transition, 1.0 when none runs.
    pub transition_progress: f64,
    /// Filtered compute time per step [s] (what the controller sees).
    pub compute_time_s: f64,
    /// This step's measured compute time [s].
    pub step_compute_s: f64,
    /// The model controller's predicted steady cost per step at the current
    /// count in the motion seen [s] (0 before it has data or with `paper`).
    pub predicted_cost_s: f64,
    /// Sub-steps the model controller plans for [-].
    pub planned_substeps: f64,
    /// The model controller's dead band [-].
    pub dead_band: f64,
    /// Threads the solver's pool runs on now.
    pub threads: usize,
}

/// Solver + controller + transitions.
pub struct Simulation {
    solver: Solver,
    scene: Scene,
    params: AdaptParams,
    controller: Controller,
    transition: Option<Transition>,
    queued: Option<usize>,
    /// Total fluid mass m_max [kg].
    m_max: f64,
    transitions_started: u64,
    clock: Clock,
    n_max: usize,
    /// The authored scene's initial count (the bounds refer to it; the
    /// calibrated start may hold fewer).
    n_authored: usize,
    planner: Planner,
    /// The thread choice (model controller, `threads` 0, several cores).
    chooser: Option<ThreadChooser>,
    idle: IdleSource,
    /// Clock time of the last idle sample.
    idle_at: f64,
    /// Thread-seconds the steps since the last idle sample kept this
    /// simulation's threads busy (compute time × threads) [s].
    stepping_since_idle: f64,
    /// Compute time per step, every step (transitions too), over about 50
    /// steps [s]: what says real time is lost badly in a transition.
    raw_cost: f64,
    /// The running probe's steady steps with their clock times: when the
    /// probe is kept they are the planner's first steps on the new thread
    /// count (capacity for a whole probe, reserved once).
    probe_steps: Vec<(CostSample, f64)>,
    /// The calibration's cost coefficients on all cores and on one, when it
    /// timed both: the planner's prior follows the thread choice.
    priors: Option<(Coefficients, Coefficients)>,
    /// The clock at the end of the last step (or at a reset) [s].
    last_time: f64,
    /// Cores available to the process (read once: the query is a system
    /// call, and the step consults it).
    cores: usize,
    calibration: Option<Calibration>,
    warnings: Vec<String>,
    /// Per tool: its scripted path was handed over to streamed poses.
    path_released: Vec<bool>,
}

impl Simulation {
    /// A simulation of the scene on the wall clock.
    pub fn new(scene: &Scene) -> Result<Simulation, ParamError> {
        Simulation::with_clock(scene, wall_clock())
    }

    /// A simulation whose compute time is measured with `clock`.
    pub fn with_clock(scene: &Scene, clock: Clock) -> Result<Simulation, ParamError> {
        Simulation::starting_at(scene, scene.clone(), clock)
    }

    /// A simulation of `authored` whose fluid starts as in `start` (the same
    /// scene at another count): the bounds keep referring to `authored`.
    fn starting_at(authored: &Scene, start: Scene, clock: Clock) -> Result<Simulation, ParamError> {
        let solver = Solver::new(&start)?;
        let n0 = authored.particle_count();
        authored.adaptation.validate(n0)?;
        Ok(Simulation {
            m_max: solver.total_mass(),
            n_max: authored.adaptation.max_particles_for(n0),
            solver,
            params: authored.adaptation.clone(),
            scene: start,
            controller: Controller::new(),
            transition: None,
            queued: None,
            transitions_started: 0,
            clock,
            n_authored: n0,
            planner: Planner::new(Coefficients::guess(), 1.0, 1, 0.0),
            chooser: None,
            idle: machine_idle(),
            idle_at: f64::NEG_INFINITY,
            stepping_since_idle: 0.0,
            raw_cost: 0.0,
            probe_steps: Vec::with_capacity((PROBE_STEPS + PROBE_WARMUP) as usize + 1),
            priors: None,
            last_time: 0.0,
            cores: crate::solver::available_cores(),
            calibration: None,
            warnings: Vec::new(),
            path_released: vec![false; authored.tools.len()],
        })
    }

    /// A simulation of the scene on `clock`, calibrated first when the scene
    /// adapts and asks for it (`adaptation.enabled` and `.calibrate`): the
    /// fluid starts at the count the calibration chose, and the model
    /// controller starts from its coefficients and its preview of the
    /// scene's motion.
    pub fn calibrated(scene: &Scene, clock: Clock) -> Result<Simulation, ParamError> {
        let p = &scene.adaptation;
        if !(p.enabled && p.calibrate) {
            return Simulation::with_clock(scene, clock);
        }
        let cal = calibrate(scene)?;
        Simulation::from_calibration(scene, cal, clock)
    }

    /// A simulation of `scene` that starts at the count of a calibration
    /// made earlier (a reset reuses it instead of calibrating again).
    pub fn from_calibration(
        scene: &Scene,
        cal: Calibration,
        clock: Clock,
    ) -> Result<Simulation, ParamError> {
        let start = scene_at_count(scene, cal.count);
        let mut sim = Simulation::starting_at(scene, start, clock)?;
        let now = (sim.clock)();
        sim.last_time = now;
        // The seed lasts the whole run: the count was chosen for the
        // scene's motion, and a fluid come to rest does not make room for
        // more particles when the tool (or a reset) brings that motion back.
        // Seeded for 20 s only, 5 of 6 quiet runs grew by 16-25 % once the
        // collapse had settled (docs/realtime.md).
        sim.planner = Planner::new(
            cal.coefficients,
            cal.motion_substeps,
            cal.preview_count,
            f64::INFINITY,
        );
        sim.priors = cal.coefficients_one.map(|one| (cal.coefficients, one));
        sim.calibration = Some(cal);
        Ok(sim)
    }

    /// What the start-up calibration measured and chose, if it ran.
    pub fn calibration(&self) -> Option<&Calibration> {
        self.calibration.as_ref()
    }

    /// The model controller's state (cost model, decisions).
    pub fn planner(&self) -> &Planner {
        &self.planner
    }

    /// The thread choice, when it runs.
    pub fn thread_chooser(&self) -> Option<&ThreadChooser> {
        self.chooser.as_ref()
    }

    /// Whether the thread choice should run: the model controller adapts,
    /// `threads` is 0 (auto) and the machine has several cores.
    fn wants_chooser(&self) -> bool {
        self.params.enabled
            && self.params.controller == ControllerKind::Model
            && self.solver.params().threads == 0
            && self.cores > 1
    }

    /// Starts, keeps or stops the thread choice as the parameters say.
    fn sync_chooser(&mut self, now: f64) {
        match (self.wants_chooser(), self.chooser.is_some()) {
            (true, false) => {
                self.solver.use_threads(self.cores);
                self.chooser = Some(ThreadChooser::new(self.cores, now));
            }
            (false, true) => {
                self.chooser = None;
                if self.solver.params().threads == 0 {
                    self.solver.use_threads(self.cores);
                }
            }
            _ => {}
        }
    }

    /// Warnings since the last call (each logged once by the caller).
    pub fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }

    pub fn solver(&self) -> &Solver {
        &self.solver
    }
    pub fn solver_mut(&mut self) -> &mut Solver {
        &mut self.solver
    }
    pub fn scene(&self) -> &Scene {
        &self.scene
    }
    pub fn adapt_params(&self) -> &AdaptParams {
        &self.params
    }
    pub fn transition(&self) -> Option<&Transition> {
        self.transition.as_ref()
    }
    /// Count waiting for the running transition to end.
    pub fn queued(&self) -> Option<usize> {
        self.queued
    }
    /// m_max [kg].
    pub fn total_mass_target(&self) -> f64 {
        self.m_max
    }
    /// Upper bound of the count.
    pub fn max_particles(&self) -> usize {
        self.n_max
    }

    /// Count the fluid is heading to.
    pub fn target_count(&self) -> usize {
        self.transition
            .as_ref()
            .map(|t| t.n_to)
            .unwrap_or(self.solver.fluid().len())
    }

    /// Progress of the running transition, 1.0 when none runs.
    pub fn transition_progress(&self) -> f64 {
        self.transition
            .as_ref()
            .map(|t| t.progress(self.solver.time()))
            .unwrap_or(1.0)
    }

    /// Replaces where the thread choice reads the machine's idle CPU
    /// (`threads::machine_idle` by default).
    pub fn set_idle_source(&mut self, idle: IdleSource) {
        self.idle = idle;
    }

    /// Replaces the adaptation parameters between steps (validated against
    /// the scene's initial count; on error nothing changes). A running
    /// transition keeps its T_b and ramp; the compensation mode applies at once.
    pub fn set_adapt_params(&mut self, p: AdaptParams) -> Result<(), ParamError> {
        p.validate(self.n_authored)?;
        self.n_max = p.max_particles_for(self.n_authored);
        self.params = p;
        Ok(())
    }

    /// Hands tool `i` from its scripted path (if it has one) to commanded
    /// poses for good, until a reset: the node calls it when a pose arrives.
    pub fn release_path(&mut self, i: usize) {
        if let Some(r) = self.path_released.get_mut(i) {
            *r = true;
        }
    }

    /// Count transitions started since the simulation was built.
    pub fn transitions_started(&self) -> u64 {
        self.transitions_started
    }

    /// Whether tool `i` follows its scripted path now.
    pub fn follows_path(&self, i: usize) -> bool {
        let has = self
            .solver
            .tools()
            .get(i)
            .is_some_and(|t| t.spec.path.is_some());
        has && !self.path_released.get(i).copied().unwrap_or(true)
    }

    /// Each tool on its path: its target is the path's pose at the end of
    /// the step about to run.
    fn follow_paths(&mut self) {
        let t_end = self.solver.time() + self.solver.params().dt;
        for i in 0..self.solver.tools().len() {
            if !self.follows_path(i) {
                continue;
            }
            let target = match &self.solver.tools()[i].spec.path {
                Some(p) => p.pose_at(t_end),
                None => continue,
            };
            // a validated path gives finite poses: the refusal cannot happen
            let _ = self.solver.set_tool_target(i, target);
        }
    }

    /// Restarts the scene from its initial state (parameters changed at run
    /// time are kept); tools go back to their paths.
    pub fn reset(&mut self) -> Result<(), ParamError> {
        let mut scene = self.scene.clone();
        scene.solver = self.solver.params().clone();
        scene.adaptation = self.params.clone();
        let mut s = Solver::new(&scene)?;
        s.set_gravity(self.solver.gravity())?;
        s.set_terms(*self.solver.terms());
        self.solver = s;
        self.m_max = self.solver.total_mass();
        self.path_released.fill(false);
        self.restart_control();
        Ok(())
    }

    /// After the fluid was replaced: no transition, nothing queued, and the
    /// controllers measure afresh from now.
    fn restart_control(&mut self) {
        self.transition = None;
        self.queued = None;
        let now = (self.clock)();
        self.last_time = now;
        self.controller.reset(now);
        self.planner.restart(now);
    }

    /// A copy of the fluid state (no transition may be running).
    pub fn checkpoint(&self) -> Option<Checkpoint> {
        if self.transition.is_some() {
            return None;
        }
        let s = &self.solver;
        Some(Checkpoint {
            fluid: s.fluid().clone(),
            h: s.h(),
            stiffness: s.stiffness(),
            time: s.time(),
            m_max: self.m_max,
            packing_ratio: s.packing_ratio(),
        })
    }

    /// Restores a checkpoint taken from a simulation of the same scene.
    pub fn restore(&mut self, c: &Checkpoint) {
        self.solver
            .restore_state(&c.fluid, c.h, c.stiffness, c.time, c.packing_ratio);
        self.m_max = c.m_max;
        self.restart_control();
    }

    /// Asks for `n` particles: starts a transition now, or queues it when
    /// one runs. Refused outside [min_particles, max_particles].
    pub fn request_count(&mut self, n: usize) -> Result<(), ParamError> {
        if n < self.params.min_particles || n > self.n_max {
            return Err(ParamError::new(
                "target_particles",
                format!(
                    "must be in [{}, {}] (min_particles, max_particles), got {n}",
                    self.params.min_particles, self.n_max
                ),
            ));
        }
        if self.transition.is_some() {
            self.queued = Some(n);
        } else {
            self.start_transition(n);
        }
        Ok(())
    }

    /// One step: advance the running transition's ramps, step the solver,
    /// time it, let the controller decide.
    pub fn step(&mut self) -> Result<SimReport, StepError> {
        self.follow_paths();
        self.apply_transition_state();
        let in_transition = self.transition.is_some();
        let n_stepped = self.solver.fluid().len();
        let t0 = (self.clock)();
        let step = self.solver.step()?;
        let t1 = (self.clock)();
        self.last_time = t1;
        let dtc = (t1 - t0).max(0.0);
        let dt = self.solver.params().dt;
        let plan = self.params.plan_params(self.n_authored);
        let (pf, pb) = self.solver.neighbour_pairs();
        self.sync_chooser(t1);
        // A probe's steps ran on the other thread count: not the planner's.
        let probing = self.chooser.as_ref().is_some_and(|c| c.probing());
        let sample = CostSample {
            cost: dtc,
            n: n_stepped,
            substeps: step.substeps,
            pairs: pf + pb,
            transition: in_transition,
            dt,
        };
        if !probing {
            self.planner.observe(sample, t1, &plan);
        } else if !in_transition && self.probe_steps.len() < self.probe_steps.capacity() {
            self.probe_steps.push((sample, t1));
        }
        let far_now = self.planner.far_behind(dt);
        let units = work(n_stepped, pf + pb) * step.substeps.max(1) as f64;
        // A cut is near: the filtered cost is over the budget (less the
        // dead band, the smallest excess the planner cuts for).
        let over_budget = self
            .planner
            .filtered()
            .is_some_and(|f| f > plan.budget * dt * (1.0 - self.planner.dead_band()));
        let cut_due = self.planner.filtered().is_some_and(|f| {
            f > plan.budget * dt * (1.0 + self.planner.dead_band()) || f > DANGER * dt
        });
        let load = StepLoad {
            dtc,
            units,
            in_transition,
            far_now,
            over_budget,
            cut_due,
        };
        let choosing = self.choose_threads(t1, load, probing, &plan);
        if self.transition.is_none() {
            self.controller.observe(dtc, dt, t1, &self.params);
            self.decide_count(t1, &plan, choosing);
        }
        let n = self.solver.fluid().len();
        let filtered = match self.params.controller {
            ControllerKind::Paper => self.controller.filtered(),
            ControllerKind::Model => self.planner.filtered(),
        };
        Ok(SimReport {
            target_particles: self.target_count(),
            transition_progress: self.transition_progress(),
            compute_time_s: filtered.unwrap_or(dtc),
            step_compute_s: dtc,
            predicted_cost_s: self.planner.predict(n, n as f64, t1).unwrap_or(0.0),
            planned_substeps: self.planner.planned_substeps(n, t1),
            dead_band: self.planner.dead_band(),
            threads: self.solver.threads(),
            step,
        })
    }

    /// Shows the thread choice, if it runs, the step just taken (`load`, at
    /// clock `t1`) and switches the solver's
    /// threads as it says. Returns whether a choice is under way, during
    /// which the model controller does not cut: `probing` (the step ran in
    /// a probe) unless the choice's event says otherwise.
    fn choose_threads(
        &mut self,
        t1: f64,
        load: StepLoad,
        probing: bool,
        plan: &PlanParams,
    ) -> bool {
        let StepLoad {
            dtc,
            units,
            in_transition,
            far_now,
            over_budget,
            cut_due,
        } = load;
        let dt = self.solver.params().dt;
        let Some(c) = self.chooser.as_mut() else {
            return probing;
        };
        let mut choosing = probing;
        // On fewer threads the idle CPU is read more often: idle cores bring
        // the probe of more threads sooner, and over the budget whether the
        // other cores are free decides between a probe and a cut.
        let fewer = c.current() < self.cores && !c.probing() && !in_transition;
        let idle_period = if fewer {
            FEWER_THREADS_IDLE_PERIOD
        } else {
            1.0
        };
        let mut idle_ev = None;
        // The step just taken ran on the solver's threads (a switch below
        // applies to the next one).
        self.stepping_since_idle += dtc * self.solver.threads() as f64;
        if t1 - self.idle_at >= idle_period {
            let window = t1 - self.idle_at;
            self.idle_at = t1;
            let stepping = std::mem::take(&mut self.stepping_since_idle);
            let machine = (self.idle)();
            if let Some(idle) =
                machine.map(|m| others_idle(m, self.solver.threads(), window, stepping))
            {
                c.idle_hint(idle, t1);
                if fewer && over_budget {
                    idle_ev = c.over_budget_idle(idle, t1);
                }
            }
        }
        self.raw_cost += (dtc - self.raw_cost) / 50.0;
        let mut ev = None;
        if in_transition && self.raw_cost > FORCE_ONE_THREAD * dt {
            ev = c.force_one(t1);
        } else if !in_transition {
            ev = c.observe(dtc / units, t1, dt / units);
            // Real time lost, or a cut due, on several threads: one thread
            // first. (A busy process arriving on a core raised the filtered
            // two-thread cost over the danger line 0.66 s after it came, and
            // the planner cut to 0.54 of the count at the loaded two-thread
            // level, before real time was lost and before one thread was
            // tried.)
            if ev.is_none() && (far_now || cut_due) {
                ev = c.far_behind(t1, self.raw_cost / units);
            }
            if ev.is_none() {
                ev = idle_ev;
            }
        }
        match ev {
            Some(ThreadEvent::Use(n)) => {
                self.solver.use_threads(n);
                choosing = c.probing();
                self.probe_steps.clear();
            }
            Some(ThreadEvent::Switched { from, to }) => {
                // The direction from the event: a kept probe already runs
                // on `to`, so the solver's count cannot tell it (read from
                // there, every switch back to more threads was taken for a
                // load that came, and the growth back after it never ran).
                let more = to > from;
                if !more {
                    self.planner.load_came(t1);
                }
                self.solver.use_threads(to);
                if let Some((all, one)) = self.priors {
                    self.planner.use_prior(if to == 1 { one } else { all });
                }
                self.planner.new_regime(t1);
                if more {
                    self.planner.load_gone();
                }
                // The kept probe's steps ran on `to` threads at this count:
                // the new regime's first steps, so that a cut they call for
                // need not wait for a filter of fresh ones (0.5 s under a
                // busy process, every step late). Its warm-up steps are left
                // out, as the probe left them out.
                for &(x, t) in self.probe_steps.iter().skip(PROBE_WARMUP as usize) {
                    self.planner.observe(x, t, plan);
                }
                self.probe_steps.clear();
                choosing = true;
            }
            None => {}
        }
        // Lost real time, or a cut due, on several threads: the probe of
        // one thread comes before any cut.
        if (far_now || cut_due) && c.should_probe_first(t1) {
            choosing = true;
        }
        choosing
    }

    /// Between transitions: starts the queued count, or the count the
    /// controller decides on (none while the thread choice is `choosing`).
    fn decide_count(&mut self, t1: f64, plan: &PlanParams, choosing: bool) {
        let dt = self.solver.params().dt;
        if let Some(n) = self.queued.take() {
            if n != self.solver.fluid().len() {
                self.start_transition(n);
            }
            return;
        }
        if !self.params.enabled {
            return;
        }
        let n = self.solver.fluid().len();
        let next = match self.params.controller {
            ControllerKind::Paper => self.controller.decide(n, dt, t1, &self.params, self.n_max),
            ControllerKind::Model if choosing => None,
            ControllerKind::Model => self.planner.decide(n, dt, false, t1, plan),
        };
        if let Some(w) = self.planner.warning.take() {
            self.warnings.push(w);
        }
        if let Some(nn) = next {
            let tb = match (self.params.controller, self.planner.decisions().last()) {
                (ControllerKind::Model, Some(d)) if d.to == nn => {
                    transition_time(self.params.transition_time, d, dt)
                }
                _ => self.params.transition_time,
            };
            self.start_transition_over(nn, tb);
        }
    }

    /// Sets masses, ṁ, h, β for the current simulated time; finishes the
    /// transition (exact targets, vanished particles removed) when s ≥ 1.
    fn apply_transition_state(&mut self) {
        let Some(tr) = self.transition.clone() else {
            return;
        };
        let t = self.solver.time();
        let s = tr.progress(t);
        if s >= 1.0 {
            self.finish_transition(&tr);
            return;
        }
        let r = tr.ramp.value(s);
        let rate = tr.ramp.rate(s) / tr.duration;
        let h = tr.h_from + r * (tr.h_to - tr.h_from);
        let beta = tr.beta_from * (h / tr.h_from).powi(2);
        let terms = self.terms();
        self.solver.ramp_transition(r, rate, h, beta, terms);
    }

    /// What the solver adds while a transition runs, as the compensation
    /// mode and `transition_viscosity` say (read at every step, so a change
    /// of mode applies at once).
    fn terms(&self) -> TransitionTerms {
        self.params
            .compensation
            .transition_terms(self.params.transition_viscosity)
    }

    fn finish_transition(&mut self, tr: &Transition) {
        self.solver.finish_transition(tr.h_to, tr.beta_to);
        self.transition = None;
        // The last clock reading (the step before this one ended then): a
        // step reads the clock exactly twice, so injected clocks stay simple.
        let now = self.last_time;
        self.controller.reset(now);
        self.planner.restart(now);
        if let Some(c) = self.chooser.as_mut() {
            c.restart();
        }
    }

    /// Starts a transition from the current count to `n_to` over T_b.
    fn start_transition(&mut self, n_to: usize) {
        self.start_transition_over(n_to, self.params.transition_time);
    }

    /// Starts a transition from the current count to `n_to` over `duration`
    /// of simulated time.
    fn start_transition_over(&mut self, n_to: usize, duration: f64) {
        let n = self.solver.fluid().len();
        if n_to == n || n == 0 {
            return;
        }
        self.transitions_started += 1;
        let seed = self.scene.seed ^ self.transitions_started.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (vanishing, new, n_to) = if n_to < n {
            (self.choose(n - n_to, &mut rng), Vec::new(), n_to)
        } else {
            // The tools sampled for the finer fluid first.
            let dx_to =
                self.solver.h() / self.solver.params().h_factor * (n as f64 / n_to as f64).cbrt();
            self.solver.resample_tools(dx_to);
            let new = self.place_particles(n_to - n, &mut rng);
            let n_to = n + new.len();
            (Vec::new(), new, n_to)
        };
        // Survivors and new particles go to m_n (eq 8), the vanishing to 0.
        let m_n = self.m_max / n_to as f64;
        let rho0 = self.scene.solver.rest_density;
        self.solver.begin_transition(&vanishing, &new, rho0, m_n);
        let h_from = self.solver.h();
        let beta_from = self.solver.stiffness();
        // eq (9) and eq (12)
        let h_to = h_from * (n as f64 / n_to as f64).cbrt();
        let beta_to = beta_from * (h_to / h_from).powi(2);
        let tr = Transition {
            t0: self.solver.time(),
            duration,
            ramp: self.params.ramp,
            n_from: n,
            n_to,
            h_from,
            h_to,
            beta_from,
            beta_to,
        };
        self.transition = Some(tr.clone());
        if tr.duration <= 0.0 {
            self.finish_transition(&tr);
        } else {
            self.apply_transition_state();
        }
    }

    /// Picks `k` distinct particle indices by the configured selection.
    fn choose(&self, k: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
        let f = self.solver.fluid();
        let n = f.len();
        let k = k.min(n);
        // Index order is the solver's cell order; sort by id (or Morton
        // code) so the choice does not depend on memory layout.
        match self.params.selection {
            Selection::Random => {
                let mut idx: Vec<usize> = (0..n).collect();
                idx.sort_by_key(|&i| f.id[i]);
                let (chosen, _) = idx.partial_shuffle(rng, k);
                chosen.to_vec()
            }
            Selection::Even => {
                let (lo, _) = self.solver.container();
                let cell = self.solver.h() * 0.5;
                let mut keyed: Vec<(u64, u32, usize)> = (0..n)
                    .map(|i| {
                        let q = (f.pos[i] - lo) / cell;
                        let c = |v: f64| v.clamp(0.0, 2_000_000.0) as u32;
                        (morton3(c(q.x), c(q.y), c(q.z)), f.id[i], i)
                    })
                    .collect();
                keyed.sort_unstable();
                // Error diffusion along the curve: exactly k chosen.
                let frac = k as f64 / n as f64;
                let mut acc: f64 = rng.gen_range(0.0..1.0);
                let mut out = Vec::with_capacity(k);
                for (_, _, i) in keyed {
                    acc += frac;
                    if acc >= 1.0 && out.len() < k {
                        acc -= 1.0;
                        out.push(i);
                    }
                }
                // Rounding can leave the count one short: fill from the end.
                let mut j = n;
                while out.len() < k && j > 0 {
                    j -= 1;
                    if !out.contains(&j) {
                        out.push(j);
                    }
                }
                out
            }
        }
    }

    /// Places up to `k` new particles next to existing fluid, as (position,
    /// velocity of the host): inside the container, outside every tool,
    /// away from every particle. A first
    /// pass puts one candidate per host half a spacing out and keeps it at
    /// least 0.35 of the current spacing dx from every particle; if that
    /// leaves some unplaced (a large increase of a small fluid), a second
    /// pass tries random hosts at 0.3–0.7 dx and keeps 0.35 of the *target*
    /// spacing dx·(n/(n+k))^(1/3).
    fn place_particles(&self, k: usize, rng: &mut ChaCha8Rng) -> Vec<(V3, V3)> {
        let n = self.solver.fluid().len();
        // Current spacing: h / h_factor.
        let dx = self.solver.h() / self.solver.params().h_factor;
        let min_d = 0.35 * dx;
        let min_d_target = min_d * (n as f64 / (n + k) as f64).cbrt();
        let (lo, hi) = self.solver.container();
        let margin = 0.25 * dx;
        // At least h from a tool's surface (and half a current spacing
        // beyond its boundary layer, `tool_inset` spacings of its sampling
        // below the surface): a particle inserted at mass 0 pushes nothing,
        // and nearer the tool the fluid pushed it through the layer, where
        // it stayed (9 in a sphere of R = 2 dx after a cut and a growth
        // back, its buoyancy 0.84 of Archimedes).
        let tool_margin = self.solver.h().max(boundary::tool_seed_margin(
            dx,
            self.solver.params().tool_inset * self.solver.tool_spacing(),
        ));
        let tools: Vec<_> = self
            .solver
            .tools()
            .iter()
            .map(|t| (t.spec.shape, t.pose))
            .collect();
        // Hash cells of min_d: a 3×3×3 scan covers any distance ≤ min_d.
        let key = |p: &V3| {
            let q = p / min_d;
            (q.x.floor() as i64, q.y.floor() as i64, q.z.floor() as i64)
        };
        let mut hash: HashMap<(i64, i64, i64), Vec<V3>> = HashMap::new();
        for p in &self.solver.fluid().pos {
            hash.entry(key(p)).or_default().push(*p);
        }
        let free = |p: &V3, d: f64, hash: &HashMap<(i64, i64, i64), Vec<V3>>| {
            let (x, y, z) = key(p);
            for a in -1..=1 {
                for b in -1..=1 {
                    for c in -1..=1 {
                        if let Some(v) = hash.get(&(x + a, y + b, z + c)) {
                            if v.iter().any(|q| (q - p).norm() < d) {
                                return false;
                            }
                        }
                    }
                }
            }
            true
        };
        let allowed = |p: &V3| {
            (0..3).all(|a| p[a] > lo[a] + margin && p[a] < hi[a] - margin)
                && !tools.iter().any(|(shape, pose)| {
                    boundary::tool_contains(
                        shape,
                        &pose.inverse_transform_point(&(*p).into()).coords,
                        tool_margin,
                    )
                })
        };
        let unit = |rng: &mut ChaCha8Rng| loop {
            let v = V3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            );
            let l = v.norm();
            if l > 0.1 && l <= 1.0 {
                break v / l;
            }
        };
        let mut hosts = self.choose(k.min(n), rng);
        while hosts.len() < k {
            hosts.push(rng.gen_range(0..n));
        }
        let mut new: Vec<(V3, V3)> = Vec::new();
        for &host in &hosts {
            let hp = self.solver.fluid().pos[host];
            let hv = self.solver.fluid().vel[host];
            for _attempt in 0..24 {
                let p = hp + unit(rng) * (0.5 * dx);
                if allowed(&p) && free(&p, min_d, &hash) {
                    hash.entry(key(&p)).or_default().push(p);
                    new.push((p, hv));
                    break;
                }
            }
        }
        let mut attempts = 0;
        while new.len() < k && attempts < 64 * k {
            attempts += 1;
            let host = rng.gen_range(0..n);
            let hp = self.solver.fluid().pos[host];
            let p = hp + unit(rng) * (dx * rng.gen_range(0.3..0.7));
            if allowed(&p) && free(&p, min_d_target, &hash) {
                hash.entry(key(&p)).or_default().push(p);
                new.push((p, self.solver.fluid().vel[host]));
            }
        }
        new
    }
}
