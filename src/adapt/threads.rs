//! The thread choice: with `threads` at 0 (auto), the simulation runs on
//! all cores or on one, whichever measures faster now. Another process on
//! a core makes a many-thread step wait for its preempted worker at every
//! parallel section (a time slice, milliseconds), and then one thread is
//! faster; on a quiet machine all cores are. Pure: fed each steady step's
//! cost per unit of work, it asks for short probes of the other count and
//! keeps the faster one. Tests drive it with synthetic costs.

/// Steps a probe measures (after `PROBE_WARMUP`): a quarter second at
/// dt = 1 ms, short enough that a probe of the slow choice costs a few
/// late steps at most.
pub const PROBE_STEPS: u64 = 250;
/// Steps of a probe not measured (the new pool's first sections).
pub const PROBE_WARMUP: u64 = 10;
/// A probe ends early when its steps cost this many times the base: the
/// choice is clearly worse and every step of it is late.
pub const PROBE_ABORT: f64 = 2.0;
/// The other count must be this much cheaper to be kept [-]: probes of
/// equal choices then do not flip the count back and forth on noise.
pub const SWITCH_MARGIN: f64 = 0.1;
/// The same for a probe of more threads that idle cores brought
/// (`idle_hint`, `over_budget_idle`) [-]: the idle cores say the contention
/// went, and on a quiet machine all cores are the choice, so the probe is
/// kept unless it measured slower. (With 0.1, two threads came back 12 and
/// 16 s after a busy process left in two `sph realtime` hog runs, the
/// probes before not kept; in another a probe 2 s after the load measured
/// two threads at 0.896 of one thread's cost at 1372 particles, where two
/// threads pay least, kept by a hair.)
pub const IDLE_SWITCH_MARGIN: f64 = 0.0;
/// Wall time between probes on a steady run [s]; doubled after each probe
/// that kept the count, up to `MAX_PROBE_PERIOD`.
pub const PROBE_PERIOD: f64 = 30.0;
pub const MAX_PROBE_PERIOD: f64 = 240.0;
/// Steps that the base (the current choice's cost per unit of work)
/// averages over.
const BASE_STEPS: f64 = 250.0;
/// On fewer threads than cores: this much idle CPU on the cores the
/// simulation leaves unused [fraction of each; `others_idle`] in two
/// one-second samples in a row means the contention went away, and the
/// next probe comes at once.
pub const IDLE_FOR_PROBE: f64 = 0.6;
/// Probes because real time is lost come at most this often [s]: when
/// one thread is no faster, the count has to be cut, and the planner needs
/// the steps in between.
pub const FAR_PROBE_MIN: f64 = 10.0;
/// Idle-triggered probes come at most this often [s].
pub const IDLE_PROBE_MIN: f64 = 5.0;
/// On fewer threads than cores, the machine's idle CPU is read this often
/// [s] (on all cores, once a second): two idle samples in a row bring the
/// probe of more threads (`idle_hint`), and a cut the planner is about to
/// make sees whether the other cores are free now (`over_budget_idle`; a
/// load that has just gone would otherwise be cut for). Read once a
/// second, two threads came back 0.24–2.7 s after a busy process left
/// (`sph realtime --hog 15:35`, 24 runs), and the growth back waited.
pub const FEWER_THREADS_IDLE_PERIOD: f64 = 0.25;
/// On more than one thread: this many steps in a row, each over dt and
/// over `BURST_FACTOR` times the base, probe one thread at once (as a
/// far-behind probe). A busy process arriving on a core made two threads'
/// steps cost 2–8 ms against 0.57 ms, and the probe waited for the
/// planner's filtered cost: a median 0.21 s of such steps (0.05–1.2 s),
/// up to 0.15 s of simulated time owed when one thread took over, each
/// owed millisecond paid back later at a few late steps. A single slow
/// step (a page fault, a short preemption) does not start it.
pub const BURST_STEPS: u32 = 5;
/// See [`BURST_STEPS`] [-].
pub const BURST_FACTOR: f64 = 3.0;
/// Steady steps the base needs before a burst is read against it.
const BURST_BASE_STEPS: f64 = 50.0;

/// Where the thread choice reads the machine's idle CPU [cores], about once
/// a second: `machine_idle()` in a live run; tests on a synthetic clock give
/// their own (the machine's real idle time would make them depend on it).
pub type IdleSource = Box<dyn FnMut() -> Option<f64> + Send>;

/// The machine's idle CPU since the last call, from /proc/stat.
pub fn machine_idle() -> IdleSource {
    let mut m = IdleMeter::default();
    Box::new(move || m.sample())
}

/// The machine's idle CPU between two samples [cores], from /proc/stat
/// (Linux; None elsewhere or before the second sample).
#[derive(Debug, Default)]
pub struct IdleMeter {
    last: Option<(u64, u64)>,
}

impl IdleMeter {
    pub fn sample(&mut self) -> Option<f64> {
        let text = std::fs::read_to_string("/proc/stat").ok()?;
        let line = text.lines().next()?;
        let v: Vec<u64> = line
            .split_whitespace()
            .skip(1)
            .filter_map(|x| x.parse().ok())
            .collect();
        if v.len() < 4 {
            return None;
        }
        // user nice system idle iowait irq softirq steal (guest is in user)
        let idle = v[3] + v.get(4).copied().unwrap_or(0);
        let total: u64 = v.iter().take(8).sum();
        let prev = self.last.replace((idle, total));
        let (pi, pt) = prev?;
        let dt = total.checked_sub(pt)?;
        if dt == 0 {
            return None;
        }
        let cores = crate::solver::available_cores() as f64;
        Some(idle.saturating_sub(pi) as f64 / dt as f64 * cores)
    }
}

/// The idle CPU of the cores the simulation leaves to others [cores]: the
/// machine's idle CPU over a window of `window` seconds less this
/// simulation's own idle time on the `threads` it runs on, which a step
/// keeps busy for `stepping` thread-seconds of the window (every thread of
/// a step's pool is busy while it runs: the idle ones poll).
///
/// /proc/stat cannot tell whose core is idle: one thread that steps for a
/// third of each tick leaves two thirds of its core idle, which a busy
/// process on the other core then does not hide, and two threads were
/// probed under the load. Steps on more threads than `threads` in the
/// window (a probe's) only make the own idle time smaller, so the
/// correction errs towards the machine's figure. Not finite or no window:
/// the machine's figure.
pub fn others_idle(machine_idle: f64, threads: usize, window: f64, stepping: f64) -> f64 {
    if !(window > 0.0 && window.is_finite() && stepping.is_finite()) {
        return machine_idle;
    }
    let own = (threads as f64 - stepping / window).clamp(0.0, threads as f64);
    (machine_idle - own).max(0.0)
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Probe {
    from: usize,
    to: usize,
    /// How much cheaper `to` must measure to be kept [-].
    margin: f64,
    base: f64,
    sum: f64,
    steps: u64,
}

/// What a step did to the thread choice.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ThreadEvent {
    /// Run the next steps on this many threads (a probe starts or ends).
    Use(usize),
    /// The choice moved from `from` threads to `to` (a probe ended and
    /// its count was kept, or one thread was forced): the cost level
    /// changed. Both counts are given because a probe already runs on `to`
    /// when it is kept, so the solver's thread count no longer tells the
    /// direction.
    Switched { from: usize, to: usize },
}

/// The chooser.
#[derive(Debug, Clone)]
pub struct ThreadChooser {
    max: usize,
    current: usize,
    base: Option<f64>,
    base_steps: f64,
    probe: Option<Probe>,
    next_probe: f64,
    period: f64,
    /// Probes run and switches made since the start.
    pub probes: u64,
    pub switches: u64,
    idle_seen: u32,
    /// The next scheduled probe was brought forward by idle cores.
    idle_due: bool,
    last_idle_probe: f64,
    last_far: f64,
    /// Slow steps in a row on more than one thread (`BURST_STEPS`), and
    /// the sum of their costs per unit.
    burst: u32,
    burst_sum: f64,
}

impl ThreadChooser {
    /// Chooses between 1 and `max` threads, starting on `max`; the first
    /// probe comes `PROBE_PERIOD` after `now`.
    pub fn new(max: usize, now: f64) -> ThreadChooser {
        let max = max.max(1);
        ThreadChooser {
            max,
            current: max,
            base: None,
            base_steps: 0.0,
            probe: None,
            next_probe: now + PROBE_PERIOD,
            period: PROBE_PERIOD,
            probes: 0,
            switches: 0,
            idle_seen: 0,
            idle_due: false,
            last_idle_probe: f64::NEG_INFINITY,
            last_far: f64::NEG_INFINITY,
            burst: 0,
            burst_sum: 0.0,
        }
    }

    /// The idle CPU of the cores left unused since the last sample [cores;
    /// `others_idle`]: on fewer threads than cores, two such samples with
    /// the unused cores mostly idle bring the next probe forward (the
    /// contention is gone).
    pub fn idle_hint(&mut self, idle_cores: f64, now: f64) {
        if self.probe.is_some() || self.current >= self.max {
            self.idle_seen = 0;
            return;
        }
        if self.unused_cores_idle(idle_cores) {
            self.idle_seen += 1;
        } else {
            self.idle_seen = 0;
        }
        if self.idle_seen >= 2 && now - self.last_idle_probe >= IDLE_PROBE_MIN {
            self.last_idle_probe = now;
            self.idle_seen = 0;
            self.idle_due = true;
            self.next_probe = self.next_probe.min(now);
        }
    }

    /// On fewer threads than cores with the cost over the budget: the idle
    /// CPU of the unused cores since the last sample [cores;
    /// `others_idle`]. If the unused cores are mostly idle, more threads
    /// are probed at once (one sample is enough: the alternative is a cut,
    /// which disturbs the fluid and takes tens of seconds to grow back), at
    /// most every `IDLE_PROBE_MIN`.
    pub fn over_budget_idle(&mut self, idle_cores: f64, now: f64) -> Option<ThreadEvent> {
        if self.probe.is_some() || self.current >= self.max {
            return None;
        }
        if !self.unused_cores_idle(idle_cores) || now - self.last_idle_probe < IDLE_PROBE_MIN {
            return None;
        }
        self.last_idle_probe = now;
        self.idle_seen = 0;
        self.idle_due = true;
        self.start_probe(now)
    }

    /// Whether `idle_cores` of idle CPU means the cores this choice leaves
    /// unused are mostly idle (`IDLE_FOR_PROBE` of each).
    fn unused_cores_idle(&self, idle_cores: f64) -> bool {
        idle_cores >= IDLE_FOR_PROBE * (self.max - self.current) as f64
    }

    /// The thread count in use.
    pub fn current(&self) -> usize {
        self.current
    }

    /// Whether a probe runs (its steps are not the current choice's).
    pub fn probing(&self) -> bool {
        self.probe.is_some()
    }

    fn other(&self) -> usize {
        if self.current == self.max {
            1
        } else {
            self.max
        }
    }

    fn start_probe(&mut self, now: f64) -> Option<ThreadEvent> {
        let base = self.base?;
        if self.max == 1 {
            return None;
        }
        let to = self.other();
        // idle cores bring probes of more threads only (see idle_hint)
        let margin = if std::mem::take(&mut self.idle_due) && to > self.current {
            IDLE_SWITCH_MARGIN
        } else {
            SWITCH_MARGIN
        };
        self.probe = Some(Probe {
            from: self.current,
            to,
            margin,
            base,
            sum: 0.0,
            steps: 0,
        });
        self.probes += 1;
        self.current = to;
        self.next_probe = now + self.period;
        Some(ThreadEvent::Use(to))
    }

    /// Real time is lost on more than one thread: probe one thread now
    /// (contention makes a many-thread step wait for preempted workers).
    /// `recent` is the cost per unit of work of the last steps: the probe
    /// is held against it, not against the base from before the slowdown
    /// (which slow steps move only a little per step).
    pub fn far_behind(&mut self, now: f64, recent: f64) -> Option<ThreadEvent> {
        if self.probe.is_some() || self.current == 1 || now - self.last_far < FAR_PROBE_MIN {
            return None;
        }
        self.last_far = now;
        if recent.is_finite() && recent > 0.0 {
            self.base = Some(self.base.map_or(recent, |b| b.max(recent)));
        }
        self.start_probe(now)
    }

    /// Real time is lost badly while no probe can run (in a transition):
    /// one thread from now on, until a probe says otherwise.
    pub fn force_one(&mut self, now: f64) -> Option<ThreadEvent> {
        if self.current == 1 {
            return None;
        }
        let from = match self.probe.take() {
            // a probe of more threads from one: it fails, one thread stays
            Some(p) if p.from == 1 => {
                self.current = 1;
                self.period = (self.period * 2.0).min(MAX_PROBE_PERIOD);
                self.next_probe = now + self.period;
                return Some(ThreadEvent::Use(1));
            }
            Some(p) => p.from,
            None => self.current,
        };
        self.current = 1;
        self.base = None;
        self.base_steps = 0.0;
        self.switches += 1;
        self.period = PROBE_PERIOD;
        self.next_probe = now + self.period;
        Some(ThreadEvent::Switched { from, to: 1 })
    }

    /// Whether a cut for lost real time should wait: more than one thread
    /// runs and no far-behind probe ran lately (one thread may be the cure).
    pub fn should_probe_first(&self, now: f64) -> bool {
        self.max > 1
            && (self.probe.is_some() || (self.current > 1 && now - self.last_far >= FAR_PROBE_MIN))
    }

    /// Forgets the base (the count changed: the cost per unit of work is
    /// another).
    pub fn restart(&mut self) {
        if self.probe.is_none() {
            self.base = None;
            self.base_steps = 0.0;
            self.burst = 0;
            self.burst_sum = 0.0;
        }
    }

    /// Counts a steady step on more than one thread that cost over dt
    /// (`limit`) and over `BURST_FACTOR` × the base; after `BURST_STEPS`
    /// in a row, a far-behind probe of one thread, held against their
    /// mean.
    fn burst(&mut self, norm: f64, now: f64, limit: f64) -> Option<ThreadEvent> {
        let slow = self.current > 1
            && self.base_steps >= BURST_BASE_STEPS
            && norm > limit
            && self.base.is_some_and(|b| norm > BURST_FACTOR * b);
        if !slow {
            self.burst = 0;
            self.burst_sum = 0.0;
            return None;
        }
        self.burst += 1;
        self.burst_sum += norm;
        if self.burst < BURST_STEPS {
            return None;
        }
        let recent = self.burst_sum / self.burst as f64;
        self.burst = 0;
        self.burst_sum = 0.0;
        self.far_behind(now, recent)
    }

    /// Feeds a steady step's cost per unit of work (cost over work units ×
    /// sub-steps) at clock time `now`; `limit` is that measure at a cost of
    /// dt: a probe whose steps cannot hold real time ends early.
    pub fn observe(&mut self, norm: f64, now: f64, limit: f64) -> Option<ThreadEvent> {
        if !norm.is_finite() || norm <= 0.0 {
            return None;
        }
        if let Some(mut p) = self.probe {
            p.steps += 1;
            if p.steps > PROBE_WARMUP {
                p.sum += norm;
            }
            let k = p.steps.saturating_sub(PROBE_WARMUP);
            let mean = if k > 0 { p.sum / k as f64 } else { 0.0 };
            let abort = k >= 20 && (mean > PROBE_ABORT * p.base || (mean > limit && mean > p.base));
            if k >= PROBE_STEPS || abort {
                self.probe = None;
                if !abort && mean < p.base * (1.0 - p.margin) {
                    self.current = p.to;
                    self.base = Some(mean);
                    self.base_steps = k as f64;
                    self.switches += 1;
                    self.period = PROBE_PERIOD;
                    self.next_probe = now + self.period;
                    return Some(ThreadEvent::Switched {
                        from: p.from,
                        to: p.to,
                    });
                }
                self.current = p.from;
                self.period = (self.period * 2.0).min(MAX_PROBE_PERIOD);
                self.next_probe = now + self.period;
                return Some(ThreadEvent::Use(p.from));
            }
            self.probe = Some(p);
            return None;
        }
        if let Some(ev) = self.burst(norm, now, limit) {
            return Some(ev);
        }
        self.base_steps += 1.0;
        let w = 1.0 / self.base_steps.min(BASE_STEPS);
        self.base = Some(match self.base {
            None => norm,
            Some(b) => b + w * (norm - b),
        });
        if now >= self.next_probe && self.base_steps >= BASE_STEPS {
            return self.start_probe(now);
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Feeds `steps` steps whose cost per unit depends on the thread count.
    fn run(
        c: &mut ThreadChooser,
        t: &mut f64,
        steps: usize,
        cost: impl Fn(usize) -> f64,
    ) -> Vec<ThreadEvent> {
        run_with_limit(c, t, steps, f64::INFINITY, cost)
    }

    /// The same with `limit` (the cost of dt, per unit).
    fn run_with_limit(
        c: &mut ThreadChooser,
        t: &mut f64,
        steps: usize,
        limit: f64,
        cost: impl Fn(usize) -> f64,
    ) -> Vec<ThreadEvent> {
        let mut ev = Vec::new();
        for _ in 0..steps {
            *t += 0.001;
            if let Some(e) = c.observe(cost(c.current()), *t, limit) {
                ev.push(e);
            }
        }
        ev
    }

    /// The idle CPU left to others: the machine's figure less this
    /// simulation's own idle share of its threads (exact sums of binary
    /// fractions, so compared exactly).
    #[test]
    fn others_idle_removes_the_simulations_own_idle_time() {
        // one thread busy a quarter of a 1-s window, a busy process on the
        // other core: the machine's 0.75 idle cores are all ours
        assert_eq!(others_idle(0.75, 1, 1.0, 0.25), 0.0);
        // the other core free as well
        assert_eq!(others_idle(1.75, 1, 1.0, 0.25), 1.0);
        // a probe's two-thread steps in the window: more busy time than one
        // thread holds, no own idle time, the machine's figure
        assert_eq!(others_idle(0.5, 1, 0.5, 0.75), 0.5);
        // never below zero (the machine's figure lags by a tick)
        assert_eq!(others_idle(0.25, 2, 1.0, 1.5), 0.0);
        // no window yet (the first sample), or one not finite
        assert_eq!(others_idle(0.5, 1, f64::INFINITY, 0.0), 0.5);
        assert_eq!(others_idle(0.5, 1, 0.0, 0.0), 0.5);
    }

    /// Quiet machine: two threads are 1.8x faster; every probe of one
    /// thread goes back, the probes back off, two threads stay. Probes at
    /// 30 s, then 60 s and 120 s after each failed one ended: 2 in 200 s.
    #[test]
    fn quiet_keeps_all_threads_and_backs_off() {
        let mut c = ThreadChooser::new(2, 0.0);
        let mut t = 0.0;
        let ev = run(&mut c, &mut t, 200_000, |n| if n == 2 { 1.0 } else { 1.8 });
        assert_eq!(c.current(), 2);
        assert_eq!(c.switches, 0);
        assert_eq!(c.probes, 2, "{ev:?}");
    }

    /// Contention: two threads become 3x slower than one; the far-behind
    /// probe switches to one at once; when the load goes, a later probe
    /// switches back.
    #[test]
    fn contention_moves_to_one_thread_and_back() {
        let mut c = ThreadChooser::new(2, 0.0);
        let mut t = 0.0;
        run(&mut c, &mut t, 1000, |n| if n == 2 { 1.0 } else { 1.8 });
        // load: two threads now cost 5.4, one 1.8
        run(&mut c, &mut t, 300, |n| if n == 2 { 5.4 } else { 1.8 });
        // the base moved a little towards 5.4; the probe is held against
        // what the last steps cost
        assert_eq!(c.far_behind(t, 5.4), Some(ThreadEvent::Use(1)));
        let ev = run(&mut c, &mut t, 400, |n| if n == 2 { 5.4 } else { 1.8 });
        assert_eq!(ev, vec![ThreadEvent::Switched { from: 2, to: 1 }]);
        assert_eq!(c.current(), 1);
        // the load goes: within a probe period, two threads are back
        let ev = run(&mut c, &mut t, 31_000, |n| if n == 2 { 1.0 } else { 1.8 });
        assert_eq!(
            ev.last(),
            Some(&ThreadEvent::Switched { from: 1, to: 2 }),
            "{ev:?}"
        );
        assert_eq!(c.current(), 2);
    }

    /// Feeds `steps` steps of cost `norm` with a limit (the cost of dt) of
    /// 1.5; returns the events.
    fn run_limited(
        c: &mut ThreadChooser,
        t: &mut f64,
        steps: usize,
        norm: f64,
    ) -> Vec<ThreadEvent> {
        run_with_limit(c, t, steps, 1.5, |_| norm)
    }

    /// The hog runs (2026-12-24): two threads' steps cost 2–8 ms against
    /// 0.57 ms when a busy process came, and one thread was probed only
    /// a median 0.21 s later (0.05–1.2 s), when the planner's filtered cost
    /// said so. Now the fifth such step in a row starts the probe, held
    /// against their cost.
    #[test]
    fn contention_is_probed_at_the_fifth_slow_step_not_after_the_filter() {
        let mut c = ThreadChooser::new(2, 0.0);
        let mut t = 0.0;
        assert!(run_limited(&mut c, &mut t, 1000, 0.57).is_empty());
        // four slow steps, then a normal one: noise, no probe
        assert!(run_limited(&mut c, &mut t, 4, 5.0).is_empty());
        assert!(run_limited(&mut c, &mut t, 1, 0.57).is_empty());
        assert!(run_limited(&mut c, &mut t, 4, 5.0).is_empty());
        assert_eq!(
            run_limited(&mut c, &mut t, 1, 5.0),
            vec![ThreadEvent::Use(1)]
        );
        // one thread at 1.0 per unit against the slow steps' 5.0: kept
        let ev = run_limited(
            &mut c,
            &mut t,
            PROBE_STEPS as usize + PROBE_WARMUP as usize,
            1.0,
        );
        assert_eq!(ev, vec![ThreadEvent::Switched { from: 2, to: 1 }]);
        assert_eq!(c.current(), 1);
    }

    /// Steps three times the base that still hold dt are the planner's
    /// business (a dearer flow), not contention's; nor is a burst read on
    /// one thread or against a base of a few steps.
    #[test]
    fn slow_steps_within_dt_or_on_one_thread_start_no_probe() {
        let mut c = ThreadChooser::new(2, 0.0);
        let mut t = 0.0;
        assert!(run_limited(&mut c, &mut t, 1000, 0.4).is_empty());
        assert!(run_limited(&mut c, &mut t, 100, 1.4).is_empty());
        let mut c = ThreadChooser::new(2, 0.0);
        assert!(run_limited(&mut c, &mut t, 20, 0.4).is_empty());
        assert!(run_limited(&mut c, &mut t, 10, 5.0).is_empty());
        let mut c = ThreadChooser::new(1, 0.0);
        assert!(run_limited(&mut c, &mut t, 1000, 0.4).is_empty());
        assert!(run_limited(&mut c, &mut t, 10, 5.0).is_empty());
    }

    /// A chooser that a load (two threads at 5.0 per unit, one at 1.8) moved
    /// to one thread through a far-behind probe, and its clock.
    fn moved_to_one_by_a_load() -> (ThreadChooser, f64) {
        let mut c = ThreadChooser::new(2, 0.0);
        let mut t = 0.0;
        run(&mut c, &mut t, 1000, |n| if n == 2 { 5.0 } else { 1.8 });
        c.far_behind(t, 5.0);
        run(&mut c, &mut t, 400, |n| if n == 2 { 5.0 } else { 1.8 });
        assert_eq!(c.current(), 1);
        (c, t)
    }

    /// On one thread with the other core idle for two seconds, the next
    /// probe comes at once instead of after the backed-off period.
    #[test]
    fn idle_cores_bring_the_probe_forward() {
        let (mut c, mut t) = moved_to_one_by_a_load();
        c.idle_hint(0.1, t); // the hog still runs
        c.idle_hint(0.9, t + 1.0);
        run(&mut c, &mut t, 1000, |n| if n == 2 { 1.0 } else { 1.8 });
        assert_eq!(c.current(), 1, "one idle sample is not enough");
        c.idle_hint(0.9, t);
        c.idle_hint(0.9, t + 1.0);
        let ev = run(&mut c, &mut t, 400, |n| if n == 2 { 1.0 } else { 1.8 });
        assert_eq!(
            ev.last(),
            Some(&ThreadEvent::Switched { from: 1, to: 2 }),
            "{ev:?}"
        );
    }

    /// Regression (`sph realtime` hog runs, 2026-12-24: two threads came
    /// back 12–16 s after a busy process left in two of seven runs; in
    /// another the probe 2 s after it measured two threads at 0.896 of one
    /// thread's cost, 1372 particles, kept by a hair): a probe of more threads that idle
    /// cores brought is kept when the more threads are any cheaper; a
    /// scheduled probe still needs `SWITCH_MARGIN`. Two threads here cost
    /// 0.95 of one. Checked: with `SWITCH_MARGIN` for both, the idle probe
    /// is not kept.
    #[test]
    fn a_probe_that_idle_cores_brought_is_kept_when_any_cheaper() {
        let cost = |n: usize| if n == 2 { 1.71 } else { 1.8 };
        let (mut c, mut t) = moved_to_one_by_a_load();
        // scheduled (the period after the switch to one thread): not kept
        let ev = run(&mut c, &mut t, 31_000, cost);
        assert_eq!(ev, vec![ThreadEvent::Use(2), ThreadEvent::Use(1)]);
        assert_eq!(c.current(), 1);
        // brought by idle cores: kept
        c.idle_hint(0.9, t - 1.0);
        c.idle_hint(0.9, t);
        let ev = run(&mut c, &mut t, 400, cost);
        assert_eq!(
            ev,
            vec![
                ThreadEvent::Use(2),
                ThreadEvent::Switched { from: 1, to: 2 }
            ]
        );
        assert_eq!(c.current(), 2);
    }

    /// One thread forced while a probe of two threads from one runs (a
    /// transition's steps too dear): the probe ends as a failed one, one
    /// thread stays, and no switch is reported (the planner would take it
    /// for a load that came).
    #[test]
    fn forcing_one_thread_during_a_probe_from_one_ends_the_probe() {
        let (mut c, mut t) = moved_to_one_by_a_load();
        c.idle_hint(0.9, t);
        c.idle_hint(0.9, t);
        let ev = run(&mut c, &mut t, 100, |n| if n == 2 { 1.0 } else { 1.8 });
        assert_eq!(ev.first(), Some(&ThreadEvent::Use(2)), "{ev:?}");
        assert!(c.probing());
        let switches = c.switches;
        assert_eq!(c.force_one(t), Some(ThreadEvent::Use(1)));
        assert_eq!((c.current(), c.probing()), (1, false));
        assert_eq!(c.switches, switches);
    }

    /// Runs a probe of one thread whose steps cost `one` (two threads cost
    /// 1) against `limit`; returns the probe's steps and the count kept.
    fn probe_of_one(one: f64, limit: f64) -> (u64, usize) {
        let mut c = ThreadChooser::new(2, 0.0);
        let mut t = 0.0;
        run(&mut c, &mut t, 1000, |_| 1.0);
        assert!(c.start_probe(t).is_some());
        let mut n = 0;
        while c.probing() {
            t += 0.001;
            c.observe(if c.current() == 1 { one } else { 1.0 }, t, limit);
            n += 1;
        }
        (n, c.current())
    }

    /// A probe of a much worse choice ends early (after 20 measured steps),
    /// not after PROBE_STEPS.
    #[test]
    fn a_bad_probe_aborts_early() {
        assert_eq!(probe_of_one(3.0, f64::INFINITY), (PROBE_WARMUP + 20, 2));
    }

    /// A probe whose steps cannot hold real time ends early even when it is
    /// less than twice as dear (the late steps it makes cost more than what
    /// it could find); one that can runs its full length.
    #[test]
    fn a_probe_over_dt_aborts_early() {
        assert_eq!(probe_of_one(1.7, 1.4), (PROBE_WARMUP + 20, 2));
        assert_eq!(probe_of_one(1.7, 2.0), (PROBE_WARMUP + PROBE_STEPS, 2));
    }
}
