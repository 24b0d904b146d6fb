//! Adaptation invariants (issue 3): mass, count, h and β through
//! transitions; queued requests; the controller on a synthetic clock.

use adaptive_sph::adapt::{Ramp, Selection};
use adaptive_sph::compensation::CompensationMode;
use adaptive_sph::{Scene, Simulation};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use adaptive_sph::sim::synthetic_clock;

fn paper_box(tb: f64) -> Scene {
    let mut s = Scene::builtin("paper_box").unwrap();
    s.adaptation.transition_time = tb;
    s.adaptation.max_particles = 1000;
    s
}

/// Steps until no transition runs, asserting at every step: total mass =
/// m_max within 1e-12 relative (round-off of a sum of ~10³ terms is ~1e-13),
/// everything finite, all particles share h. Returns the steps taken.
fn run_transition(sim: &mut Simulation, max_steps: usize) -> usize {
    let m = sim.total_mass_target();
    for k in 0..max_steps {
        let r = sim.step().unwrap();
        let rel = (sim.solver().total_mass() - m).abs() / m;
        assert!(rel < 1e-12, "step {k}: mass drift {rel:e}");
        assert_eq!(r.step.quarantined, 0);
        let f = sim.solver().fluid();
        assert!(f
            .pos
            .iter()
            .chain(&f.vel)
            .all(|v| v.iter().all(|x| x.is_finite())));
        assert!(f.mass.iter().all(|m| m.is_finite() && *m >= 0.0));
        if sim.transition().is_none() && sim.queued().is_none() {
            return k + 1;
        }
    }
    panic!("transition did not end in {max_steps} steps");
}

#[test]
fn decrease_800_to_600_ends_exactly() {
    for sel in [Selection::Random, Selection::Even] {
        let mut sc = paper_box(0.3);
        sc.adaptation.selection = sel;
        let mut sim = Simulation::new(&sc).unwrap();
        let h0 = sim.solver().h();
        let b0 = sim.solver().stiffness();
        sim.request_count(600).unwrap();
        assert_eq!(sim.target_count(), 600);
        let steps = run_transition(&mut sim, 1000);
        assert!(
            (299..=302).contains(&steps),
            "{steps} steps for T_b = 0.3 s"
        );
        assert_eq!(sim.solver().fluid().len(), 600);
        // eq (9) and (12), computed here independently.
        let h_to = h0 * (800.0f64 / 600.0).cbrt();
        assert_eq!(sim.solver().h(), h_to);
        assert_eq!(sim.solver().stiffness(), b0 * (h_to / h0).powi(2));
        let m_n = sim.total_mass_target() / 600.0;
        assert!(sim.solver().fluid().mass.iter().all(|&m| m == m_n));
    }
}

#[test]
fn increase_800_to_1000_inserts_where_the_fluid_is() {
    let mut sim = Simulation::new(&paper_box(0.3)).unwrap();
    let (lo, hi) = sim.solver().container();
    let before: Vec<_> = sim.solver().fluid().pos.clone();
    let dx = sim.solver().spacing();
    sim.request_count(1000).unwrap();
    let n_to = sim.target_count();
    assert_eq!(n_to, 1000, "placed only {} of 200", n_to - 800);
    // New particles (mass 0 at first) sit inside the container and not on
    // top of any other particle.
    let f = sim.solver().fluid();
    let new: Vec<_> = (0..f.len())
        .filter(|&i| f.mass[i] == 0.0)
        .map(|i| f.pos[i])
        .collect();
    assert_eq!(new.len(), n_to - 800);
    for p in &new {
        assert!((0..3).all(|a| p[a] > lo[a] && p[a] < hi[a]));
        // At least 0.35 of the target spacing dx·(800/1000)^(1/3) (the
        // second insertion pass's bound; the first keeps 0.35 dx).
        let min_d = 0.35 * dx * (800.0f64 / 1000.0).cbrt();
        assert!(before.iter().all(|q| (q - p).norm() >= min_d - 1e-12));
    }
    run_transition(&mut sim, 1000);
    assert_eq!(sim.solver().fluid().len(), n_to);
    assert_eq!(
        sim.solver().h(),
        sim.solver().spacing() * 2.0 * (800.0 / n_to as f64).cbrt()
    );
}

#[test]
fn instant_transition_with_zero_tb() {
    let mut sim = Simulation::new(&paper_box(0.0)).unwrap();
    sim.request_count(500).unwrap();
    assert!(sim.transition().is_none());
    assert_eq!(sim.solver().fluid().len(), 500);
    run_transition(&mut sim, 5);
}

/// A request during a transition is queued and runs after it.
#[test]
fn request_during_transition_is_queued() {
    let mut sim = Simulation::new(&paper_box(0.2)).unwrap();
    sim.request_count(700).unwrap();
    for _ in 0..50 {
        sim.step().unwrap();
    }
    sim.request_count(650).unwrap();
    sim.request_count(600).unwrap(); // replaces 650
    assert_eq!(sim.queued(), Some(600));
    assert_eq!(sim.target_count(), 700);
    run_transition(&mut sim, 2000);
    assert_eq!(sim.solver().fluid().len(), 600);
    assert!(sim.request_count(5).is_err(), "below min_particles");
    assert!(sim.request_count(5000).is_err(), "above max_particles");
}

/// Every mode, ramp and selection keeps the invariants.
#[test]
fn all_modes_keep_invariants() {
    // paper_all diverges by design (documented in compensation.rs): measured, not run here.
    for mode in CompensationMode::ALL
        .into_iter()
        .filter(|m| *m != CompensationMode::PaperAll)
    {
        for ramp in [Ramp::Linear, Ramp::Smoothstep, Ramp::Smootherstep] {
            let mut sc = paper_box(0.1);
            sc.adaptation.compensation = mode;
            sc.adaptation.ramp = ramp;
            sc.adaptation.transition_viscosity = 0.05;
            let mut sim = Simulation::new(&sc).unwrap();
            sim.request_count(640).unwrap();
            run_transition(&mut sim, 500);
            sim.request_count(760).unwrap();
            run_transition(&mut sim, 500);
            let n = sim.solver().fluid().len();
            assert!(n > 700 && n <= 760, "{mode:?} {ramp:?}: {n}");
        }
    }
}

/// The controller on a synthetic clock: a step costs 2.5 µs per particle,
/// so with dt = 1 ms and budget 0.8 the sustainable count is 320. The
/// controller walks down from 800 in steps of at most 25 % and settles
/// within its 10 % dead band of 320, deterministically.
#[test]
fn controller_follows_synthetic_cost() {
    let mut sc = paper_box(0.05);
    sc.adaptation.enabled = true;
    sc.adaptation.controller = adaptive_sph::adapt::ControllerKind::Paper;
    sc.adaptation.budget = 0.8;
    sc.adaptation.max_change = 0.25;
    sc.adaptation.min_particles = 100;
    sc.adaptation.decision_period = 0.05;
    sc.adaptation.filter_time = 0.01;
    let cost = Arc::new(AtomicU64::new(0));
    let clock = synthetic_clock(&cost);
    let run = |cost: &Arc<AtomicU64>, clock| {
        let mut sim = Simulation::with_clock(&sc, clock).unwrap();
        let mut counts = Vec::new();
        for _ in 0..3000 {
            cost.store(
                (2.5e3 * sim.solver().fluid().len() as f64) as u64,
                Ordering::SeqCst,
            );
            let r = sim.step().unwrap();
            counts.push(r.step.particles);
        }
        counts
    };
    let counts = run(&cost, clock);
    let last = *counts.last().unwrap();
    assert!((288..=352).contains(&last), "settled at {last}");
    assert!(counts.iter().all(|&n| n >= 100));
    // Never a drop of more than 25 % per transition.
    let mut prev = 800;
    for &n in &counts {
        assert!(n as f64 >= 0.75 * prev as f64 - 1.0);
        prev = n;
    }
}

/// The model controller (the default) on the same synthetic clock: a step
/// costs 2.5 µs per particle, so budget 0.8 of dt = 1 ms holds 320. It
/// cuts from 800 (past max_change: 2 ms per 1 ms step is real time lost)
/// and settles at or below 320 (within 4 %: the dead band's 3 % floor and
/// rounding) and above 0.6 of it (its growth limit, a transition's dearer
/// steps, leaves part of the budget unused), and then stays.
#[test]
fn model_controller_follows_synthetic_cost() {
    let mut sc = paper_box(0.05);
    sc.adaptation.enabled = true;
    sc.adaptation.min_particles = 100;
    sc.adaptation.budget = 0.8;
    sc.adaptation.transition_time = 0.2;
    sc.adaptation.dwell = 0.5;
    sc.adaptation.decision_period = 0.2;
    let cost = Arc::new(AtomicU64::new(0));
    let clock = synthetic_clock(&cost);
    let mut sim = Simulation::with_clock(&sc, clock).unwrap();
    // The machine's idle CPU would steer the thread choice's probes by what
    // else runs on it: a source that never knows keeps the test its own.
    let asked = Arc::new(AtomicU64::new(0));
    let a = asked.clone();
    sim.set_idle_source(Box::new(move || {
        a.fetch_add(1, Ordering::SeqCst);
        None
    }));
    let mut counts = Vec::new();
    for _ in 0..40000 {
        cost.store(
            (2.5e3 * sim.solver().fluid().len() as f64) as u64,
            Ordering::SeqCst,
        );
        let r = sim.step().unwrap();
        counts.push(r.target_particles);
    }
    let last = *counts.last().unwrap();
    assert!((192..=333).contains(&last), "settled at {last}");
    // settled: no change in the last 15000 steps (15 s of simulated time)
    let changes: Vec<(usize, usize)> = counts
        .windows(2)
        .enumerate()
        .filter(|(_, w)| w[0] != w[1])
        .map(|(k, w)| (k + 1, w[1]))
        .collect();
    assert!(changes.iter().all(|c| c.0 < 25000), "{changes:?}");
    // The source is asked once a second of the clock on all cores and
    // every `FEWER_THREADS_IDLE_PERIOD` (0.25 s) on fewer (the cut from 800
    // forces one thread in its transition, and equal costs keep it), with
    // several cores, where the thread choice runs: the 40000 steps take
    // 10–35 s of it (0.25–0.83 ms of cost per 1-ms step at 100–333
    // particles, more while the count is cut from 800), so 8–140 times;
    // every step would be 40000.
    let asked = asked.load(Ordering::SeqCst);
    if std::thread::available_parallelism().map_or(1, |n| n.get()) > 1 {
        assert!((8..=140).contains(&asked), "asked {asked} times");
    } else {
        assert_eq!(asked, 0, "one core: no thread choice");
    }
}

/// `sph run` steps the whole simulation: with the scene's adaptation on and
/// a step that costs 2.5 µs per particle (10 ms at the stirring scene's 4000,
/// ten times its 1-ms budget), the offline run cuts the count, keeps the
/// mass (1e-12 relative, as in `run_transition`) and moves the tool along
/// its scripted path meanwhile (1e-9 m: the path is slower than
/// max_tool_speed, so only the rounding of the summed time remains).
#[test]
fn offline_runs_adapt_and_move_tools_on_their_paths() {
    let sc = Scene::builtin("stirring").unwrap();
    let path = sc.tools[0].path.clone().unwrap();
    let cost = Arc::new(AtomicU64::new(0));
    let mut sim = Simulation::with_clock(&sc, synthetic_clock(&cost)).unwrap();
    let mut worst: f64 = 0.0;
    let r = adaptive_sph::experiments::run::run_simulation(&mut sim, "stirring", 3.0, |s, _| {
        cost.store(
            (2.5e3 * s.solver().fluid().len() as f64) as u64,
            Ordering::SeqCst,
        );
        let want = path.pose_at(s.solver().time()).translation.vector;
        worst = worst.max((s.solver().tools()[0].pose.translation.vector - want).norm());
    })
    .unwrap();
    assert!(
        r.transitions >= 1 && r.particles < r.particles_start,
        "{r:?}"
    );
    assert!(r.mass_drift_rel < 1e-12, "{}", r.mass_drift_rel);
    assert_eq!((r.escaped, r.non_finite), (0, 0));
    assert!(worst < 1e-9, "off the path by {worst} m");
}

/// One core: the thread choice does not run (it needs several).
fn one_core() -> bool {
    std::thread::available_parallelism().map_or(1, |n| n.get()) < 2
}

/// The paper box's 800 particles with the adaptation on, uncalibrated,
/// budget 0.8 of dt = 1 ms, the thread choice on (`threads` 0) and T_b
/// `tb`, on a synthetic clock whose machine has a busy process on one core
/// over [load_on, load_off). The idle source reads like /proc/stat: the
/// idle share of the machine's cores over the clock time since its last
/// call (the first call knows nothing), with this simulation's own
/// threads busy for each step's cost on each of them (a step's idle
/// workers poll). Steps run back to back, or `paced` at the ticks of dt
/// as the live loop runs them (the thread idle in between).
struct LoadedBox {
    sim: Simulation,
    cost: Arc<AtomicU64>,
    /// Clock time at the start of the next step [ns].
    start_ns: Arc<AtomicU64>,
    /// Thread-nanoseconds this simulation's steps were busy for since the
    /// idle source's last call.
    busy_ns: Arc<AtomicU64>,
    paced: bool,
    /// Clock time [ns] and [s].
    now_ns: u64,
    t: f64,
}

impl LoadedBox {
    fn new(tb: f64, load_on: f64, load_off: f64) -> LoadedBox {
        LoadedBox::with_pace(tb, load_on, load_off, false)
    }

    fn with_pace(tb: f64, load_on: f64, load_off: f64, paced: bool) -> LoadedBox {
        let mut sc = paper_box(tb);
        sc.adaptation.enabled = true;
        sc.adaptation.calibrate = false;
        sc.adaptation.min_particles = 100;
        sc.adaptation.max_particles = 800;
        sc.adaptation.budget = 0.8;
        sc.solver.threads = 0;
        let cost = Arc::new(AtomicU64::new(0));
        let start_ns = Arc::new(AtomicU64::new(0));
        let busy_ns = Arc::new(AtomicU64::new(0));
        // A step reads the clock twice: at its start and at its end.
        let (c, s0) = (cost.clone(), start_ns.clone());
        let mut end = false;
        let clock = Box::new(move || {
            let at = s0.load(Ordering::SeqCst) + if end { c.load(Ordering::SeqCst) } else { 0 };
            end = !end;
            at as f64 * 1e-9
        });
        let mut sim = Simulation::with_clock(&sc, clock).unwrap();
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get()) as f64;
        let (s1, c1, b) = (start_ns.clone(), cost.clone(), busy_ns.clone());
        let mut last: Option<f64> = None;
        // Read at the end of a step.
        sim.set_idle_source(Box::new(move || {
            let now = (s1.load(Ordering::SeqCst) + c1.load(Ordering::SeqCst)) as f64 * 1e-9;
            let ours = b.swap(0, Ordering::SeqCst) as f64 * 1e-9;
            let from = last.replace(now)?;
            let load = (now.min(load_off) - from.max(load_on)).max(0.0);
            (now > from).then(|| (cores - (load + ours) / (now - from)).max(0.0))
        }));
        LoadedBox {
            sim,
            cost,
            start_ns,
            busy_ns,
            paced,
            now_ns: 0,
            t: 0.0,
        }
    }

    /// Steps until clock time `end`, each costing `per(threads, t)` ns per
    /// fluid particle (`threads` the solver's count, `t` the clock before
    /// the step); returns (clock, target) after every step whose target is
    /// not the one at the start.
    fn run_until(&mut self, end: f64, per: impl Fn(usize, f64) -> f64) -> Vec<(f64, usize)> {
        let target = self.sim.target_count();
        let mut changes = Vec::new();
        while self.t < end {
            let r = self.step(per(self.sim.solver().threads(), self.t));
            if r.target_particles != target {
                changes.push((self.t, r.target_particles));
            }
        }
        changes
    }

    /// One step costing `per` ns of clock per fluid particle, 1 µs after
    /// the last one ended (paced: at the next tick of dt).
    fn step(&mut self, per: f64) -> adaptive_sph::SimReport {
        let c = (per * self.sim.solver().fluid().len() as f64) as u64;
        let threads = self.sim.solver().threads() as u64;
        self.cost.store(c, Ordering::SeqCst);
        let start = self.now_ns + 1_000;
        self.start_ns.store(start, Ordering::SeqCst);
        self.busy_ns.fetch_add(c * threads, Ordering::SeqCst);
        let r = self.sim.step().unwrap();
        self.now_ns = start + c;
        if self.paced {
            let tick = (self.sim.solver().params().dt * 1e9) as u64;
            self.now_ns = self.now_ns.div_ceil(tick) * tick;
        }
        self.t = self.now_ns as f64 * 1e-9;
        r
    }
}

/// Regression (the `sph realtime` hog run of 2026-12-22 whose count was cut
/// 2 s after the busy process ended): on one thread after a load, the load
/// goes, and at the same moment the one-thread step becomes dearer than the
/// budget (the shared machine's speed moves by that much). The thread
/// choice probes two threads before the planner can cut, and the count is
/// never changed. Synthetic clock, per particle and step: two threads
/// 0.5 µs (2.5 µs under the load), one thread 0.75 µs (1.2 µs after the
/// load: 0.96 ms, over 0.9 dt); 800 particles, budget 0.8 of dt = 1 ms. The
/// idle source reads like /proc/stat: the idle share of the clock time
/// since its last call. Checked: with the idle CPU read once a second and
/// two idle samples needed, the planner cut to 671 0.9 s after the load
/// went; with no idle core after the load, the same cut.
#[test]
fn a_load_that_goes_while_one_thread_is_over_budget_is_probed_not_cut() {
    if one_core() {
        return; // no thread choice to test
    }
    let (load_on, load_off, end) = (6.0, 14.0, 22.0);
    let mut m = LoadedBox::new(0.2, load_on, load_off);
    let per =
        |threads: usize, t: f64| match (threads, (load_on..load_off).contains(&t), t >= load_off) {
            (1, _, false) => 0.75e3,
            (1, _, true) => 1.2e3,
            (_, true, _) => 2.5e3,
            _ => 0.5e3,
        };
    let mut changes = m.run_until(load_off, per);
    let threads_at_off = m.sim.solver().threads();
    changes.extend(m.run_until(end, per));
    assert_eq!(threads_at_off, 1, "the load moved the choice to one thread");
    assert_eq!(changes.first(), None, "no change of the count");
    assert_eq!(m.sim.solver().threads(), 2, "back on two threads");
}

/// Clock time of the next step that ran on `threads`
/// threads, stepping until `end` at `per(threads, t)` ns per particle.
fn first_on(
    m: &mut LoadedBox,
    threads: usize,
    end: f64,
    per: impl Fn(usize, f64) -> f64,
) -> Option<f64> {
    while m.t < end {
        m.step(per(m.sim.solver().threads(), m.t));
        if m.sim.solver().threads() == threads {
            return Some(m.t);
        }
    }
    None
}

/// Regression (`sph realtime --hog 15:35`, 2026-12-24, 24 runs): two
/// threads came back 0.24–2.7 s after the busy process left, with the idle
/// CPU read once a second and two idle samples needed, and the count's
/// growth back waited for them. On fewer threads than cores it is now read
/// every `FEWER_THREADS_IDLE_PERIOD`. Synthetic clock, per particle and
/// step: two threads 0.5 µs (2.5 µs under the load), one thread 0.75 µs
/// (0.6 ms at 800, inside the budget); the load over [6, 14) s. The probe
/// of two threads starts 0.50 s after the load's end (two 0.25-s
/// samples), checked against 1 s; read once a second, it started after
/// 2.0 s. The probe is then kept.
#[test]
fn two_threads_come_back_within_a_second_of_a_load_going() {
    if one_core() {
        return; // no thread choice to test
    }
    let (load_on, load_off) = (6.0, 14.0);
    let mut m = LoadedBox::new(2.0, load_on, load_off);
    let per = move |threads: usize, t: f64| match (threads, (load_on..load_off).contains(&t)) {
        (1, _) => 0.75e3,
        (_, true) => 2.5e3,
        _ => 0.5e3,
    };
    m.run_until(load_off, per);
    assert_eq!(
        m.sim.solver().threads(),
        1,
        "the load moved the choice to one thread"
    );
    // the probe's first step runs on two threads; the switch is kept after it
    let back = first_on(&mut m, 2, load_off + 5.0, per).expect("two threads probed");
    m.run_until(back + 0.4, per);
    assert_eq!(
        m.sim.solver().threads(),
        2,
        "the probe of two threads was kept"
    );
    assert!(
        back - load_off < 1.0,
        "two threads probed {:.2} s after the load went",
        back - load_off
    );
}

/// Regression (`sph realtime --hog 15:35`, 2026-12-24, 24 runs): when a
/// busy process came, two threads' steps cost 2–8 ms against 0.57 ms, and
/// one thread was probed a median 0.21 s later (0.05–1.2 s), when the
/// planner's filtered cost said so, with up to 0.15 s of simulated time
/// owed by then. Now the fifth such step in a row starts the probe
/// (`threads::BURST_STEPS`).
/// Synthetic clock, per particle and step: two threads 0.5 µs (2.5 µs
/// under the load: 2 ms at 800, 5× the base and over dt), one thread
/// 0.6 µs; the load from 6 s on. The probe of one thread starts 10 ms
/// after the load came (5 steps of 2 ms), checked against 20 ms; without
/// the rule, after 0.31 s.
#[test]
fn a_busy_process_on_two_threads_is_probed_within_five_steps() {
    if one_core() {
        return; // no thread choice to test
    }
    let load_on = 6.0;
    let mut m = LoadedBox::new(2.0, load_on, f64::INFINITY);
    let per = move |threads: usize, t: f64| match (threads, t >= load_on) {
        (1, _) => 0.6e3,
        (_, true) => 2.5e3,
        _ => 0.5e3,
    };
    assert_eq!(
        first_on(&mut m, 1, load_on, per),
        None,
        "two threads before the load"
    );
    let one = first_on(&mut m, 1, load_on + 2.0, per).expect("one thread probed");
    assert!(
        one - load_on < 0.02,
        "one thread probed {:.3} s after the load came",
        one - load_on
    );
}

/// Regression (`sph realtime --hog 15:35`, 2026-12-24: a busy process came,
/// the filtered two-thread cost passed the danger line 0.66 s later, and
/// the planner cut 1856 to 1004 at the loaded two-thread level before any
/// step was far behind and before one thread was tried): a cut due on
/// several threads waits for a probe of one thread. Synthetic clock, per
/// particle and step: two threads 0.5 µs (1.15 µs under the load: 0.92 ms
/// at 800, over the danger line 0.9 dt but not far behind), one thread
/// 0.6 µs (0.48 ms, inside the budget of 0.8 ms); the load from 6 s on.
/// One thread, and the count never changed. Checked: without the probe
/// first, a cut to 655 2.0 s into the load, still on two threads.
#[test]
fn a_cut_due_on_two_threads_under_a_new_load_probes_one_thread_first() {
    if one_core() {
        return; // no thread choice to test
    }
    let (load_on, end) = (6.0, 14.0);
    let mut m = LoadedBox::new(2.0, load_on, f64::INFINITY);
    let changes = m.run_until(end, |threads, t| match (threads, t >= load_on) {
        (1, _) => 0.6e3,
        (_, true) => 1.15e3,
        _ => 0.5e3,
    });
    assert_eq!(changes.first(), None, "no change of the count");
    assert_eq!(m.sim.solver().threads(), 1, "on one thread under the load");
}

/// Measured under a busy process (`sph realtime --hog 20:40`, 2026-12-24):
/// between the switch to one thread and the cut it called for 0.5–0.7 s
/// passed, every step late, while the planner filtered fresh steps; the
/// probe had just measured 250 of them. The kept probe's steps are now the
/// planner's first. Synthetic clock, per particle and step: two threads
/// 0.5 µs (2.5 µs under the load), one thread 1.06 µs (0.85 ms at 800,
/// over the budget of 0.8 ms, under the danger line); the load from 6 s
/// on. The cut comes at the first look after the switch (the probe's 250
/// steps are the `FAR_BEHIND_AFTER` a look after a switch waits for).
/// Checked: without the probe's steps, 0.212 s (250 fresh steps at 0.85
/// ms); before a look after a switch waited only `FAR_BEHIND_AFTER` (in
/// danger only), the filter's 500 fresh steps took 0.43 s.
#[test]
fn a_kept_probe_of_one_thread_is_the_planners_first_quarter_second() {
    if one_core() {
        return; // no thread choice to test
    }
    let (load_on, end) = (6.0, 12.0);
    let mut m = LoadedBox::new(2.0, load_on, f64::INFINITY);
    let target = m.sim.target_count();
    let mut on_one = None;
    let mut cut = None;
    while m.t < end && cut.is_none() {
        let loaded = m.t >= load_on;
        let per = match (m.sim.solver().threads(), loaded) {
            (1, _) => 1.06e3,
            (_, true) => 2.5e3,
            _ => 0.5e3,
        };
        let r = m.step(per);
        let c = m.sim.thread_chooser().unwrap();
        if on_one.is_none() && (c.current(), c.probing()) == (1, false) {
            on_one = Some(m.t);
        }
        if r.target_particles != target {
            cut = Some((m.t, r.target_particles));
        }
    }
    let on_one = on_one.expect("the load moved the choice to one thread");
    let (at, to) = cut.expect("a cut under the load");
    assert!(to < target, "{to}");
    // 0.001 s (the next step) with the probe's steps, 0.212 s without
    assert!(
        at - on_one < 0.1,
        "cut {:.3} s after the switch",
        at - on_one
    );
}

/// Regression (the `sph realtime` hog runs of 2026-12-23, the count 18–33 %
/// low for 8–20 s after the busy process ended): a probe of two threads
/// that was kept already ran on two threads, and the simulation read the
/// switch's direction from the solver's thread count, so every switch back
/// to more threads was taken for a load that came. The growth back by the
/// count's own cost before the load never ran, and the growth that did
/// needed the model's count 20 % above the count. Synthetic clock, per
/// particle and step: two threads 0.5 µs (2.5 µs under the load), one
/// thread 1.05 µs (840 µs at 800 particles, over the budget of 0.8 ms),
/// 1.12 µs from 2 s into the load on (so that one thread cannot grow
/// back: a level that rose after the cut, as measured under a busy
/// process); paper box, 800 particles, T_b 2 s (the default), the
/// load from 6 s to 14 s. Under it: one thread and one cut, to what holds
/// 0.9 of the budget (686). After it: two threads, and back to 800, which
/// held 0.4 ms before the load, as soon as two one-second windows on two
/// threads are in and the transition is predicted to hold (checked: with
/// the direction read from the solver, 800 came back 9.2 s after the
/// switch instead of 3.0 s).
#[test]
fn a_kept_probe_of_more_threads_is_the_load_gone() {
    if one_core() {
        return; // no thread choice to test
    }
    let (load_on, load_off, end) = (6.0, 14.0, 26.0);
    let mut m = LoadedBox::new(2.0, load_on, load_off);
    let mut changes = Vec::new();
    let mut back_on_two = None;
    let mut target = m.sim.target_count();
    while m.t < end {
        let t = m.t;
        let loaded = (load_on..load_off).contains(&t);
        let per = match (m.sim.solver().threads(), loaded) {
            (1, _) if t < load_on + 2.0 => 1.05e3,
            (1, _) => 1.12e3,
            (_, true) => 2.5e3,
            _ => 0.5e3,
        };
        let r = m.step(per);
        let chosen = m.sim.thread_chooser().map(|c| (c.current(), c.probing()));
        if m.t > load_off && back_on_two.is_none() && chosen == Some((2, false)) {
            back_on_two = Some(m.t);
        }
        if r.target_particles != target {
            target = r.target_particles;
            changes.push((m.t, target));
        }
    }
    let back = back_on_two.expect("back on two threads after the load");
    assert_eq!(changes.len(), 2, "one cut, one growth back: {changes:?}");
    let (cut_at, cut_to) = changes[0];
    assert!(
        (load_on..load_on + 2.0).contains(&cut_at) && cut_to < 720,
        "the cut under the load: {changes:?}"
    );
    // Two one-second windows on two threads, the filter's half second and
    // the decision's alignment to them: 3.0 s here; 4 s leaves a window's
    // slack, and the bug's 9.2 s (the growth waited for the model's count
    // to clear 1.2 times the count) fails it.
    let (grew_at, grew_to) = changes[1];
    assert_eq!(grew_to, 800, "back to the count before the load");
    assert!(
        grew_at > back && grew_at - back < 4.0,
        "growth back {:.2} s after the switch: {changes:?}",
        grew_at - back
    );
}

/// Regression (the `sph realtime` hog runs of 2026-12-23 whose first cut
/// went to 0.25–0.37 of the count): /proc/stat's idle CPU counted this
/// simulation's own idle time. One thread that steps for a third of each
/// tick leaves two thirds of its core idle, a busy process on the other
/// core does not hide that, and two threads were probed under the load
/// every 5 s (each aborted, with late steps). Synthetic clock, paced at
/// the ticks of dt = 1 ms, per particle and step: two threads 0.2 µs
/// (2.5 µs under the load: real time lost), one thread 0.35 µs (0.28 ms at
/// 800, the machine's idle CPU 0.72 cores under the load, all of it ours);
/// the load from 3 s to 15 s. The load moves the choice to one thread, no
/// probe of two threads runs until it goes (checked: with the machine's
/// figure, the idle probes came), and two threads are back after it.
#[test]
fn the_simulations_own_idle_time_does_not_bring_a_probe_under_a_load() {
    if one_core() {
        return; // no thread choice to test
    }
    let (load_on, load_off, end) = (3.0, 15.0, 22.0);
    let mut m = LoadedBox::with_pace(2.0, load_on, load_off, true);
    let mut on_one_at = None;
    let mut probes_under_load = 0;
    let mut was_probing = false;
    while m.t < end {
        let t = m.t;
        let loaded = (load_on..load_off).contains(&t);
        let per = match (m.sim.solver().threads(), loaded) {
            (1, _) => 0.35e3,
            (_, true) => 2.5e3,
            _ => 0.2e3,
        };
        m.step(per);
        let c = m.sim.thread_chooser().unwrap();
        if loaded && on_one_at.is_none() && (c.current(), c.probing()) == (1, false) {
            on_one_at = Some(m.t);
        }
        if on_one_at.is_some() && loaded && c.probing() && !was_probing {
            probes_under_load += 1;
        }
        was_probing = c.probing();
    }
    let on_one = on_one_at.expect("the load moved the choice to one thread");
    // 1.17 s after the load here (the far-behind look, then the probe of
    // one thread); 2 s is slack for that, not the point of the test
    assert!(on_one < load_on + 2.0, "on one thread at {on_one:.2} s");
    assert_eq!(probes_under_load, 0, "probes of two threads under the load");
    assert_eq!(m.sim.solver().threads(), 2, "back on two threads after it");
}

/// Regression (2026-12-22): two arms restored from one checkpoint (the
/// paper's reproduction runs every arm so) stepped other bits: the
/// neighbour lists built for the state the first arm left were kept for
/// the restored one, and the checkpoint did not hold the solver's
/// `packing_ratio` (`pressure_gain: packing`), so the second
/// arm started with the ratio the first had left. Now the same bits, for
/// both gains.
#[test]
fn two_arms_from_one_checkpoint_step_the_same_bits() {
    use adaptive_sph::params::PressureGain;
    for gain in [PressureGain::Packing, PressureGain::Lattice] {
        let mut sc = paper_box(0.0);
        sc.adaptation.enabled = false;
        sc.solver.pressure_gain = gain;
        let mut sim = Simulation::new(&sc).unwrap();
        for _ in 0..200 {
            sim.step().unwrap();
        }
        let c = sim.checkpoint().unwrap();
        let arm = |sim: &mut Simulation| {
            sim.restore(&c);
            for _ in 0..100 {
                sim.step().unwrap();
            }
            let f = sim.solver().fluid();
            let mut bits: Vec<u64> = f
                .pos
                .iter()
                .chain(&f.vel)
                .flat_map(|v| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
                .collect();
            bits.push(sim.solver().packing_ratio().to_bits());
            bits
        };
        let first = arm(&mut sim);
        let second = arm(&mut sim);
        assert!(
            first == second,
            "{gain:?}: the second arm stepped other bits"
        );
    }
}

/// The calibration times one thread too where the thread choice can run
/// (`threads` 0 on several cores), the prior the planner uses after a
/// switch to one thread, and not where it cannot (`threads` 1). The same
/// counts in both; one thread's cost per step is positive and finite, and
/// its fit's cost per work unit too (the fit falls back to the mean cost
/// per unit when the timings are too noisy to show a slope).
#[test]
fn the_calibration_times_one_thread_where_the_thread_choice_runs() {
    let mut sc = paper_box(2.0);
    sc.adaptation.enabled = true;
    sc.solver.threads = 0;
    let cal = adaptive_sph::adapt::calibrate::calibrate(&sc).unwrap();
    if one_core() {
        assert!(cal.coefficients_one.is_none() && cal.timed_one.is_empty());
    } else {
        let counts: Vec<usize> = cal.timed.iter().map(|t| t.0).collect();
        let counts_one: Vec<usize> = cal.timed_one.iter().map(|t| t.0).collect();
        assert_eq!(counts, counts_one);
        assert!(cal.timed_one.iter().all(|t| t.1 > 0.0 && t.1.is_finite()));
        let one = cal.coefficients_one.expect("one thread's fit");
        assert!(one.b > 0.0 && one.b.is_finite() && one.c >= 0.0, "{one:?}");
        assert!(cal.summary().contains("(one thread: "), "{}", cal.summary());
    }
    sc.solver.threads = 1;
    let cal = adaptive_sph::adapt::calibrate::calibrate(&sc).unwrap();
    assert!(cal.coefficients_one.is_none() && cal.timed_one.is_empty());
}
