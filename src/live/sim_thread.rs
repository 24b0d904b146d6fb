//! The simulation thread: steps the engine on a wall-clock schedule and
//! shares its state with the ROS thread. No DDS here.
//!
//! Each tick adds the wall time elapsed since the previous tick to a debt of
//! simulated time and pays it in steps of dt, for at most one tick period of
//! compute. A tick that ends with a debt of at least dt is a deadline miss;
//! debt beyond `max_lag` is dropped (simulated time then falls behind).
//! With `tick_rate` 0 (the default) a tick is one step: it wakes when the
//! step is due, applies the newest pose of every tool, steps, and hands each
//! tool's wrench to the haptic sink at once. After an overrun the owed steps
//! run back to back (each counted late) until the schedule is met again.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Vector3};

use super::engine::{Engine, EngineReport};
use super::haptics::{saturate, LocalModel, ToolMotion, WrenchFilter, WrenchModel};
use super::params::NodeParams;
use crate::adapt::calibrate::Calibration;
use crate::adapt::AdaptParams;
use crate::sim::{wall_clock, Simulation};
use crate::solver::{Wrench, MAX_TOOL_ANGULAR_SPEED};
use crate::Scene;

/// What the ROS thread asks of the simulation.
#[derive(Debug, Clone)]
pub enum Command {
    /// New parameter set (already validated), applied between steps.
    Params(Box<NodeParams>),
    /// Commanded pose of tool `idx`, applied as it is.
    ToolTarget(usize, Isometry3<f64>),
    /// A pose of a tool's stream: the tool follows the stream's motion
    /// (velocity from the stamps, [`ToolMotion`]).
    ToolPose(usize, PoseSample),
    /// Restart the scene from its initial state.
    Reset,
    /// Dead-man: tool `idx` stops where it is (its commanded pose becomes
    /// its current pose).
    HoldTool(usize),
}

/// One accepted pose of a tool's stream.
#[derive(Debug, Clone, Copy)]
pub struct PoseSample {
    pub pose: Isometry3<f64>,
    /// The message's stamp (sec, nanosec); (0, 0) = unstamped.
    pub stamp: (i32, u32),
    /// Wall time it was taken from the subscription [s since the epoch].
    pub arrival: f64,
}

/// Wall-clock time now [s since the Unix epoch] (the axis of ROS stamps).
pub fn wall_seconds() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// One tool after one step, for a haptic client.
#[derive(Debug, Clone, Copy)]
pub struct ToolSample {
    pub pose: Isometry3<f64>,
    pub velocity: Vector3<f64>,
    pub angular_velocity: Vector3<f64>,
    /// The fluid's wrench on the tool (world frame, torque about the tool
    /// origin), saturated at `max_force` / `max_torque`.
    pub wrench: Wrench,
    /// Low-passed over `wrench_filter_tau`, saturated the same way.
    pub filtered: Wrench,
    pub saturated: bool,
    pub model: WrenchModel,
    /// Stamp of the newest pose applied before this step ((0, 0): none).
    pub pose_stamp: (i32, u32),
}

/// Every tool after one step (every `wrench_every`-th step).
#[derive(Debug, Clone)]
pub struct HapticSample {
    pub step: u64,
    pub sim_time: f64,
    /// Wall time at the end of the step [s since the epoch].
    pub wall_time: f64,
    pub tools: Vec<ToolSample>,
}

/// Per tool: the pose stream's motion, the wrench filter and local model.
#[derive(Debug, Clone, Default)]
struct HapticTool {
    motion: ToolMotion,
    filter: WrenchFilter,
    model: LocalModel,
    pose_stamp: (i32, u32),
    /// A pose came since the last step: a newer one before the next step
    /// supersedes it (counted once per step, however the commands are
    /// drained between steps).
    unstepped: bool,
}

/// Start-time lateness of steps against their schedule, in 10-µs bins
/// (copied into every status, so kept to 4 KB).
#[derive(Debug, Clone, Default)]
pub struct Jitter {
    bins: Vec<u32>,
    pub count: u64,
    pub max_s: f64,
}

impl Jitter {
    const BIN_S: f64 = 1e-5;
    const BINS: usize = 1000;

    pub fn add(&mut self, late_s: f64) {
        if self.bins.is_empty() {
            self.bins = vec![0; Self::BINS + 1];
        }
        let late = late_s.max(0.0);
        let k = ((late / Self::BIN_S) as usize).min(Self::BINS);
        self.bins[k] = self.bins[k].saturating_add(1);
        self.count += 1;
        self.max_s = self.max_s.max(late);
    }

    /// The q-quantile [s] (to a bin: 10 µs; the last bin holds ≥ 10 ms).
    pub fn quantile(&self, q: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let want = (q * self.count as f64).ceil().max(1.0) as u64;
        let mut acc = 0;
        for (k, &n) in self.bins.iter().enumerate() {
            acc += n as u64;
            if acc >= want {
                return (k as f64 + 1.0) * Self::BIN_S;
            }
        }
        self.max_s
    }
}

/// A tool's state after the last step.
#[derive(Debug, Clone)]
pub struct ToolState {
    pub name: String,
    pub pose: Isometry3<f64>,
    pub wrench: Wrench,
}

/// Figures the ROS thread publishes.
#[derive(Debug, Clone, Default)]
pub struct Status {
    pub report: EngineReport,
    pub sim_time: f64,
    pub steps: u64,
    pub ticks: u64,
    /// Simulated time / wall time over the last full second.
    pub real_time_factor: f64,
    pub deadline_misses: u64,
    /// Steps run after the end of the tick in which they fell due, plus
    /// the steps dropped by `max_lag` (misses counted per step).
    pub late_steps: u64,
    /// Simulated time dropped because the debt exceeded max_lag [s].
    pub dropped_time: f64,
    pub quarantined_total: u64,
    pub step_error: Option<String>,
    pub tools: Vec<ToolState>,
    pub resets: u64,
    pub last_error: Option<String>,
    /// The adaptation parameters in effect in the simulation.
    pub adapt: AdaptParams,
    /// Warnings from the simulation not yet logged (the ROS thread takes them).
    pub warnings: Vec<String>,
    /// The start-up calibration's one-line summary, if it ran.
    pub calibration: Option<String>,
    /// Poses of a tool's stream overtaken by a newer one before a step.
    pub poses_superseded: u64,
    /// Haptic samples the sink could not take (its queue was full).
    pub haptic_dropped: u64,
    /// Paced steps (`tick_rate` 0) that started on schedule: how late.
    pub jitter: Jitter,
    /// The model controller's decisions so far and the last one.
    pub decisions: usize,
    pub last_decision: Option<crate::adapt::planner::Decision>,
}

/// Particle data for one cloud.
#[derive(Debug, Clone, Default)]
pub struct Frame {
    pub pos: Vec<Vector3<f64>>,
    pub vel: Vec<Vector3<f64>>,
    pub density: Vec<f64>,
    pub sim_time: f64,
}

/// State shared between the threads.
#[derive(Default)]
pub struct Shared {
    pub status: Mutex<Status>,
    pub frame: Mutex<Option<Frame>>,
    pub want_frame: AtomicBool,
    pub stop: AtomicBool,
    /// Where each `wrench_every`-th step's tools go (the node's wrench
    /// publisher); taken by the thread when it starts. Never blocks it: a
    /// full queue drops the sample (counted).
    pub haptic: Mutex<Option<SyncSender<HapticSample>>>,
}

/// Simulated-time debt bookkeeping (pure).
#[derive(Debug, Clone, Default)]
pub struct Debt {
    pub debt: f64,
    pub dropped: f64,
}

impl Debt {
    /// Adds elapsed wall time; returns the time dropped by the lag cap.
    pub fn add(&mut self, elapsed: f64, max_lag: f64, dt: f64) -> f64 {
        self.debt += elapsed.max(0.0);
        let cap = max_lag.max(dt);
        if self.debt > cap {
            let d = self.debt - cap;
            self.debt = cap;
            self.dropped += d;
            d
        } else {
            0.0
        }
    }
    /// Whether a step of `dt` is owed.
    pub fn due(&self, dt: f64) -> bool {
        self.debt >= dt * (1.0 - 1e-9)
    }
    pub fn pay(&mut self, dt: f64) {
        self.debt -= dt;
    }
}

fn scene_with(scene: &Scene, p: &NodeParams) -> Scene {
    let mut s = scene.clone();
    s.solver = p.solver.clone();
    s.gravity = p.gravity;
    s.adaptation = p.adapt.clone();
    s.seed = p.seed;
    s
}

/// Builds the engine for `scene` with parameters `p` (with `adaptive` false
/// and a `target_particles`, the transition to it starts at once). With
/// `adaptive` and `calibrate` the fluid starts at the count a start-up
/// calibration chose (`calibration` reuses an earlier one, as a reset does).
pub fn build_engine_with(
    scene: &Scene,
    p: &NodeParams,
    calibration: Option<Calibration>,
) -> Result<Engine, String> {
    let sc = scene_with(scene, p);
    let sim = match calibration {
        Some(c) if p.adapt.enabled && p.adapt.calibrate => {
            Simulation::from_calibration(&sc, c, wall_clock())
        }
        _ => Simulation::calibrated(&sc, wall_clock()),
    }
    .map_err(|e| e.to_string())?;
    let mut e = Engine::wrap(sim);
    e.apply(p).map_err(|e| e.to_string())?;
    Ok(e)
}

/// [`build_engine_with`], calibrating afresh.
pub fn build_engine(scene: &Scene, p: &NodeParams) -> Result<Engine, String> {
    build_engine_with(scene, p, None)
}

fn tool_states(e: &Engine) -> Vec<ToolState> {
    e.solver()
        .tools()
        .iter()
        .map(|t| ToolState {
            name: t.spec.name.clone(),
            pose: t.pose,
            wrench: t.wrench,
        })
        .collect()
}

/// Starts the simulation thread.
pub fn spawn(
    scene: Scene,
    params: NodeParams,
    engine: Engine,
    shared: Arc<Shared>,
    commands: Receiver<Command>,
) -> std::io::Result<JoinHandle<()>> {
    std::thread::Builder::new()
        .name("sph_sim".into())
        .spawn(move || sim_loop(scene, params, engine, shared, commands))
}

fn sim_loop(
    scene: Scene,
    params: NodeParams,
    engine: Engine,
    shared: Arc<Shared>,
    commands: Receiver<Command>,
) {
    let now = Instant::now();
    let st = Status {
        calibration: engine.sim().calibration().map(|c| c.summary()),
        real_time_factor: 1.0,
        tools: tool_states(&engine),
        report: engine.report(),
        adapt: engine.adapt_params().clone(),
        ..Default::default()
    };
    let haptic_tx = shared.haptic.lock().unwrap().take();
    let mut l = Loop {
        haptic: vec![HapticTool::default(); engine.solver().tools().len()],
        haptic_tx,
        scene,
        params,
        engine,
        shared,
        commands,
        debt: Debt::default(),
        late_pending: 0,
        last: now,
        next_tick: now,
        win_wall: 0.0,
        win_sim: 0.0,
        st,
    };
    // The ticks run on a worker of the solver's pool, so the solver's
    // parallel sections start there without a hand-over per section (each
    // hand-over waits for the scheduler, which costs whole time slices when
    // another process loads the core). A new pool (the `threads` parameter)
    // takes effect at the next tick.
    loop {
        let pool = l.engine.solver().pool();
        let stopped = pool.install(|| loop {
            if !l.tick() {
                return true;
            }
            if !Arc::ptr_eq(&pool, &l.engine.solver().pool()) {
                return false;
            }
        });
        if stopped {
            break;
        }
    }
}

/// The simulation thread's state between ticks.
struct Loop {
    scene: Scene,
    params: NodeParams,
    engine: Engine,
    shared: Arc<Shared>,
    commands: Receiver<Command>,
    debt: Debt,
    /// Steps owed at the end of the last tick (each is late when it runs).
    late_pending: u64,
    last: Instant,
    next_tick: Instant,
    win_wall: f64,
    win_sim: f64,
    st: Status,
    /// One per tool, in the solver's order.
    haptic: Vec<HapticTool>,
    haptic_tx: Option<SyncSender<HapticSample>>,
}

fn stamp_seconds(s: (i32, u32)) -> Option<f64> {
    (s != (0, 0)).then_some(s.0 as f64 + s.1 as f64 * 1e-9)
}

impl Loop {
    /// Applies the queued commands.
    fn commands(&mut self) {
        let st = &mut self.st;
        let engine = &mut self.engine;
        for cmd in self.commands.try_iter() {
            match cmd {
                Command::Params(p) => {
                    match engine.apply(&p) {
                        Ok(()) => st.last_error = None,
                        Err(e) => st.last_error = Some(format!("parameters not applied: {e}")),
                    }
                    self.params = *p;
                }
                Command::ToolTarget(i, pose) => {
                    engine.release_path(i);
                    if let Err(e) = engine.solver_mut().set_tool_target(i, pose) {
                        st.last_error = Some(e.to_string());
                    }
                }
                Command::ToolPose(i, p) => {
                    engine.release_path(i);
                    if let Some(h) = self.haptic.get_mut(i) {
                        h.motion.offer(stamp_seconds(p.stamp), p.arrival, p.pose);
                        h.pose_stamp = p.stamp;
                        if h.unstepped {
                            st.poses_superseded += 1;
                        }
                        h.unstepped = true;
                    }
                }
                Command::HoldTool(i) => {
                    if let Some(h) = self.haptic.get_mut(i) {
                        h.motion.clear();
                    }
                    if let Some(pose) = engine.solver().tools().get(i).map(|t| t.pose) {
                        if let Err(e) = engine.solver_mut().set_tool_target(i, pose) {
                            st.last_error = Some(e.to_string());
                        }
                    }
                }
                Command::Reset => match build_engine_with(
                    &self.scene,
                    &self.params,
                    engine.sim().calibration().cloned(),
                ) {
                    Ok(e) => {
                        *engine = e;
                        self.debt = Debt::default();
                        self.late_pending = 0;
                        st.resets += 1;
                        st.sim_time = 0.0;
                        st.step_error = None;
                        st.report = engine.report();
                        for h in &mut self.haptic {
                            *h = HapticTool::default();
                        }
                    }
                    Err(e) => st.last_error = Some(format!("reset failed: {e}")),
                },
            }
        }
    }

    /// Each streamed tool's target for a step starting now.
    fn tool_targets(&mut self) {
        let now = wall_seconds();
        let vmax = self.engine.solver().params().max_tool_speed;
        for (i, h) in self.haptic.iter_mut().enumerate() {
            h.unstepped = false;
            if let Some(t) = h.motion.target_at(now, vmax, MAX_TOOL_ANGULAR_SPEED) {
                if let Err(e) = self.engine.solver_mut().set_tool_target(i, t) {
                    self.st.last_error = Some(e.to_string());
                }
            }
        }
    }

    /// After a step: each tool's filter and model, and every
    /// `wrench_every`-th step the sample to the sink.
    fn haptic_step(&mut self, dt: f64) {
        if self.haptic.is_empty() {
            return;
        }
        let p = &self.params;
        let due = self.haptic_tx.is_some() && self.st.steps.is_multiple_of(p.wrench_every.max(1));
        let mut tools = Vec::new();
        for (h, t) in self.haptic.iter_mut().zip(self.engine.solver().tools()) {
            let (wrench, cut_raw) = saturate(t.wrench, p.max_force, p.max_torque);
            let filtered = h.filter.update(t.wrench, dt, p.wrench_filter_tau);
            let (filtered, cut_filtered) = saturate(filtered, p.max_force, p.max_torque);
            h.model
                .push(t.pose.translation.vector, t.velocity, t.wrench);
            if due {
                tools.push(ToolSample {
                    pose: t.pose,
                    velocity: t.velocity,
                    angular_velocity: t.angular_velocity,
                    wrench,
                    filtered,
                    saturated: cut_raw || cut_filtered,
                    model: h.model.fit(),
                    pose_stamp: h.pose_stamp,
                });
            }
        }
        if let (true, Some(tx)) = (due, &self.haptic_tx) {
            let sample = HapticSample {
                step: self.st.steps,
                sim_time: self.st.sim_time,
                wall_time: wall_seconds(),
                tools,
            };
            match tx.try_send(sample) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => self.st.haptic_dropped += 1,
                Err(TrySendError::Disconnected(_)) => self.haptic_tx = None,
            }
        }
    }

    /// The tick's period: one step (`tick_rate` 0) or 1/`tick_rate`.
    fn period(&self, dt: f64) -> Duration {
        if self.params.tick_rate > 0.0 {
            Duration::from_secs_f64(1.0 / self.params.tick_rate)
        } else {
            Duration::from_secs_f64(dt)
        }
    }

    /// One tick: commands, the steps owed, the shared status, then the wait
    /// for the next tick. False once asked to stop.
    fn tick(&mut self) -> bool {
        if self.shared.stop.load(Ordering::SeqCst) {
            return false;
        }
        let now = Instant::now();
        let paced = self.params.tick_rate <= 0.0;
        if paced && self.late_pending == 0 && now >= self.next_tick {
            // a step on schedule: how late it starts
            self.st.jitter.add((now - self.next_tick).as_secs_f64());
        }
        self.commands();
        let dt = self.engine.solver().params().dt;
        let elapsed = (now - self.last).as_secs_f64();
        self.last = now;
        let dropped = self.debt.add(elapsed, self.params.max_lag, dt);
        if dropped > 0.0 {
            // Dropped steps never run: each is a miss. The ones owed since
            // an earlier tick are among them first.
            let n = (dropped / dt).round() as u64;
            self.st.late_steps += n;
            self.late_pending = self.late_pending.saturating_sub(n);
        }
        let period = self.period(dt);
        let tick_end = now + period;
        let sim_before = self.st.sim_time;
        while self.debt.due(dt) {
            self.tool_targets();
            match self.engine.step() {
                Ok(r) => {
                    let st = &mut self.st;
                    self.debt.pay(dt);
                    if self.late_pending > 0 {
                        self.late_pending -= 1;
                        st.late_steps += 1;
                    }
                    st.sim_time += dt;
                    st.steps += 1;
                    st.quarantined_total += r.step.quarantined as u64;
                    st.report = r;
                    st.step_error = None;
                    self.haptic_step(dt);
                }
                Err(e) => {
                    self.st.step_error = Some(e.to_string());
                    self.debt = Debt {
                        dropped: self.debt.dropped + self.debt.debt,
                        debt: 0.0,
                    };
                    break;
                }
            }
            if Instant::now() >= tick_end {
                break;
            }
            if paced {
                // the poses that came during the step, for the next one
                self.commands();
            }
        }
        let (engine, st, debt) = (&mut self.engine, &mut self.st, &mut self.debt);
        st.ticks += 1;
        if debt.due(dt) {
            st.deadline_misses += 1;
        }
        self.late_pending = (debt.debt / dt + 1e-9).floor().max(0.0) as u64;
        st.warnings.extend(engine.take_warnings());
        let d = engine.sim().planner().decisions();
        st.decisions = engine.sim().planner().decision_count();
        st.last_decision = d.last().cloned();
        st.dropped_time = debt.dropped;
        self.win_wall += elapsed;
        self.win_sim += st.sim_time - sim_before;
        if self.win_wall >= 1.0 {
            st.real_time_factor = self.win_sim / self.win_wall;
            self.win_wall = 0.0;
            self.win_sim = 0.0;
        }
        st.tools = tool_states(engine);
        st.adapt = engine.adapt_params().clone();
        *self.shared.status.lock().unwrap() = st.clone();
        if self.shared.want_frame.swap(false, Ordering::SeqCst) {
            let f = engine.solver().fluid();
            *self.shared.frame.lock().unwrap() = Some(Frame {
                pos: f.pos.clone(),
                vel: f.vel.clone(),
                density: f.density.clone(),
                sim_time: st.sim_time,
            });
        }
        self.next_tick += period;
        let now = Instant::now();
        if self.next_tick < now {
            // behind: the owed steps run at once, and the schedule restarts
            // from now (their lateness is counted as late steps, not jitter)
            self.next_tick = now;
        }
        while !self.shared.stop.load(Ordering::SeqCst) {
            let now = Instant::now();
            if now >= self.next_tick {
                break;
            }
            std::thread::sleep((self.next_tick - now).min(Duration::from_millis(20)));
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Polls `done` every 5 ms until it holds. These tests count steps of a
    /// thread that runs against the wall clock, so a fixed sleep would
    /// depend on the machine's speed and load (two failed in a CI dry run
    /// beside a compile); 60 s is far beyond any step rate the assertions
    /// need.
    fn wait_for(what: &str, mut done: impl FnMut() -> bool) {
        let t0 = Instant::now();
        while !done() {
            assert!(
                t0.elapsed() < Duration::from_secs(60),
                "timed out waiting for {what}"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    #[test]
    fn debt_is_paid_in_steps_and_capped() {
        let mut d = Debt::default();
        assert_eq!(d.add(0.0105, 0.25, 0.001), 0.0);
        let mut n = 0;
        while d.due(0.001) {
            d.pay(0.001);
            n += 1;
        }
        assert_eq!(n, 10);
        assert!((d.debt - 0.0005).abs() < 1e-9);
        let dropped = d.add(1.0, 0.25, 0.001);
        assert!((dropped - (1.0005 - 0.25)).abs() < 1e-9);
        assert!((d.debt - 0.25).abs() < 1e-12);
        // a cap below dt still allows one step
        let mut d = Debt::default();
        d.add(0.5, 0.0, 0.01);
        assert!(d.due(0.01));
    }

    /// Quantiles to the 10-µs bin above the sample; beyond 10 ms the last
    /// bin, with the exact maximum kept.
    #[test]
    fn jitter_quantiles() {
        let mut j = Jitter::default();
        assert_eq!(j.quantile(0.99), 0.0);
        for k in 0..100 {
            j.add(k as f64 * 1e-5 + 5e-6);
        }
        assert!(
            (j.quantile(0.5) - 50e-5).abs() < 1e-12,
            "{}",
            j.quantile(0.5)
        );
        assert!((j.quantile(0.99) - 99e-5).abs() < 1e-12);
        j.add(0.5);
        j.add(-1.0);
        assert_eq!(j.count, 102);
        assert_eq!(j.max_s, 0.5);
        assert!((j.quantile(1.0) - 1001e-5).abs() < 1e-12);
    }

    /// The thread keeps simulated time with wall time on a small scene and
    /// applies commands between steps.
    #[test]
    fn thread_runs_and_stops() {
        let scene = Scene::load("hydrostatic").unwrap_or_else(|_| Scene::default_scene());
        let p = NodeParams::from_scene(&scene, "hydrostatic");
        let engine = build_engine(&scene, &p).unwrap();
        let shared = Arc::new(Shared::default());
        let (tx, rx) = std::sync::mpsc::channel();
        let h = spawn(scene, p, engine, shared.clone(), rx).unwrap();
        let status = || shared.status.lock().unwrap().clone();
        wait_for("6 ticks and a step", || {
            let st = status();
            st.ticks > 5 && st.steps > 0
        });
        shared.want_frame.store(true, Ordering::SeqCst);
        tx.send(Command::Reset).unwrap();
        wait_for("the reset", || status().resets == 1);
        let s1 = status().ticks;
        wait_for("a tick after the reset", || status().ticks > s1 + 1);
        shared.stop.store(true, Ordering::SeqCst);
        h.join().unwrap();
        let st = shared.status.lock().unwrap().clone();
        assert!(st.ticks > 5, "{st:?}");
        assert!(st.steps > 0);
        assert_eq!(st.resets, 1);
        assert!(shared
            .frame
            .lock()
            .unwrap()
            .as_ref()
            .is_some_and(|f| !f.pos.is_empty()));
    }

    /// A tool with a scripted path follows it until a pose arrives on its
    /// topic; the pose then owns the tool, and a reset hands it back to the
    /// path.
    #[test]
    fn a_pose_takes_the_tool_from_its_path_until_a_reset() {
        let scene = Scene::load("stirring").unwrap();
        let path = scene.tools[0].path.clone().unwrap();
        let mut p = NodeParams::from_scene(&scene, "stirring");
        p.adapt.enabled = false;
        p.adapt.calibrate = false;
        let engine = build_engine(&scene, &p).unwrap();
        let shared = Arc::new(Shared::default());
        let (tx, rx) = std::sync::mpsc::channel();
        let h = spawn(scene, p, engine, shared.clone(), rx).unwrap();
        let status = || shared.status.lock().unwrap().clone();
        // the path is slower than max_tool_speed: the tool is on it after
        // every step, up to the rounding of the summed time (1e-9 m)
        let on_path = |st: &Status| {
            let want = path.pose_at(st.sim_time).translation.vector;
            (st.tools[0].pose.translation.vector - want).norm()
        };
        wait_for("50 steps", || status().steps > 50);
        let st = status();
        assert!(on_path(&st) < 1e-9, "off the path by {} m", on_path(&st));
        let mut hold = st.tools[0].pose;
        hold.translation.vector.z += 0.01;
        tx.send(Command::ToolPose(
            0,
            PoseSample {
                pose: hold,
                stamp: (0, 0),
                arrival: wall_seconds(),
            },
        ))
        .unwrap();
        let s0 = status().steps;
        wait_for("20 steps after the pose", || status().steps > s0 + 20);
        let st = status();
        let off = (st.tools[0].pose.translation.vector - hold.translation.vector).norm();
        assert!(off < 1e-9, "the pose did not take over: {off} m away");
        assert!(on_path(&st) > 1e-3, "still on the path");
        tx.send(Command::Reset).unwrap();
        wait_for("the reset", || status().resets == 1);
        let s1 = status().steps;
        wait_for("20 steps after the reset", || status().steps > s1 + 20);
        shared.stop.store(true, Ordering::SeqCst);
        h.join().unwrap();
        let st = status();
        assert_eq!(st.resets, 1);
        assert!(on_path(&st) < 1e-9, "not back on the path after the reset");
    }

    /// Every `wrench_every`-th step reaches the haptic sink once, in step
    /// order, and the tool follows the pose stream to its last pose,
    /// answering its stamp.
    #[test]
    fn haptic_samples_every_kth_step_answer_the_newest_pose() {
        let scene = Scene::default_scene();
        let mut p = NodeParams::from_scene(&scene, "default");
        p.adapt.enabled = false;
        p.adapt.calibrate = false;
        p.wrench_every = 3;
        let engine = build_engine(&scene, &p).unwrap();
        let start = engine.solver().tools()[0].pose;
        let shared = Arc::new(Shared::default());
        let (htx, hrx) = std::sync::mpsc::sync_channel(100_000);
        *shared.haptic.lock().unwrap() = Some(htx);
        let (tx, rx) = std::sync::mpsc::channel();
        let h = spawn(scene, p, engine, shared.clone(), rx).unwrap();
        // 100 poses 1 ms apart in stamp time, 10 µm apart: 0.01 m/s
        for k in 1..=100u32 {
            let mut pose = start;
            pose.translation.vector.x += k as f64 * 1e-5;
            tx.send(Command::ToolPose(
                0,
                PoseSample {
                    pose,
                    stamp: (100, k * 1_000_000),
                    arrival: wall_seconds(),
                },
            ))
            .unwrap();
            std::thread::sleep(Duration::from_millis(1));
        }
        // At least 30 steps, and 10 after the last pose was sent: three
        // haptic samples or more then answer it.
        let steps = || shared.status.lock().unwrap().steps;
        let s0 = steps();
        wait_for("10 steps after the last pose", || {
            steps() >= 30.max(s0 + 10)
        });
        shared.stop.store(true, Ordering::SeqCst);
        h.join().unwrap();
        let st = shared.status.lock().unwrap().clone();
        let got: Vec<HapticSample> = hrx.try_iter().collect();
        assert_eq!(st.haptic_dropped, 0);
        assert!(st.steps >= 30, "{} steps", st.steps);
        assert_eq!(got.len() as u64, st.steps / 3);
        for (i, s) in got.iter().enumerate() {
            assert_eq!(s.step, 3 * (i as u64 + 1));
            assert!((s.sim_time - s.step as f64 * 1e-3).abs() < 1e-9);
            assert_eq!(s.tools.len(), 1);
        }
        let last = got.last().unwrap().tools[0];
        assert_eq!(last.pose_stamp, (100, 100_000_000));
        // the last pose, plus at most MAX_EXTRAPOLATION at 0.01 m/s
        let want = start.translation.vector.x + 1e-3;
        let x = st.tools[0].pose.translation.vector.x;
        assert!(
            x >= want - 1e-12 && x <= want + 0.01 * 0.01 + 1e-12,
            "tool at x = {x}, last pose {want}"
        );
    }
}
