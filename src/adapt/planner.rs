//! The model controller: a cost model of the step fitted online, and a
//! planner that picks the count whose steps hold the budget in the motion
//! the scene has shown, with a dwell after each transition and a dead band
//! sized from the measured noise of the cost. Pure: it is fed
//! [`CostSample`]s and the clock time, so tests drive it with synthetic
//! costs and a fake clock.
//!
//! The model (docs/realtime.md, "The cost model"):
//!
//! ```text
//! cost(w, s) = a + s · (c + b · w),   w = n · (1 + q)
//! ```
//!
//! with n the fluid count, q the listed neighbours per fluid particle
//! (fluid and boundary) and s the CFL sub-steps of the step: a is paid once
//! per step (the report, the list test), c once per sub-step (the parallel
//! sections' start-up), b per unit of work w (a particle or one of its
//! listed pairs) and sub-step. The coefficients are a ridge least-squares fit over bins of
//! steady steps keyed by (n, s), aged with a time constant, pulled towards
//! the start-up calibration where the data say nothing (one count only:
//! the split of a steady state's cost into a, c and b·n is then the
//! calibration's). The model gives the *shape*; the *level* is the filtered
//! measured cost at the current count, so a load step shows within the
//! filter time whatever the bins remember.
//!
//! Sub-steps and neighbours are planned for the motion the scene has shown:
//! the largest one-second means over the last `ENVELOPE_WINDOWS` seconds
//! (a growth's sub-steps also at least the calibration's preview of the
//! scene's motion, for the whole run), the sub-steps extrapolated to another count by the CFL's
//! velocity part, which grows as 1/h ∝ n^(1/3) (the sound-speed part c/h
//! is constant because β ∝ h²). A cut reacts to the level now; a growth
//! plans with the highest level of the same windows, so a cost that wanders
//! does not pull the count up and down after it (the spread of the level
//! is the dead band growth has to clear).
//! A transition's steps cost more than steady ones: their measured ratio to
//! the model is kept, and a growth is limited so that the transition too
//! holds real time.

use std::collections::VecDeque;

/// Seconds of one-second windows the sub-step envelope and the noise
/// estimate look back over.
pub const ENVELOPE_WINDOWS: usize = 20;
/// Time constant of the bins' ageing [s of clock time]: a minute of
/// history shapes the model, older steps fade.
pub const BIN_AGE_TAU: f64 = 60.0;
/// Weight of the calibration's coefficients in the fit, in steps at the
/// prior's cost level: a fiftieth of a second of data outweighs it where the
/// data say something, and it holds the directions they do not.
pub const PRIOR_WEIGHT: f64 = 20.0;
/// Work at which the per-unit feature is normalised.
const W_REF: f64 = 50_000.0;
/// The smallest dead band [-]: below 3 % a change costs more (a transition
/// disturbs the fluid for T_b) than it gains.
pub const MIN_DEAD_BAND: f64 = 0.03;
/// The dead band is this many standard deviations of the one-second cost
/// ratio (measured over predicted): a stationary cost leaves the band
/// about once in 370 windows (normal tails), and a decision needs two
/// windows on the same side (the filter), so noise alone hardly moves it.
pub const DEAD_BAND_SIGMAS: f64 = 3.0;
/// Far behind: a filtered cost above this fraction of dt cannot hold real
/// time. The planner then cuts at once, past `max_change`.
pub const FAR_BEHIND: f64 = 1.0;
/// Steady steps [s of dt] before far behind counts: a burst of other load
/// over the first tens of steps after a change is not lost real time (one
/// such burst, 1.9 ms steps for the first 40 of a run, made the thread
/// choice keep one thread and the planner cut a 2312 start to 1081).
pub const FAR_BEHIND_AFTER: f64 = 0.25;
/// After a switch to fewer threads (a load came), and until a cut has
/// answered it, the planner watches for a rise of the cost for this long
/// [s of clock time]: when the fast mean (about the last `FAST_STEPS`
/// steps) is over the filtered cost and over the budget and the dead band,
/// the next `FAST_STEPS` steps are averaged, and if their mean is over both
/// too, the planner decides at once at that cost, without waiting for the
/// filter or the decision period. Under a busy process one thread's steps
/// cost 0.62 ms for 0.4 s after the switch, then 0.94 ms against a 0.8 ms
/// budget; the look the switch allows had found no cut, and the filter and
/// the period held the cut back 0.66 s, every step late. (Decided at the
/// crossing itself, the fast mean still held part of the cost before the
/// rise, and a second cut followed on the synthetic plant.)
pub const LOAD_WATCH: f64 = 3.0;
/// Steps of the planner's fast mean (exponential over about 50 steps, a
/// running mean before) and of the watch's confirming mean.
pub const FAST_STEPS: u64 = 50;
/// A transition's dearest step may use this fraction of dt (it lasts T_b;
/// at 0.95 its steps' noise made a tenth of them late).
pub const TRANSITION_BUDGET: f64 = 0.9;
/// Transition steps' cost over the steady cost scaled by their work, before
/// one was measured [-]: what the work does not carry (the ramps, the
/// compensation term, the walls' volumes at a new h) made a whole transition
/// step 1.1–1.6 steady steps (docs/performance.md, "Transitions"), so the
/// upper end of what is left after the work's share.
pub const INITIAL_TRANSITION_RATIO: f64 = 1.3;
/// The largest transition ratio one step contributes [-].
pub const TRANSITION_RATIO_MAX: f64 = 2.5;
/// How long the memory of a cut forbids growing back over it [s] unless the
/// cost level falls below what it was at the cut.
pub const CUT_MEMORY: f64 = 60.0;
/// After a cut (one that real time forced, lost or a filtered cost above
/// [`DANGER`], or one the budget asked for), growth back towards the count
/// before it waits for this many one-second windows instead of
/// [`GROWTH_WINDOWS`], needs no dwell, and may pass `max_change`: that count
/// held real time before the load came, and the growth is capped at it, so
/// what the longer wait guards against (a level seen briefly under-stating
/// how it wanders, growth past anything measured) does not apply.
/// Measured before this rule: after a busy process left, the count stayed
/// 18–24 % below its count before it to the end of the run.
pub const RECOVERY_WINDOWS: usize = 2;
/// The first growth back towards the count before a cut needs the model's
/// count this far above the count [-]: a cut goes to what holds the budget
/// at the loaded level (when real time was lost, to 0.9 of it; at most
/// `max_change` otherwise), so while the load stays the model's count is 1–1.11× the count,
/// under this; when the load goes it is well above. Once one growth back has
/// run, the load is taken as gone and the next ones need the dead band.
pub const RECOVERY_MIN_GROWTH: f64 = 0.2;
/// How long the count before a cut is remembered [s].
pub const RECOVERY_MEMORY: f64 = 120.0;

/// One step as the planner sees it.
#[derive(Debug, Clone, Copy)]
pub struct CostSample {
    /// Compute time of the step [s].
    pub cost: f64,
    /// Fluid particles stepped (during a transition: all present).
    pub n: usize,
    /// CFL sub-steps.
    pub substeps: u32,
    /// Listed neighbour pairs of the fluid (fluid and boundary) [-].
    pub pairs: usize,
    /// Whether a transition ran in this step.
    pub transition: bool,
    /// Simulated time of the step [s].
    pub dt: f64,
}

/// Model coefficients: cost = a + s·(c + b·w) [s], w the work units.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Coefficients {
    /// Per step [s].
    pub a: f64,
    /// Per sub-step [s].
    pub c: f64,
    /// Per work unit (a particle or a listed pair) and sub-step [s].
    pub b: f64,
}

/// Sub-steps at count `m` when `s` were measured at count `n`: the
/// velocity part of the CFL number grows as 1/h ∝ n^(1/3) (taken as the
/// whole excess over one sub-step: an upper bound). The calibration and the
/// planner extrapolate with this one rule.
pub fn substeps_at(s: f64, n: f64, m: f64) -> f64 {
    1.0 + (s - 1.0).max(0.0) * (m / n.max(1.0)).cbrt()
}

/// Work units of a step: each particle once and each listed pair.
pub fn work(n: usize, pairs: usize) -> f64 {
    (n + pairs) as f64
}

impl Coefficients {
    /// Predicted cost of a step of `w` work units in `s` sub-steps [s].
    pub fn cost(&self, w: f64, s: f64) -> f64 {
        self.a + s * (self.c + self.b * w)
    }

    /// A neutral guess when nothing was measured: 6 ns per work unit and
    /// sub-step and 30 µs per sub-step, the order of what the default scene
    /// measures on a 2-core machine (about 48 listed pairs per particle:
    /// 0.3 µs per particle). Only the shape matters before data arrive: the
    /// level comes from the measured cost.
    pub fn guess() -> Coefficients {
        Coefficients {
            a: 0.0,
            c: 30e-6,
            b: 6e-9,
        }
    }
}

#[derive(Debug, Clone)]
struct Bin {
    n: usize,
    s: u32,
    /// Aged weight [steps].
    w: f64,
    /// Weighted mean cost [s].
    mean: f64,
    /// Weighted mean work units.
    work: f64,
    /// Clock time of the last update [s].
    t: f64,
}

/// The cost model: bins of steady steps and the ridge fit over them.
#[derive(Debug, Clone)]
pub struct CostModel {
    prior: Coefficients,
    coef: Coefficients,
    bins: Vec<Bin>,
    /// Last fit's weighted RMS relative error over the bins [-].
    fit_error: f64,
}

impl CostModel {
    pub fn new(prior: Coefficients) -> CostModel {
        CostModel {
            prior,
            coef: prior,
            bins: Vec::new(),
            fit_error: 0.0,
        }
    }

    pub fn coefficients(&self) -> Coefficients {
        self.coef
    }

    /// Forgets the measured bins (the prior stays).
    pub fn clear(&mut self) {
        self.bins.clear();
    }

    /// Plans from another prior from now on (the measured bins are
    /// forgotten: they were another machine state's).
    pub fn set_prior(&mut self, prior: Coefficients) {
        self.prior = prior;
        self.coef = prior;
        self.bins.clear();
    }

    /// Weighted RMS relative error of the last fit over its bins [-].
    pub fn fit_error(&self) -> f64 {
        self.fit_error
    }

    /// Adds a steady step of `work` units measured at clock time `now`.
    pub fn add(&mut self, n: usize, s: u32, work: f64, cost: f64, now: f64) {
        if !cost.is_finite() || cost <= 0.0 {
            return;
        }
        let bin = match self.bins.iter_mut().position(|b| b.n == n && b.s == s) {
            Some(i) => &mut self.bins[i],
            None => {
                // Bounded memory: drop the lightest bin first.
                if self.bins.len() >= 64 {
                    if let Some((i, _)) = self
                        .bins
                        .iter()
                        .enumerate()
                        .min_by(|x, y| x.1.w.total_cmp(&y.1.w))
                    {
                        self.bins.swap_remove(i);
                    }
                }
                self.bins.push(Bin {
                    n,
                    s,
                    w: 0.0,
                    mean: 0.0,
                    work: 0.0,
                    t: now,
                });
                self.bins.last_mut().unwrap()
            }
        };
        bin.w *= (-(now - bin.t).max(0.0) / BIN_AGE_TAU).exp();
        bin.t = now;
        bin.w += 1.0;
        bin.mean += (cost - bin.mean) / bin.w;
        bin.work += (work - bin.work) / bin.w;
    }

    /// Refits the coefficients at clock time `now` (ridge least squares over
    /// the aged bins, towards the prior; coefficients kept ≥ 0).
    pub fn fit(&mut self, now: f64) {
        let phi = |w: f64, s: f64| [1.0, s, s * w / W_REF];
        let p = self.prior;
        let theta0 = [p.a, p.c, p.b * W_REF];
        let mut ata = [[0.0; 3]; 3];
        let mut aty = [0.0; 3];
        let mut wsum = 0.0;
        for b in &self.bins {
            let w = b.w * (-(now - b.t).max(0.0) / BIN_AGE_TAU).exp();
            if w < 1e-3 {
                continue;
            }
            // Relative errors: weight by 1/cost², so small and large counts
            // count alike.
            let wr = w / (b.mean * b.mean);
            let f = phi(b.work, b.s as f64);
            for i in 0..3 {
                for j in 0..3 {
                    ata[i][j] += wr * f[i] * f[j];
                }
                aty[i] += wr * f[i] * b.mean;
            }
            wsum += w;
        }
        if wsum == 0.0 {
            self.coef = p;
            return;
        }
        // Ridge: each coefficient pulled towards the prior with the weight of
        // PRIOR_WEIGHT steps at the prior's own scale of that feature.
        let lvl = p.cost(W_REF, 1.0).max(1e-9);
        for i in 0..3 {
            let l = PRIOR_WEIGHT / (lvl * lvl);
            ata[i][i] += l;
            aty[i] += l * theta0[i];
        }
        let m = nalgebra::Matrix3::from_fn(|i, j| ata[i][j]);
        let y = nalgebra::Vector3::new(aty[0], aty[1], aty[2]);
        let Some(x) = m.lu().solve(&y) else {
            return;
        };
        let mut c = Coefficients {
            a: x[0].max(0.0),
            c: x[1].max(0.0),
            b: (x[2] / W_REF).max(0.0),
        };
        // The fixed parts stay within twice the prior's: bins at nearby
        // counts whose costs differ by noise alone otherwise fit a large
        // fixed part and a flat slope, and a cut then looks useless (seen:
        // a cut to half the count where a fifth would do). Refit b with them.
        let cap = 2.0 * (p.a + p.c) + 1e-6;
        if c.a + c.c > cap {
            let f = cap / (c.a + c.c);
            c.a *= f;
            c.c *= f;
            let (mut num, mut den) = (0.0, 0.0);
            for b in &self.bins {
                let w = b.w * (-(now - b.t).max(0.0) / BIN_AGE_TAU).exp() / (b.mean * b.mean);
                let s = b.s as f64;
                let x3 = s * b.work;
                num += w * x3 * (b.mean - c.a - s * c.c);
                den += w * x3 * x3;
            }
            if den > 0.0 {
                c.b = (num / den).max(0.0);
            }
        }
        if c.b == 0.0 {
            c.b = p.b.max(1e-12);
        }
        self.coef = c;
        let (mut e2, mut ws) = (0.0, 0.0);
        for b in &self.bins {
            let w = b.w * (-(now - b.t).max(0.0) / BIN_AGE_TAU).exp();
            let r = c.cost(b.work, b.s as f64) / b.mean - 1.0;
            e2 += w * r * r;
            ws += w;
        }
        self.fit_error = if ws > 0.0 { (e2 / ws).sqrt() } else { 0.0 };
    }

    pub fn cost(&self, w: f64, s: f64) -> f64 {
        self.coef.cost(w, s)
    }
}

/// Tunables of the model controller (from `AdaptParams`).
#[derive(Debug, Clone, Copy)]
pub struct PlanParams {
    pub budget: f64,
    pub decision_period: f64,
    pub filter_time: f64,
    pub max_change: f64,
    /// Wall time after a transition ends before the next decision [s].
    pub dwell: f64,
    pub min_particles: usize,
    pub max_particles: usize,
}

/// Why the planner chose what it chose (for logs, reports and tests).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Decision {
    /// Clock time [s].
    pub at: f64,
    pub from: usize,
    pub to: usize,
    /// The count the model says holds the budget [-].
    pub ideal: f64,
    /// Filtered measured cost per step at the decision [s].
    pub cost: f64,
    /// Sub-steps planned for.
    pub substeps: f64,
    /// Dead band used [-].
    pub dead_band: f64,
    /// A cut past max_change because real time was lost.
    pub far_behind: bool,
    /// Transition steps' measured cost ratio then [-].
    pub transition_ratio: f64,
    /// Predicted cost of the transition's dearest step [s].
    pub transition_cost: f64,
    /// Predicted steady cost per step at the new count [s] (at the level
    /// the decision used: now for a cut, the envelope for a growth).
    pub predicted: f64,
    /// The cost model's weighted RMS relative error over its bins then [-].
    pub fit_error: f64,
}

/// The simulated duration of the transition a decision starts [s]: T_b,
/// or T_b/4 for a cut whose dearest steps cannot hold real time. Every step
/// of such a transition is late (it keeps the old count until its end, on
/// the threads the load leaves), so its late steps grow with its length;
/// T_b/4 is the shortest the planner gave such cuts before (T_b scaled by
/// the real-time factor their steps run at, at least T_b/4: far cuts under
/// a load ran over 0.28–0.3 T_b); what the sharper mass change costs the
/// fluid is not measured (docs/realtime.md). (Not only cuts that lost
/// real time: under a busy process the calibrated count on one thread cost
/// 0.80 ms, a cut within the budget's reach, yet its transition's steps at
/// the old count cost 1.1 ms, and 1930 of its 1960 steps ran late.)
pub fn transition_time(t_b: f64, d: &Decision, dt: f64) -> f64 {
    if d.to >= d.from || d.transition_cost <= dt {
        return t_b;
    }
    t_b * CUT_TRANSITION_FRACTION
}

/// T_b's fraction a cut whose transition cannot hold real time runs over.
pub const CUT_TRANSITION_FRACTION: f64 = 0.25;

/// One completed one-second window of steady steps. Its level is taken
/// against the model in use when it is read, not when it closed: the model
/// is refitted at decisions, and a window closed against the prior, before
/// the first fit, read 1.53 where the fitted model put the same steps at
/// 1.0; kept as measured, it held the envelope and the dead band up for its
/// 20 s, and the count low.
#[derive(Debug, Clone, Copy)]
struct Window {
    /// Mean sub-steps.
    s: f64,
    /// Mean listed pairs per particle.
    q: f64,
    /// Mean measured cost [s].
    cost: f64,
    /// Mean of sub-steps × work units (the model's per-unit feature).
    sw: f64,
}

impl Window {
    /// Measured cost over the model's at the window's steps [-] (the level):
    /// the mean of a + s·(c + b·w) over them is a + c·s̄ + b·mean(s·w).
    fn level(&self, m: &CostModel) -> f64 {
        let k = m.coefficients();
        self.cost / (k.a + k.c * self.s + k.b * self.sw).max(1e-12)
    }
}

/// The planner: filter, envelopes, noise, decisions.
#[derive(Debug, Clone)]
pub struct Planner {
    model: CostModel,
    /// Filtered cost [s], sub-steps and pairs per particle of steady steps
    /// at the current count.
    filt_cost: Option<f64>,
    filt_s: f64,
    filt_q: f64,
    filt_n: usize,
    /// Cost over the last ~50 steady steps [s]: what a cut forced by lost
    /// real time plans with (the filter lags a sudden slowdown).
    fast_cost: f64,
    /// Steady steps since the last state change.
    steady_steps: u64,
    /// Transition steps' measured cost over the model [-] (filtered).
    transition_ratio: f64,
    /// The running one-second window: sums of cost, s·w, s, q.
    win: [f64; 4],
    win_steps: u64,
    win_start: Option<f64>,
    windows: VecDeque<Window>,
    /// Sub-steps the scene's motion needs (calibration) at count `seed_n`,
    /// and until when (clock time) that seed counts in the envelope.
    seed_s: f64,
    seed_n: f64,
    seed_until: f64,
    /// Clock time of the last decision or state change.
    last_decision: Option<f64>,
    /// Clock time the last transition ended (or the planner started).
    settled_since: Option<f64>,
    /// Clock time the current count began (a thread change keeps it).
    count_since: Option<f64>,
    /// The last cut: (count it cut from, level then, clock time).
    last_cut: Option<(usize, f64, f64)>,
    /// The count before the first of a run of cuts (a count that
    /// held real time), until when it is remembered, and whether a
    /// growth back towards it has run since the last cut.
    recovery: Option<(usize, f64, bool)>,
    /// The lowest filtered cost at the current count since the last
    /// restart, once a filter time of steps is in: (count, cost [s]).
    low: Option<(usize, f64)>,
    /// `low` when the thread choice went to fewer threads (a load came),
    /// and, once it went back (`load_gone`), the evidence a growth back
    /// to that count plans with: what it cost on these threads before.
    before_load: Option<(usize, f64)>,
    held_before_load: Option<(usize, f64)>,
    /// The thread choice just went to fewer threads (a load came) and the
    /// planner has not looked since: its first look waits only for the
    /// filter, not for the decision period the switch restarted.
    load_arrived: bool,
    /// A load came and no cut has answered it yet (`LOAD_CUT_MARGIN`).
    load_uncut: bool,
    /// When the thread choice last went to fewer threads (`LOAD_WATCH`).
    load_at: Option<f64>,
    /// The watch's confirming mean, once the fast mean crossed: the sum
    /// and count of the steady steps since.
    quick: Option<(f64, u64)>,
    decisions: Vec<Decision>,
    decision_total: usize,
    warned_min: bool,
    /// A warning for the caller to log once.
    pub warning: Option<String>,
}

/// A filtered cost above this fraction of dt is trouble whatever the dead
/// band says: the steps leave too little slack for the tick's overhead and
/// the timing noise, and late steps begin (measured: at 0.97 ms per 1 ms
/// step a fifth of the steps ran late).
pub const DANGER: f64 = 0.9;
/// A cut the budget asks for aims this far below the budget [-]: the
/// narrowest dead band, so that the model's error at the new count must
/// pass twice that band before it cuts again.
const CUT_MARGIN: f64 = MIN_DEAD_BAND;
/// The first cut after a load arrived (the thread choice went to fewer
/// threads) aims this far below the budget [-]: a level measured over the
/// first half second of a load under-states it. Measured, 2026-12-23, six
/// runs of `sph realtime --hog 20:40`: the level at the cut count rose by
/// 7–15 % over the 2–5 s after that cut in four of them, and each cut
/// again, another transition on one thread, all its steps late.
const LOAD_CUT_MARGIN: f64 = 0.1;
/// A cut that real time forces may go this far below the budget's count
/// (the level just measured is the worst one yet).
const FAR_MARGIN: f64 = 0.9;
/// Growth waits for this many one-second windows of the current regime
/// (after a thread switch or a load change the envelope starts empty, and
/// a level seen for a second or two under-states how it wanders: measured,
/// a growth of 25 % two seconds after a switch back to two threads raised
/// the cost by 45–70 % and had to be cut again).
pub const GROWTH_WINDOWS: usize = 5;
/// A growth smaller than this is not worth a transition [-]: it disturbs
/// the fluid for T_b, and creeping growths of a few percent, each allowed
/// as the transition's estimate moved, showed as count changes long after
/// the count had settled.
pub const MIN_GROWTH: f64 = 0.1;
/// The largest dead band [-]: a level wandering by more than this is load,
/// not noise; growth is held back by the level's envelope anyway.
pub const MAX_DEAD_BAND: f64 = 0.25;
/// Two windows in a row whose level is below this fraction of the
/// envelope mean the load went away: the older windows are forgotten. (A
/// busy process on one of two cores doubles the level or more; the level of
/// a quiet 2-core machine wanders by ±25 % over tens of seconds.)
const LOAD_DROP: f64 = 0.6;
/// The same while a count before a cut is remembered [-]: a load of 1.5×
/// that cut within the budget's reach falls to 0.67 when it goes, and its
/// level, kept in the windows and in the dead band (3 σ of them, at its
/// 25 % limit then), held the count low for 24 s after it left.
const RECOVERY_LOAD_DROP: f64 = 0.8;

impl Planner {
    /// A planner with the calibration's coefficients and the sub-steps of
    /// the scene's motion at count `seed_count` (1 when unknown), seeded
    /// until `seed_until`.
    pub fn new(
        prior: Coefficients,
        seed_substeps: f64,
        seed_count: usize,
        seed_until: f64,
    ) -> Planner {
        Planner {
            model: CostModel::new(prior),
            filt_cost: None,
            filt_s: 1.0,
            filt_q: 0.0,
            filt_n: 1,
            fast_cost: 0.0,
            steady_steps: 0,
            transition_ratio: INITIAL_TRANSITION_RATIO,
            win: [0.0; 4],
            win_steps: 0,
            win_start: None,
            windows: VecDeque::new(),
            seed_s: seed_substeps.max(1.0),
            seed_n: seed_count.max(1) as f64,
            seed_until,
            last_decision: None,
            settled_since: None,
            count_since: None,
            last_cut: None,
            recovery: None,
            low: None,
            before_load: None,
            held_before_load: None,
            load_arrived: false,
            load_uncut: false,
            load_at: None,
            quick: None,
            decisions: Vec::new(),
            decision_total: 0,
            warned_min: false,
            warning: None,
        }
    }

    pub fn model(&self) -> &CostModel {
        &self.model
    }

    /// The decisions that changed the count, oldest first (the last 1024).
    pub fn decisions(&self) -> &[Decision] {
        &self.decisions
    }

    /// Decisions that changed the count since the start.
    pub fn decision_count(&self) -> usize {
        self.decision_total
    }

    /// Filtered measured cost per steady step at the current count [s].
    pub fn filtered(&self) -> Option<f64> {
        self.filt_cost
    }

    /// Real time is lost: the filtered cost is above `FAR_BEHIND`·dt over
    /// at least `FAR_BEHIND_AFTER` of steady steps.
    pub fn far_behind(&self, dt: f64) -> bool {
        self.steady_steps >= Self::far_steps(dt)
            && self.filt_cost.is_some_and(|f| f > FAR_BEHIND * dt)
    }

    fn far_steps(dt: f64) -> u64 {
        (FAR_BEHIND_AFTER / dt).max(1.0) as u64
    }

    /// Transition steps' cost over the model's steady cost [-].
    pub fn transition_ratio(&self) -> f64 {
        self.transition_ratio
    }

    /// The sub-steps planned for at count `m` when the count is `n`: the
    /// envelope of the windows (measured at `n`) and the calibration's seed
    /// while it lasts, each scaled to `m`.
    pub fn planned_substeps_at(&self, n: usize, m: f64, now: f64) -> f64 {
        self.substeps_for(n, m, now, true)
    }

    /// The sub-steps at count `m` from the windows' envelope, and from the
    /// calibration's seed too when `seeded` (growth plans with the motion
    /// the scene will have; a cut reacts to the motion measured).
    fn substeps_for(&self, n: usize, m: f64, now: f64, seeded: bool) -> f64 {
        let mut s = self.filt_s;
        for w in &self.windows {
            s = s.max(w.s);
        }
        let mut s = substeps_at(s, n as f64, m);
        if seeded && now < self.seed_until {
            s = s.max(substeps_at(self.seed_s, self.seed_n, m));
        }
        s.max(1.0)
    }

    /// The sub-steps planned for at the current count `n`.
    pub fn planned_substeps(&self, n: usize, now: f64) -> f64 {
        self.planned_substeps_at(n, n as f64, now)
    }

    /// The pairs per particle planned for.
    fn planned_pairs(&self) -> f64 {
        self.windows.iter().map(|w| w.q).fold(self.filt_q, f64::max)
    }

    /// Relative noise of the one-second level [-] (0 with < 3 windows).
    pub fn noise(&self) -> f64 {
        let k = self.windows.len();
        if k < 3 {
            return 0.0;
        }
        let m = self
            .windows
            .iter()
            .map(|w| w.level(&self.model))
            .sum::<f64>()
            / k as f64;
        let v = self
            .windows
            .iter()
            .map(|w| (w.level(&self.model) - m).powi(2))
            .sum::<f64>()
            / (k - 1) as f64;
        v.sqrt() / m.max(1e-12)
    }

    /// The dead band in use [-].
    pub fn dead_band(&self) -> f64 {
        (DEAD_BAND_SIGMAS * self.noise()).clamp(MIN_DEAD_BAND, MAX_DEAD_BAND)
    }

    /// The level now: filtered cost over the model at the filtered state.
    fn level_now(&self, n: usize) -> Option<f64> {
        let f = self.filt_cost?;
        let w = n as f64 * (1.0 + self.filt_q);
        Some(f / self.model.cost(w, self.filt_s.max(1.0)).max(1e-12))
    }

    /// The highest level of the recent windows and now.
    fn level_envelope(&self, n: usize) -> Option<f64> {
        let now = self.level_now(n)?;
        Some(
            self.windows
                .iter()
                .map(|w| w.level(&self.model))
                .fold(now, f64::max),
        )
    }

    /// The highest level of the last `RECOVERY_WINDOWS` windows and now:
    /// what growth back towards a count that held plans with. The whole
    /// envelope holds a load's level for its 20 s unless the level halves,
    /// and a load of 1.45× had kept the count low for 24 s after it left.
    fn level_recent(&self, n: usize) -> Option<f64> {
        let now = self.level_now(n)?;
        let k = self.windows.len().saturating_sub(RECOVERY_WINDOWS);
        Some(
            self.windows
                .iter()
                .skip(k)
                .map(|w| w.level(&self.model))
                .fold(now, f64::max),
        )
    }

    /// The cost level changed for a reason of its own (another thread
    /// count): the windows, the bins and the memory of the last cut are
    /// forgotten, and the level is measured afresh.
    pub fn new_regime(&mut self, now: f64) {
        self.windows.clear();
        self.transition_ratio = INITIAL_TRANSITION_RATIO;
        self.model.clear();
        self.last_cut = None;
        // The count's clock and the dwell's carry over: a thread switch
        // does not disturb the fluid the dwell lets settle (with the dwell
        // restarted, the first cut under a busy process came 4.7 s after it
        // began).
        let (since, settled) = (self.count_since, self.settled_since);
        self.restart(now);
        self.count_since = since.or(Some(now));
        self.settled_since = settled.or(Some(now));
    }

    /// The coefficients the model falls back on from now on (the
    /// calibration's for the thread count just chosen); the measured bins
    /// are forgotten, as `new_regime` does.
    pub fn use_prior(&mut self, prior: Coefficients) {
        self.model.set_prior(prior);
    }

    /// The load that the last cuts answered has gone (the thread choice
    /// went back to more threads): growth back towards the count before
    /// them needs only the dead band, not `RECOVERY_MIN_GROWTH`. (After a
    /// busy process left, the growth plan's motion put the calibrated count
    /// 18 % above a cut to 1942, under that evidence, and the count stayed
    /// 16 % low.)
    pub fn load_gone(&mut self) {
        if let Some((q, until, _)) = self.recovery {
            self.recovery = Some((q, until, true));
        }
        self.held_before_load = self.before_load.take();
        self.load_arrived = false;
        self.load_uncut = false;
    }

    /// The thread choice went to fewer threads (a load came): the count
    /// and its lowest cost so far are kept for `load_gone`. (Under a busy
    /// process the count cut from had cost 0.53 ms on two threads; after
    /// it, the growth plan's proportional scaling from the cut count put
    /// it at 0.78 ms in the motion, and the count stayed 20 % low.)
    pub fn load_came(&mut self, now: f64) {
        if self.before_load.is_none() {
            self.before_load = self.low;
        }
        self.load_arrived = true;
        self.load_uncut = true;
        self.load_at = Some(now);
    }

    /// Forgets the state at the current count (after a transition, a reset
    /// or a thread change); the windows' envelopes are kept.
    pub fn restart(&mut self, now: f64) {
        self.filt_cost = None;
        self.quick = None;
        self.low = None;
        self.steady_steps = 0;
        self.win = [0.0; 4];
        self.win_steps = 0;
        self.win_start = None;
        self.last_decision = Some(now);
        self.settled_since = Some(now);
        self.count_since = Some(now);
    }

    /// Feeds one step measured at clock time `now`.
    pub fn observe(&mut self, x: CostSample, now: f64, p: &PlanParams) {
        if !x.cost.is_finite() || x.cost < 0.0 || x.n == 0 {
            return;
        }
        let s = x.substeps.max(1) as f64;
        let wk = work(x.n, x.pairs);
        let q = x.pairs as f64 / x.n as f64;
        if x.transition {
            // Against the steady cost before the transition, scaled by the
            // work (the measure `predict_transition` plans with).
            if let Some(f) = self.filt_cost {
                let w_steady = self.filt_n as f64 * (1.0 + self.filt_q);
                let expect = f * (wk / w_steady.max(1.0)) * (s / self.filt_s.max(1.0));
                if expect > 0.0 {
                    // About a second of transition steps; a step stretched
                    // by preemption counts as at most TRANSITION_RATIO_MAX.
                    let r = (x.cost / expect).min(TRANSITION_RATIO_MAX);
                    self.transition_ratio += (r - self.transition_ratio) * 1e-3;
                }
            }
            return;
        }
        self.model.add(x.n, x.substeps.max(1), wk, x.cost, now);
        if let Some((sum, k)) = self.quick.as_mut() {
            *sum += x.cost;
            *k += 1;
        }
        // Exponential in simulated time, but a running mean while fewer
        // steps than its time constant are in: the first steps after a
        // change (one may still carry the transition's cost) then weigh
        // 1/k, not all.
        let k = (self.steady_steps + 1) as f64;
        let w = if p.filter_time > 0.0 && x.dt > 0.0 {
            (1.0 - (-x.dt / p.filter_time).exp()).max(1.0 / k)
        } else {
            1.0
        };
        self.filt_cost = Some(match self.filt_cost {
            None => x.cost,
            Some(f) => f + w * (x.cost - f),
        });
        if self.steady_steps == 0 {
            self.fast_cost = x.cost;
            self.filt_s = s;
            self.filt_q = q;
            self.filt_n = x.n;
        } else {
            self.fast_cost += (x.cost - self.fast_cost) / k.min(FAST_STEPS as f64);
            self.filt_s += w * (s - self.filt_s);
            self.filt_q += w * (q - self.filt_q);
        }
        self.steady_steps += 1;
        let filtered_in = p.filter_time <= 0.0 || self.steady_steps as f64 * x.dt >= p.filter_time;
        if let (Some(f), true) = (self.filt_cost, filtered_in) {
            self.low = Some(match self.low {
                Some((n, c)) if n == x.n => (n, c.min(f)),
                _ => (x.n, f),
            });
        }
        if self.last_decision.is_none() {
            self.last_decision = Some(now);
            self.settled_since = Some(now);
            self.count_since.get_or_insert(now);
        }
        let start = *self.win_start.get_or_insert(now);
        self.win[0] += x.cost;
        self.win[1] += s * wk;
        self.win[2] += s;
        self.win[3] += q;
        self.win_steps += 1;
        if now - start >= 1.0 {
            let k = self.win_steps as f64;
            let closed = Window {
                s: self.win[2] / k,
                q: self.win[3] / k,
                cost: self.win[0] / k,
                sw: self.win[1] / k,
            };
            let level = closed.level(&self.model);
            let k_old = self.windows.len().saturating_sub(1);
            let env = self
                .windows
                .iter()
                .take(k_old)
                .map(|w| w.level(&self.model))
                .fold(0.0, f64::max);
            // After a cut a smaller drop will do: the cut says a load came.
            let drop = if self.recovery.is_some() {
                RECOVERY_LOAD_DROP
            } else {
                LOAD_DROP
            };
            let prev_low = self
                .windows
                .back()
                .is_some_and(|w| w.level(&self.model) < drop * env);
            if env > 0.0 && prev_low && level < drop * env {
                // The load went away: what it cost is no guide any more.
                let last = self.windows.pop_back();
                self.windows.clear();
                self.windows.extend(last);
                self.model.clear();
            }
            self.windows.push_back(closed);
            while self.windows.len() > ENVELOPE_WINDOWS {
                self.windows.pop_front();
            }
            self.win = [0.0; 4];
            self.win_steps = 0;
            self.win_start = Some(now);
        }
    }

    /// Predicted steady cost at count `m` [s] at the given level, for the
    /// motion seen (sub-steps and neighbours at their envelopes). The
    /// model's ratio between the two counts is used where it predicts more
    /// than proportional scaling of the work does, and proportional scaling
    /// where that predicts more: the measured cost per work unit rises with
    /// the count on a 2-core machine (one calibration: 0.31, 0.38, 0.78 ms at
    /// 864, 1800, 4000 particles), which a straight line through a fixed part
    /// under-predicts when growing.
    fn predict_at(&self, level: f64, n: usize, m: f64, now: f64, seeded: bool) -> f64 {
        let s = self.substeps_for(n, m, now, seeded);
        let q = self.planned_pairs();
        let model = level * self.model.cost(m * (1.0 + q), s);
        let nf = n as f64;
        // the level was measured at the filtered sub-steps
        let s_here = self.filt_s.max(1.0);
        let here = level * self.model.cost(nf * (1.0 + q), s_here);
        let proportional = here * (m / nf) * (s / s_here);
        model.max(proportional)
    }

    /// Predicted cost of the dearest step of a transition from `n` to `m`
    /// [s]: all max(n, m) particles are stepped, and the neighbours per
    /// particle reach q·max(m/n, n/m) (a growth inserts its particles while
    /// h is still the old, larger one; a cut keeps its vanishing particles
    /// while h grows to the new one, eq 9). Scaled from the steady cost now
    /// by the work, times the transition steps' measured ratio to that.
    fn predict_transition(&self, level: f64, n: usize, m: f64, now: f64) -> f64 {
        let nf = n as f64;
        let big = nf.max(m);
        let q = self.planned_pairs();
        let q_tr = q * (m / nf).max(nf / m);
        // The transition runs now, in the motion of the recent windows; the
        // calibration's seed is for the count it leads to, not its own steps
        // (seeded, a growth back from a fluid at rest after a busy process
        // left was held to a few percent).
        let s_here = self.substeps_for(n, nf, now, false);
        let s = self.substeps_for(n, m, now, false).max(s_here);
        let here = level * self.model.cost(nf * (1.0 + q), s_here);
        let work_ratio = big * (1.0 + q_tr) / (nf * (1.0 + q));
        here * work_ratio * (s / s_here) * self.transition_ratio.max(1.0)
    }

    /// Predicted steady cost at count `m` [s] at the level measured now.
    pub fn predict(&self, n: usize, m: f64, now: f64) -> Option<f64> {
        Some(self.predict_at(self.level_now(n)?, n, m, now, false))
    }

    /// The largest count whose predicted cost at `level` is at most `limit`
    /// [s] (bisection; the predicted cost grows with the count). Below `lo`
    /// it extrapolates: the count the limit would need.
    #[allow(clippy::too_many_arguments)]
    fn largest_within(
        &self,
        level: f64,
        n: usize,
        limit: f64,
        lo: f64,
        hi: f64,
        now: f64,
        seeded: bool,
    ) -> f64 {
        let pred = |m: f64| self.predict_at(level, n, m, now, seeded);
        if pred(hi) <= limit {
            return hi;
        }
        if pred(lo) > limit {
            let mut m = lo;
            for _ in 0..60 {
                m *= 0.7;
                if m < 1.0 || pred(m) <= limit {
                    break;
                }
            }
            return m;
        }
        let (mut a, mut b) = (lo, hi);
        for _ in 0..50 {
            let m = 0.5 * (a + b);
            if pred(m) <= limit {
                a = m;
            } else {
                b = m;
            }
        }
        a
    }

    /// A new target count, or None to stay. `n` is the current count, `dt`
    /// the step, `transition` whether one runs (no decision then).
    ///
    /// Long (about 140 lines) on purpose: the rules are tried in their order
    /// of precedence (far behind, danger, dwell, dead band, growth), and that
    /// order is what a reader checks; each rule is a few lines.
    pub fn decide(
        &mut self,
        n: usize,
        dt: f64,
        transition: bool,
        now: f64,
        p: &PlanParams,
    ) -> Option<usize> {
        if transition {
            return None;
        }
        let f = self.filt_cost?;
        let last = self.last_decision?;
        let settled = self.settled_since.unwrap_or(last);
        let far = f > FAR_BEHIND * dt;
        // A load came, no cut yet, and the last steps are over the budget
        // and the band: the filter lags the load's rise (`LOAD_WATCH`).
        let watching = self.load_uncut
            && self.load_at.is_some_and(|t| now - t < LOAD_WATCH)
            && self.steady_steps >= FAST_STEPS;
        // (the band only while watching: `decide` runs at every step)
        let over = if watching {
            p.budget * dt * (1.0 + self.dead_band())
        } else {
            f64::INFINITY
        };
        let mut quick = false;
        let mut f = f;
        match self.quick {
            _ if !watching => self.quick = None,
            None if self.fast_cost > f && self.fast_cost > over => self.quick = Some((0.0, 0)),
            Some((sum, k)) if k >= FAST_STEPS => {
                self.quick = None;
                let m = sum / k as f64;
                if m > f && m > over {
                    quick = true;
                    f = m;
                }
            }
            _ => {}
        }
        let danger = f > DANGER * dt;
        // Far behind, or just after a switch to fewer threads: decide as
        // soon as FAR_BEHIND_AFTER of steps is in, dwell or not (after a
        // kept probe, its steps are those: `Simulation` feeds them).
        // Otherwise wait for the filter, the period and the dwell. (Under a
        // busy process the count on one thread cost 0.95–1.0 ms per 1 ms
        // step, every step late, for the 0.75 s the filter's 500 steps
        // took; at 0.86 ms, under the danger line, half the steps were late
        // for the 0.3 s the filter's last 250 took after the probe's.)
        let steps_needed = if far || self.load_arrived {
            Self::far_steps(dt)
        } else {
            (p.filter_time / dt).max(1.0) as u64
        };
        if self.steady_steps < steps_needed && !quick {
            return None;
        }
        // Back at (or near) the count before a cut, or too long ago:
        // nothing to return to.
        if self.recovery.is_some_and(|(q, until, _)| {
            now >= until || n as f64 >= q as f64 * (1.0 - MIN_DEAD_BAND)
        }) {
            self.recovery = None;
            self.held_before_load = None;
        }
        let recovering = self.recovery.map(|(q, _, _)| q as f64);
        let dwell = if recovering.is_some() { 0.0 } else { p.dwell };
        // Just after a switch to fewer threads the cost is known once the
        // filter is in: the period the switch restarted would only delay
        // the cut (measured: the cut came 1.16 s after the switch to one
        // thread under a busy process, all of it spent behind real time).
        let period = if self.load_arrived {
            0.0
        } else {
            p.decision_period
        };
        if !far && !quick && (now - last < period || now - settled < dwell) {
            return None;
        }
        self.last_decision = Some(now);
        self.load_arrived = false;
        if quick {
            self.filt_cost = Some(f);
        }
        if far {
            // A load arrived: the bins and windows hold the cost without
            // it, and the filter lags. Plan with the last steps.
            self.model.clear();
            self.windows.clear();
            self.filt_cost = Some(f.max(self.fast_cost));
        }
        self.model.fit(now);
        let f = self.filt_cost?;
        let level = self.level_now(n)?;
        let envelope = self.level_envelope(n)?;
        let budget = p.budget * dt;
        let nmax = p.max_particles.max(p.min_particles) as f64;
        let nmin = p.min_particles as f64;
        let nf = n as f64;
        let band = self.dead_band();
        // What holds the budget at the level now (cuts) and at the highest
        // level of the recent windows (growth).
        let ideal_now = self.largest_within(level, n, budget, nmin, nmax, now, false);
        let ideal_env = self.largest_within(envelope, n, budget, nmin, nmax, now, true);
        let recent = self.level_recent(n)?;
        let ideal_recent = if recovering.is_some() {
            self.largest_within(recent, n, budget, nmin, nmax, now, true)
        } else {
            ideal_env
        };
        if ideal_now < nmin && !self.warned_min {
            self.warned_min = true;
            self.warning = Some(format!(
                "the budget ({:.3} ms per step) cannot be held even at min_particles = {}: it would need about {} particles; running at min_particles behind real time",
                budget * 1e3,
                p.min_particles,
                ideal_now.max(1.0).round()
            ));
        }
        // The count before the load, when the load has gone and its own
        // cost before it held the budget: a growth back needs no more
        // evidence (the model's count, from the cut count, had stayed
        // inside the dead band and kept the count 26 % low).
        let direct_to = match (self.recovery, self.held_before_load) {
            (Some((q, _, _)), Some((nq, cq))) if nq == q && cq <= budget && q > n => Some(q),
            _ => None,
        };
        let mut used_level = level;
        let (ideal, to) = if ideal_now < nf * (1.0 - band) || (danger && ideal_now < nf) {
            // Cut: at most max_change, unless real time is lost; then at once
            // to what holds the budget with a margin.
            // Otherwise to what holds the budget less CUT_MARGIN: landed on
            // the budget itself, a model error of the narrowest band's size
            // cuts again (measured under a busy process: a cut to 0.700 ms
            // predicted cost 0.725 ms, and a second cut of 4 % followed
            // 3 s later, another transition on one thread).
            let t = if far {
                (ideal_now * FAR_MARGIN).max(nmin)
            } else {
                let margin = if self.load_uncut {
                    LOAD_CUT_MARGIN
                } else {
                    CUT_MARGIN
                };
                let inside =
                    self.largest_within(level, n, budget * (1.0 - margin), nmin, nmax, now, false);
                inside.max(nf * (1.0 - p.max_change))
            };
            (ideal_now, t)
        } else if (ideal_env.max(ideal_recent) > nf * (1.0 + band) || direct_to.is_some())
            && self.windows.len()
                >= if recovering.is_some() {
                    RECOVERY_WINDOWS
                } else {
                    GROWTH_WINDOWS
                }
        {
            // Grow: at most max_change, so that the transition (the new
            // particles present from its start, its steps dearer) holds
            // real time too, and not back over a recent cut unless the level
            // fell since.
            let tr_limit = TRANSITION_BUDGET * dt;
            // The largest count up to `upper` whose transition's dearest
            // step at `level` holds tr_limit (it grows with m: bisection).
            let by_transition = |level: f64, upper: f64| {
                let (mut a, mut b) = (nf, upper.max(nf));
                if self.predict_transition(level, n, b, now) <= tr_limit {
                    a = b;
                }
                for _ in 0..50 {
                    if b - a < 0.5 {
                        break;
                    }
                    let m = 0.5 * (a + b);
                    if self.predict_transition(level, n, m, now) <= tr_limit {
                        a = m;
                    } else {
                        b = m;
                    }
                }
                a
            };
            let mut g = ideal_env
                .min(nf * (1.0 + p.max_change))
                .min(by_transition(envelope, ideal_env));
            if let Some((n_cut, level_cut, t_cut)) = self.last_cut {
                if now - t_cut < CUT_MEMORY && envelope > level_cut * (1.0 - band) {
                    g = g.min(n_cut as f64 * (1.0 - band));
                }
            }
            if self.windows.len() < GROWTH_WINDOWS || g < nf * (1.0 + band.max(MIN_GROWTH)) {
                g = nf;
            }
            used_level = envelope;
            let mut ideal = ideal_env;
            // Back towards the count before a cut: sooner, at the level of
            // the last windows, and past max_change, but not past that count.
            if let Some((q, until, grown)) = self.recovery {
                let r = ideal_recent
                    .min(q as f64)
                    .min(by_transition(recent, ideal_recent));
                // The load has gone and that count's own cost on these
                // threads before it held the budget: back to it, as far as
                // the transition holds.
                let direct =
                    direct_to.map_or(0.0, |q| (q as f64).min(by_transition(recent, q as f64)));
                let evidence = if grown {
                    band
                } else {
                    band.max(RECOVERY_MIN_GROWTH)
                };
                // at least MIN_GROWTH too: smaller steps creep (see there)
                if ideal_recent >= nf * (1.0 + evidence)
                    && r >= nf * (1.0 + band.max(MIN_GROWTH))
                    && r > g
                {
                    g = r;
                    used_level = recent;
                    ideal = ideal_recent;
                    self.recovery = Some((q, until, true));
                }
                if direct >= nf * (1.0 + MIN_GROWTH) && direct > g {
                    g = direct;
                    used_level = recent;
                    ideal = q as f64;
                }
            }
            (ideal, g)
        } else {
            (ideal_now, nf)
        };
        let to = to.clamp(nmin, nmax).round() as usize;
        if to == n {
            return None;
        }
        if to < n {
            self.last_cut = Some((n, level, now));
            self.load_uncut = false;
            // The count before the first of a run of cuts, if it had held
            // for GROWTH_WINDOWS seconds: a count that never held (an
            // authored start too large for the machine) is no goal. Every
            // cut, not only those real time forced: on one thread under a
            // busy process the calibrated count cost 0.77 ms, a cut within
            // the budget's reach, and the count stayed 39 % low after the
            // load had gone.
            // (since the count began: the thread choice's switch to one
            // thread under a busy process restarts the rest, and a cut 3 s
            // after it had forgotten the count held before)
            let held = now - self.count_since.unwrap_or(settled) >= GROWTH_WINDOWS as f64;
            match self.recovery {
                Some((q, _, _)) => self.recovery = Some((q.max(n), now + RECOVERY_MEMORY, false)),
                None if held => self.recovery = Some((n, now + RECOVERY_MEMORY, false)),
                None => {}
            }
        }
        if self.decisions.len() >= 1024 {
            self.decisions.remove(0);
        }
        self.decision_total += 1;
        self.decisions.push(Decision {
            at: now,
            from: n,
            to,
            ideal,
            cost: f,
            substeps: self.planned_substeps(n, now),
            dead_band: band,
            far_behind: far && to < n,
            transition_ratio: self.transition_ratio,
            transition_cost: self.predict_transition(level, n, to as f64, now),
            predicted: self.predict_at(used_level, n, to as f64, now, to > n),
            fit_error: self.model.fit_error(),
        });
        Some(to)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan() -> PlanParams {
        PlanParams {
            budget: 0.7,
            decision_period: 1.0,
            filter_time: 0.5,
            max_change: 0.5,
            dwell: 2.0,
            min_particles: 100,
            max_particles: 8000,
        }
    }

    fn sample(cost: f64, n: usize, substeps: u32) -> CostSample {
        CostSample {
            cost,
            n,
            substeps,
            pairs: 50 * n,
            transition: false,
            dt: 1e-3,
        }
    }

    /// The start of the run that kept one thread and cut 2312 to 1081: the
    /// first 40 steps at 1.9 ms (a burst of other load), then 0.6 ms. Not
    /// lost real time: the running mean over a quarter second is 0.81 ms.
    /// A quarter second at 1.2 ms is.
    #[test]
    fn a_burst_of_load_over_the_first_steps_is_not_lost_real_time() {
        let p = plan();
        let mut pl = Planner::new(Coefficients::guess(), 1.0, 2000, 0.0);
        for k in 0..1000u32 {
            let cost = if k < 40 { 1.9e-3 } else { 0.6e-3 };
            pl.observe(sample(cost, 2000, 1), k as f64 * 1e-3, &p);
            assert!(
                !pl.far_behind(1e-3),
                "step {k}: filtered {:?}",
                pl.filtered()
            );
            assert_eq!(
                pl.decide(2000, 1e-3, false, k as f64 * 1e-3, &p),
                None,
                "step {k}"
            );
        }
        let mut pl = Planner::new(Coefficients::guess(), 1.0, 2000, 0.0);
        for k in 0..250u32 {
            pl.observe(sample(1.2e-3, 2000, 1), k as f64 * 1e-3, &p);
            assert_eq!(pl.far_behind(1e-3), k + 1 >= 250, "step {k}");
        }
    }

    /// Regression (`sph realtime --hog 15:35`, 2026-12-24): after the switch
    /// to one thread under a busy process the count was far behind, and the
    /// cut planned with the level times the calibration's two-thread shape,
    /// whose fixed part (synchronisation) one thread does not have: it
    /// predicted 0.68 ms at 748 particles, which then cost 0.27–0.30 ms.
    /// Here the two-thread prior has the calibration's 57 µs fixed part, one
    /// thread's 10 µs; one thread's truth is 1.8 × its prior (1.07 ms at
    /// 2601). With one thread's prior in use the far cut goes to 0.9 of the
    /// count the truth holds the budget at (`FAR_MARGIN`), so its cost is
    /// 0.9 of the budget less the fixed part's share (0.632 ms); planned
    /// with the two-thread shape the cut lands lower. Checked: without
    /// `use_prior`, 0.579 ms, under the 0.6 ms bound.
    #[test]
    fn a_far_cut_after_a_switch_to_one_thread_plans_with_one_threads_shape() {
        let p = plan();
        let all = Coefficients {
            a: 0.0,
            c: 57e-6,
            b: 2.4e-9,
        };
        let one = Coefficients {
            a: 0.0,
            c: 10e-6,
            b: 4.4e-9,
        };
        let truth = |n: usize| 1.8 * one.cost(work(n, 50 * n), 1.0);
        let mut pl = Planner::new(all, 1.0, 2601, 0.0);
        let n = 2601;
        pl.load_came(0.0);
        pl.use_prior(one);
        pl.new_regime(0.0);
        let mut cut = None;
        for k in 1..2000u32 {
            let t = k as f64 * 1e-3;
            pl.observe(sample(truth(n), n, 1), t, &p);
            if let Some(m) = pl.decide(n, 1e-3, false, t, &p) {
                cut = Some(m);
                break;
            }
        }
        let m = cut.expect("a cut");
        assert!(pl.decisions()[0].far_behind, "{:?}", pl.decisions());
        let c = truth(m);
        assert!((0.6e-3..=0.7e-3).contains(&c), "cut to {m}: {c:e} s");
    }

    /// A fluid come to rest (one sub-step) after a motion of 1.24 sub-steps
    /// previewed at 2048: at the count the calibration chooses for that
    /// motion (n*, where the motion's cost meets the budget) and at a
    /// lattice step below it (0.95 n*), the seed for the whole run keeps the
    /// count; the same planner seeded for 20 s only grows once it lapsed.
    /// The cost is proportional to the count, 0.45 ms at rest at 2048 (the
    /// default scene after its collapse on the 2-core VM). Margin: at
    /// 0.95 n* the planner's count is 5 % above, half of `MIN_GROWTH`.
    #[test]
    fn a_fluid_at_rest_does_not_grow_past_the_calibrated_motion() {
        let p = plan();
        let per = 0.45e-3 / 2048.0;
        let motion = |m: f64| per * m * (1.0 + 0.24 * (m / 2048.0).cbrt());
        let (mut lo, mut hi) = (2048.0, 4000.0);
        for _ in 0..60 {
            let m = 0.5 * (lo + hi);
            if motion(m) <= 0.7e-3 {
                lo = m;
            } else {
                hi = m;
            }
        }
        let n_star = lo;
        let truth = Coefficients {
            a: 0.0,
            c: 0.0,
            b: per / 51.0,
        };
        let run = |n: usize, seed_until: f64| {
            let mut pl = Planner::new(truth, 1.24, 2048, seed_until);
            for k in 0..60_000u32 {
                let t = k as f64 * 1e-3;
                pl.observe(sample(per * n as f64, n, 1), t, &p);
                if let Some(to) = pl.decide(n, 1e-3, false, t, &p) {
                    return Some((t, to));
                }
            }
            None
        };
        for n in [n_star as usize, (0.95 * n_star) as usize] {
            assert_eq!(run(n, f64::INFINITY), None, "at {n} (n* {n_star:.0})");
            let (t, to) = run(n, 20.0).expect("grows once the seed has lapsed");
            assert!(t >= 20.0 && to > n, "{t} s, {to}");
        }
    }

    /// The hog run I 2: back on two threads at 1923 (0.46–0.54 ms, a dead
    /// band of 24 % here), the count before the load 2601 had cost 0.62 ms
    /// there; the model's count from 1923 with the motion seed (1.28
    /// sub-steps at 2312) is inside the band. The growth back by that
    /// count's own cost still comes; without that cost, nothing grows.
    #[test]
    fn growth_back_by_the_counts_own_cost_needs_no_model_evidence() {
        let p = plan();
        let run = |held: bool| {
            let mut pl = Planner::new(Coefficients::guess(), 1.28, 2312, f64::INFINITY);
            let cost = |k: u32| {
                if (k / 1000).is_multiple_of(2) {
                    0.46e-3
                } else {
                    0.54e-3
                }
            };
            for k in 0..10_000u32 {
                pl.observe(sample(cost(k), 1923, 1), k as f64 * 1e-3, &p);
            }
            pl.recovery = Some((2601, 1e9, true));
            if held {
                pl.held_before_load = Some((2601, 0.62e-3));
            }
            for k in 10_000..20_000u32 {
                let t = k as f64 * 1e-3;
                pl.observe(sample(cost(k), 1923, 1), t, &p);
                if let Some(to) = pl.decide(1923, 1e-3, false, t, &p) {
                    return Some(to);
                }
            }
            None
        };
        let band = {
            let mut pl = Planner::new(Coefficients::guess(), 1.28, 2312, f64::INFINITY);
            for k in 0..10_000u32 {
                let c = if (k / 1000).is_multiple_of(2) {
                    0.46e-3
                } else {
                    0.54e-3
                };
                pl.observe(sample(c, 1923, 1), k as f64 * 1e-3, &p);
            }
            pl.dead_band()
        };
        assert!(band > 0.15, "the case needs a wide band: {band}");
        let to = run(true);
        assert!(
            to.is_some_and(|m| m as f64 >= 1.1 * 1923.0 && m <= 2601),
            "{to:?}"
        );
        assert_eq!(run(false), None);
    }

    /// The fit reproduces a noiseless cost seen at four (count, sub-steps)
    /// states, and predicts an unseen one. Tolerances: 1 % at the bins, 2 %
    /// at the unseen state. The ridge towards a wrong prior (20 steps'
    /// weight against 6000 exact ones) leaves the split between the fixed
    /// part per step and per sub-step loose (they differ only through
    /// s ∈ {1, 2}, and together are 5 % of the cost), so the coefficients
    /// themselves are not asserted; the costs are what the planner uses.
    /// Regression (hog runs, 2026-12-22): a cut the budget asked for, not
    /// real time, whose transition steps at the old count cost 1.1 ms per
    /// 1 ms step ran its whole T_b late. Any cut whose dearest step is dearer
    /// than dt now runs over T_b/4 (1.25 dt had run over T_b·dt/cost, 0.8·T_b,
    /// every step of it late: docs/realtime.md, "A cut that cannot hold real
    /// time runs over T_b/4"); a growth or a cut that holds keeps T_b.
    #[test]
    fn a_cut_whose_transition_cannot_hold_real_time_is_shortened() {
        let d = |from: usize, to: usize, far: bool, tc: f64| Decision {
            at: 0.0,
            from,
            to,
            ideal: to as f64,
            cost: 0.8e-3,
            substeps: 1.0,
            dead_band: 0.03,
            far_behind: far,
            transition_ratio: 1.3,
            transition_cost: tc,
            predicted: 0.7e-3,
            fit_error: 0.0,
        };
        let dt = 1e-3;
        assert_eq!(
            transition_time(2.0, &d(2312, 1967, false, 1.25e-3), dt),
            0.5
        );
        assert_eq!(transition_time(2.0, &d(2312, 1967, true, 1.25e-3), dt), 0.5);
        assert_eq!(
            transition_time(2.0, &d(2312, 1967, false, 1.01e-3), dt),
            0.5
        );
        assert_eq!(transition_time(2.0, &d(2312, 1967, false, 0.9e-3), dt), 2.0);
        assert_eq!(transition_time(2.0, &d(2312, 1967, false, 1e-3), dt), 2.0);
        assert_eq!(
            transition_time(2.0, &d(1886, 2312, false, 1.25e-3), dt),
            2.0
        );
        assert_eq!(transition_time(2.0, &d(2312, 500, true, 10e-3), dt), 0.5);
    }

    #[test]
    fn fit_reproduces_costs_from_several_counts() {
        let truth = Coefficients {
            a: 40e-6,
            c: 25e-6,
            b: 5.7e-9,
        };
        let mut m = CostModel::new(Coefficients::guess());
        let mut t = 0.0;
        let states = [(1000, 1), (2000, 2), (4000, 1), (3000, 2)];
        for &(n, s) in &states {
            for _ in 0..1500 {
                t += 0.001;
                let w = n as f64 * 49.0;
                m.add(n, s, w, truth.cost(w, s as f64), t);
            }
        }
        m.fit(t);
        for &(n, s) in &states {
            let w = n as f64 * 49.0;
            let r = m.cost(w, s as f64) / truth.cost(w, s as f64) - 1.0;
            assert!(r.abs() < 0.01, "({n}, {s}): {r}, {:?}", m.coefficients());
        }
        let w = 2500.0 * 49.0;
        let r = m.cost(w, 1.0) / truth.cost(w, 1.0) - 1.0;
        assert!(r.abs() < 0.02, "unseen: {r}");
        assert!(m.fit_error() < 0.01, "{}", m.fit_error());
    }
}
