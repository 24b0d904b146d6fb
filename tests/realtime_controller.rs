//! The model controller (`adapt::planner`) on a synthetic plant with a fake
//! clock: a step's cost has a fixed part, a part per particle and
//! neighbour, sub-steps, noise, a load factor that tests switch, and dearer
//! transition steps whose neighbours grow as the method's do (eq 9). The
//! clock advances by dt per step, or by the step's cost when that is
//! longer (behind real time). Deterministic: the noise is a seeded LCG.

use adaptive_sph::adapt::planner::{
    transition_time, Coefficients, CostSample, PlanParams, Planner, INITIAL_TRANSITION_RATIO,
};

const DT: f64 = 1e-3;
const TB: f64 = 2.0;
/// Pairs per particle at rest (the default scene lists about 51).
const Q: f64 = 50.0;
const SEED: f64 = 1.3;
/// The plant's `dwell` [s].
const DWELL: f64 = 2.0;

struct Plant {
    n: usize,
    /// Target and simulated time left of a running transition.
    transition: Option<(usize, usize, f64)>,
    load: f64,
    /// ±noise, uniform, per step [-].
    noise: f64,
    rng: u64,
    truth: Coefficients,
    t: f64,
    planner: Planner,
    p: PlanParams,
    /// (clock time, new target) of each decision.
    changes: Vec<(f64, usize)>,
    /// Steps whose cost exceeded dt, and all steps.
    over: u64,
    steps: u64,
}

impl Plant {
    fn new(n: usize, noise: f64) -> Plant {
        let truth = Coefficients {
            a: 20e-6,
            c: 30e-6,
            b: 6e-9,
        };
        // the planner's prior is the truth at rest, as a calibration gives
        Plant {
            n,
            transition: None,
            load: 1.0,
            noise,
            rng: 0x2545_f491_4f6c_dd1d,
            truth,
            t: 0.0,
            planner: Planner::new(truth, 1.0, n, 0.0),
            p: PlanParams {
                budget: 0.8,
                decision_period: 1.0,
                filter_time: 0.5,
                max_change: 0.5,
                dwell: DWELL,
                min_particles: 100,
                max_particles: 8000,
            },
            changes: Vec::new(),
            over: 0,
            steps: 0,
        }
    }

    fn uniform(&mut self) -> f64 {
        self.rng = self
            .rng
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.rng >> 11) as f64 / (1u64 << 53) as f64
    }

    /// One step; returns its cost.
    fn step(&mut self) -> f64 {
        let (stepped, q, ratio) = match self.transition {
            Some((from, to, _)) => {
                let r = (to as f64 / from as f64).max(from as f64 / to as f64);
                (from.max(to), Q * r, INITIAL_TRANSITION_RATIO)
            }
            None => (self.n, Q, 1.0),
        };
        let w = stepped as f64 * (1.0 + q);
        let jitter = 1.0 + self.noise * (2.0 * self.uniform() - 1.0);
        let cost = self.load * ratio * self.truth.cost(w, 1.0) * jitter;
        self.t += cost.max(DT);
        self.steps += 1;
        if cost > DT {
            self.over += 1;
        }
        let in_tr = self.transition.is_some();
        self.planner.observe(
            CostSample {
                cost,
                n: stepped,
                substeps: 1,
                pairs: (stepped as f64 * q) as usize,
                transition: in_tr,
                dt: DT,
            },
            self.t,
            &self.p,
        );
        if let Some((_, to, left)) = self.transition.as_mut() {
            *left -= DT;
            if *left <= 0.0 {
                self.n = *to;
                self.transition = None;
                self.planner.restart(self.t);
            }
        } else if let Some(m) = self.planner.decide(self.n, DT, false, self.t, &self.p) {
            self.changes.push((self.t, m));
            let d = self.planner.decisions().last().unwrap();
            let tb = transition_time(TB, d, DT);
            self.transition = Some((self.n, m, tb));
        }
        cost
    }

    fn run_until(&mut self, t_end: f64) {
        while self.t < t_end {
            self.step();
        }
    }

    /// The load goes: returns the clock time, the steps over dt counted
    /// afresh from here.
    fn release(&mut self) -> f64 {
        self.load = 1.0;
        self.over = 0;
        self.t
    }

    /// The target after the load went at `t_free` (`release`): the
    /// target back within 10 % of `quiet` within 10 s, no step over dt on
    /// the way, never past `quiet`.
    fn assert_back_within_10_s(&self, t_free: f64, quiet: usize) {
        let after = self.changes_since(t_free);
        let back = after
            .iter()
            .find(|c| c.1 as f64 >= 0.9 * quiet as f64)
            .map(|c| c.0 - t_free);
        assert!(
            back.is_some_and(|s| s <= 10.0),
            "back after {back:?} s (quiet {quiet}): {after:?}"
        );
        assert_eq!(
            self.over, 0,
            "no step over dt while growing back: {after:?}"
        );
        assert!(
            after.iter().all(|c| c.1 <= quiet),
            "not past the quiet count: {after:?}"
        );
    }

    /// A load of `load` comes and the thread choice goes to fewer threads,
    /// as `Simulation` tells the planner (`load_came`, `new_regime`);
    /// returns the clock time.
    fn load_with_thread_switch(&mut self, load: f64) -> f64 {
        self.planner.load_came(self.t);
        self.planner.new_regime(self.t);
        self.load = load;
        self.t
    }

    /// The decisions at or after clock time `t`: (time, new target).
    fn changes_since(&self, t: f64) -> Vec<(f64, usize)> {
        self.changes.iter().filter(|c| c.0 >= t).copied().collect()
    }

    fn changes_between(&self, a: f64, b: f64) -> usize {
        self.changes.iter().filter(|c| c.0 >= a && c.0 < b).count()
    }

    /// The steady cost per step at the current count with no noise [s].
    fn steady_cost(&self) -> f64 {
        self.load * self.truth.cost(self.n as f64 * (1.0 + Q), 1.0)
    }
}

/// The count whose steady cost is budget·dt at `load` (truth, no noise).
fn sustainable(load: f64) -> f64 {
    let c = Coefficients {
        a: 20e-6,
        c: 30e-6,
        b: 6e-9,
    };
    ((0.8 * DT / load - c.a) - c.c) / (c.b * (1.0 + Q))
}

/// Started far above what holds, the count is cut past max_change (real
/// time is lost), settles, and then stays for 60 s despite ±15 % noise per
/// step. The settled cost holds the budget (within the dead band's 3 %
/// floor plus the noise's effect on the filtered mean, 1 %) and is not far
/// below it (the growth limit a transition sets leaves up to about a fifth
/// of the budget unused; 0.6 of the budget is the floor asserted).
#[test]
fn converges_settles_and_stays_under_noise() {
    let mut p = Plant::new(8000, 0.15);
    p.run_until(20.0);
    let first = p.changes.first().copied().expect("a cut");
    assert!(first.1 < 4000, "one cut past max_change: {:?}", p.changes);
    let settled_at = p.changes.last().unwrap().0;
    assert!(settled_at < 15.0, "{:?}", p.changes);
    p.run_until(settled_at + 70.0);
    assert_eq!(
        p.changes_between(settled_at + 1e-9, settled_at + 70.0),
        0,
        "{:?}",
        p.changes
    );
    let c = p.steady_cost();
    assert!(c <= 0.8 * DT * 1.04, "steady cost {c}");
    assert!(c >= 0.6 * 0.8 * DT, "steady cost {c}, count {}", p.n);
    assert!((p.n as f64) <= sustainable(1.0) * 1.04);
}

/// A load step (the step becomes 2x slower) cuts the count once it is
/// seen, real time comes back within T_b + 2 s, and the count settles
/// again; when the load goes, the count grows back without one step over
/// dt and without a cut.
#[test]
fn load_step_cuts_and_recovers_without_overshoot() {
    let mut p = Plant::new(2000, 0.05);
    p.run_until(60.0);
    let quiet = p.n;
    let before = p.changes.len();
    p.load = 2.0;
    let t_load = p.t;
    p.over = 0;
    // real time regained: the steady cost under the load is below dt again
    let mut regained = None;
    while p.t < t_load + 30.0 {
        p.step();
        if regained.is_none()
            && p.transition.is_none()
            && p.steady_cost() < DT
            && p.changes.len() > before
        {
            regained = Some(p.t - t_load);
        }
    }
    let regained = regained.expect("real time regained");
    assert!(regained <= TB + 2.0, "regained after {regained} s");
    let under = p.n;
    assert!(under < quiet, "{quiet} -> {under}");
    assert!(p.steady_cost() <= 0.8 * DT * 1.04);
    let t_settle = p.changes.last().unwrap().0;
    assert!(t_settle - t_load < 10.0, "{:?}", p.changes);
    // the load goes
    p.load = 1.0;
    let t_free = p.t;
    let cuts_before = p.changes.iter().filter(|c| c.0 >= t_free).count();
    assert_eq!(cuts_before, 0);
    p.over = 0;
    p.run_until(t_free + 60.0);
    let after: Vec<_> = p.changes.iter().filter(|c| c.0 >= t_free).collect();
    let mut prev = under;
    for &&(_, m) in &after {
        assert!(m > prev, "only growth after the load went: {after:?}");
        prev = m;
    }
    assert_eq!(p.over, 0, "no step over dt while growing back: {after:?}");
    assert!(
        (p.n as f64) >= 0.9 * quiet as f64,
        "back to {} of {quiet}: {after:?}",
        p.n
    );
}

/// A budget that even min_particles cannot hold: one warning naming the
/// count it would need, the count at min_particles, never below.
#[test]
fn unholdable_budget_warns_once_and_stays_at_min() {
    let mut p = Plant::new(1000, 0.0);
    p.load = 10.0;
    p.p.min_particles = 500;
    let mut warnings = Vec::new();
    while p.t < 120.0 {
        p.step();
        if let Some(w) = p.planner.warning.take() {
            warnings.push(w);
        }
    }
    assert_eq!(p.n, 500);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].contains("min_particles = 500"),
        "{}",
        warnings[0]
    );
    assert!(p.changes.iter().all(|c| c.1 >= 500));
}

/// The dwell: no decision within `dwell` of a transition's end, even with
/// a count far from what holds (short of losing real time).
#[test]
fn no_decision_within_the_dwell() {
    let mut p = Plant::new(1000, 0.0);
    p.p.dwell = 5.0;
    p.run_until(40.0);
    // every decision after the first comes at least dwell + T_b after the
    // one before (the transition, then the dwell); decision times are in
    // clock time, T_b in simulated time, equal here (real time held)
    for w in p.changes.windows(2) {
        assert!(w[1].0 - w[0].0 >= 5.0 + TB - 0.01, "{:?}", p.changes);
    }
    assert!(p.changes.len() >= 2, "it grew in steps: {:?}", p.changes);
}

/// The regression this pins: after a load that forced a cut went away, the
/// count stayed 18–24 % below its count before the load for the rest of a
/// 75-s run (`sph realtime --hog 25:45`, docs/realtime.md). Now, with the
/// issue's target: the target is back within 10 % of the count before the
/// load within 10 s of the load going, without a step over dt on the way;
/// and while the load stays (40 s of it), no growth back into it.
#[test]
fn count_regrows_within_10_s_after_the_load_that_forced_a_cut() {
    let mut p = Plant::new(2000, 0.05);
    p.run_until(60.0);
    let quiet = p.n;
    p.load = 2.0;
    let t_load = p.t;
    p.run_until(t_load + 40.0);
    let under = p.changes_since(t_load);
    assert!(!under.is_empty() && under[0].1 < quiet, "{under:?}");
    // after the first cut's transition and the dwell, nothing grows
    let grew = under.windows(2).any(|w| w[1].1 > w[0].1);
    assert!(!grew, "grew back under the load: {under:?}");
    let t_free = p.release();
    p.run_until(t_free + 30.0);
    p.assert_back_within_10_s(t_free, quiet);
}

/// The hog run where one thread under a busy process cost 1.1× the budget:
/// cuts the budget asked for (no step lost real time), and after the load
/// the count stayed 39 % low, since only forced cuts were remembered. Here
/// two load levels (1.3×, then 1.5×) cut twice within the budget's reach;
/// when the load goes, the count is back within 10 % of its quiet value in
/// 10 s, without a step over dt and not past it.
#[test]
fn count_regrows_after_cuts_the_budget_asked_for() {
    let mut p = Plant::new(2000, 0.05);
    p.p.budget = 0.7;
    p.run_until(60.0);
    let quiet = p.n;
    let t_load = p.t;
    p.load = 1.3;
    p.run_until(t_load + 20.0);
    p.load = 1.5;
    p.run_until(t_load + 40.0);
    let cuts: Vec<_> = p
        .planner
        .decisions()
        .iter()
        .filter(|d| d.at >= t_load)
        .cloned()
        .collect();
    assert!(
        cuts.len() >= 2 && cuts.iter().all(|d| d.to < d.from),
        "{cuts:?}"
    );
    // none forced: the filtered cost stayed below DANGER·dt (0.9 dt)
    assert!(
        cuts.iter().all(|d| !d.far_behind && d.cost < 0.9 * DT),
        "{cuts:?}"
    );
    let low = p.n;
    assert!((low as f64) < 0.8 * quiet as f64, "{low} vs {quiet}");
    let t_free = p.release();
    p.run_until(t_free + 30.0);
    p.assert_back_within_10_s(t_free, quiet);
}

/// After a busy process left, the thread choice went back to two threads,
/// but the growth plan (its motion seed, proportional scaling) still put
/// the count before the cut only 18 % above the count, under the 20 % that
/// the first growth back asks for, and the count stayed 16 % low. Here the
/// planner's seed (`SWITCH_SEED` sub-steps at 2000, the plant steps one) plays that
/// part: when the load (1.5×) goes, with the switch's `new_regime` and
/// `load_gone`, as `Simulation` calls them, the count grows back within
/// 10 s; without them it does not.
/// The seed of the test below: high enough that the model's evidence alone
/// stays under `RECOVERY_MIN_GROWTH` after the load goes (since cuts aim 3 %
/// below the budget, 1.3 no longer did: the count grew back without the
/// switch), low enough that the band lets it grow with it (1.5 did not).
const SWITCH_SEED: f64 = 1.4;

#[test]
fn a_thread_switch_back_lets_the_count_regrow_on_the_band() {
    let run = |switch: bool| {
        let mut p = Plant::new(1700, 0.05);
        p.p.budget = 0.7;
        p.planner = Planner::new(p.truth, SWITCH_SEED, 2000, f64::INFINITY);
        p.run_until(60.0);
        let quiet = p.n;
        let t_load = p.t;
        p.load = 1.5;
        p.run_until(t_load + 30.0);
        let cut = p.n;
        assert!(cut < quiet, "cut under the load: {:?}", p.changes);
        p.load = 1.0;
        let t_free = p.t;
        if switch {
            p.planner.new_regime(t_free);
            p.planner.load_gone();
        }
        p.run_until(t_free + 10.0);
        let after = p.changes_since(t_free);
        (quiet, cut, after)
    };
    let (quiet, cut, with) = run(true);
    let (quiet2, cut2, without) = run(false);
    assert!(
        with.first().is_some_and(|c| c.1 as f64 >= 1.1 * cut as f64),
        "{quiet} {cut}: {with:?}"
    );
    assert!(without.is_empty(), "{quiet2} {cut2}: {without:?}");
}

/// The hog runs' sequence with the thread choice, as `Simulation` drives
/// the planner: a busy process comes, the choice goes to one thread
/// (`load_came`, `new_regime`) and the count is cut 3 s later, then the
/// process leaves and the choice goes back (`new_regime`, `load_gone`).
/// Two bugs held the count low after it: the cut 3 s after the switch
/// forgot that the count had held (the switch restarted its clock, and the
/// dwell's, which also put the first cut 4.7 s after the load came), and
/// the growth plan (here the seed, 1.3 sub-steps at 2000 where the plant
/// steps one) over-stated the count's cost. Now it goes back to the count
/// it cost before the load, on the same threads: within 10 % of it in 10 s,
/// no step over dt, never past it.
#[test]
fn count_returns_to_its_cost_before_the_load_after_a_thread_switch_back() {
    let mut p = Plant::new(1700, 0.05);
    p.p.budget = 0.7;
    p.planner = Planner::new(p.truth, SEED, 2000, f64::INFINITY);
    p.run_until(60.0);
    let quiet = p.n;
    let t_load = p.load_with_thread_switch(1.5);
    p.run_until(t_load + 30.0);
    let cut = p.n;
    let first_cut = p.changes.iter().find(|c| c.0 >= t_load).copied();
    assert!(
        cut < quiet && first_cut.is_some_and(|c| c.0 - t_load < DWELL),
        "a cut within the dwell after the switch (it does not restart it): {:?}",
        p.changes
    );
    let t_free = p.release();
    p.planner.new_regime(t_free);
    p.planner.load_gone();
    p.run_until(t_free + 20.0);
    p.assert_back_within_10_s(t_free, quiet);
}

/// The plant of the hog runs' tests: 1700 particles, steps with a fixed
/// 0.14 ms, a 0.70 ms budget, 60 s quiet. With `model_has_fixed_part`
/// false the planner's model has none (a calibration's fit can miss it).
fn hog_plant(model_has_fixed_part: bool) -> Plant {
    let truth = Coefficients {
        a: 140e-6,
        c: 30e-6,
        b: 6e-9,
    };
    let prior = if model_has_fixed_part {
        truth
    } else {
        Coefficients { a: 0.0, ..truth }
    };
    let mut p = Plant::new(1700, 0.05);
    p.truth = truth;
    p.p.budget = 0.7;
    p.planner = Planner::new(prior, 1.0, 1700, 0.0);
    p.run_until(60.0);
    p
}

/// The hog runs' cut (2026-12-22): a busy process comes, the thread choice
/// goes to one thread (`load_came`, `new_regime`), and the level at the
/// calibrated count is 1.2× (0.80 ms against a 0.70 ms budget, as measured).
/// The planner's model has no fixed part where the plant's steps have
/// 0.14 ms, so a cut lands above its prediction (by 3.6 % under the hog;
/// here by 4 %). Two faults made that two cuts, each a transition at the old
/// count on one thread: the first cut waited a decision period after the
/// switch (1.16 s behind real time), and it aimed at the budget itself, so
/// the model's error cut again 3 s later. Now: one cut, within 0.8 s of the
/// switch (0.5 s of filter at about 1 ms per step; the period alone is 1 s).
/// Checked: without the margin two cuts (the second at 3.4 s), without the
/// period's skip the cut at 1.0 s. (That first cut after a load now aims
/// at `LOAD_CUT_MARGIN`'s 10 %, the next test.)
#[test]
fn a_load_after_a_thread_switch_is_answered_by_one_cut() {
    let mut p = hog_plant(false);
    let quiet = p.n;
    let t_load = p.load_with_thread_switch(1.2);
    p.run_until(t_load + 30.0);
    let under = p.changes_since(t_load);
    assert_eq!(under.len(), 1, "one cut (quiet {quiet}): {under:?}");
    assert!(under[0].1 < quiet, "{under:?}");
    assert!(
        under[0].0 - t_load <= 0.8,
        "cut after the switch: {under:?}"
    );
    // it holds the budget within the narrowest dead band (3 %), which a
    // cost inside does not cut again
    let c = p.steady_cost();
    assert!(c <= 0.7 * DT * 1.03, "steady cost {c} at {}", p.n);
}

/// Measured under a busy process (2026-12-23): after the switch to one
/// thread the count cost 0.95–1.0 ms per 1 ms step, every step late, and
/// the first look waited for the filter's 500 steps, 0.75 s of wall time.
/// Over the danger line (0.9 dt) just after a switch, the look comes after
/// `FAR_BEHIND_AFTER` (250 steps) instead. Here the load's level is 1.4×
/// (0.97 ms per step: danger, not far behind). Checked: without it the cut
/// comes 0.5 s after the switch.
#[test]
fn a_thread_switch_into_danger_is_answered_within_a_quarter_second() {
    let mut p = hog_plant(false);
    let quiet = p.n;
    let t_load = p.load_with_thread_switch(1.4);
    p.run_until(t_load + 30.0);
    let under = p.changes_since(t_load);
    assert!(!under.is_empty() && under[0].1 < quiet, "a cut: {under:?}");
    // 250 steps at 0.97 ms, paced at dt: 0.25 s, and a step of slack
    assert!(
        under[0].0 - t_load <= 0.26,
        "cut after the switch: {under:?}"
    );
}

/// Measured under a busy process (`sph realtime --hog 20:40`, six runs,
/// 2026-12-23): the level at the count the first cut chose rose by 7–15 %
/// over the next 2–5 s in four runs, and each cut again. Here the load's
/// level rises by 8 % 3 s after the cut's decision: the first cut after a
/// load aims 10 % below the budget (`LOAD_CUT_MARGIN`), so one cut holds it.
/// Checked: with the 3 % margin of other cuts, a second cut 3.9 s after
/// the first.
#[test]
fn a_load_that_rises_after_the_first_cut_is_not_cut_twice() {
    // the model right (the calibration's fit), so the margin is what is tested
    let mut p = hog_plant(true);
    let quiet = p.n;
    let t_load = p.load_with_thread_switch(1.2);
    p.run_until(t_load + 1.0);
    let first = p.changes_since(t_load);
    assert_eq!(first.len(), 1, "a cut within 1 s: {first:?}");
    p.run_until(first[0].0 + 3.0);
    p.load = 1.2 * 1.08;
    p.run_until(t_load + 30.0);
    let under = p.changes_since(t_load);
    assert_eq!(under.len(), 1, "one cut (quiet {quiet}): {under:?}");
    // The margin's price: the count under the load costs no less than 80 %
    // of the budget (10 % of margin, the 8 % rise, 2 % for the noise's
    // filtered residue and the model's fit).
    let c = p.steady_cost();
    assert!(
        (0.7 * DT * 0.8..=0.7 * DT).contains(&c),
        "steady cost {c} at {}",
        p.n
    );
}

/// Regression (`sph realtime --hog 12:20`, traced per step, 2026-12-24):
/// after the switch to one thread under a busy process the count's steps
/// cost 0.62 ms for 0.4 s, so the look the switch allows found no cut;
/// then they cost 0.94 ms against a 0.8 ms budget, and the cut waited for
/// the decision period and the 0.5-s filter, 0.66 s with every step late.
/// Here the load's level is 1.0 for 0.9 s after the switch and then 1.3
/// (0.91 ms against 0.70): the cut comes within 0.1 s of the rise (the last
/// 50 steps' mean crosses the band in about 10 steps), and it is the only
/// one (`LOAD_CUT_MARGIN`). Checked: without `LOAD_WATCH`'s rule the cut
/// came 0.35 s after the rise, when the period allowed it.
#[test]
fn a_load_that_rises_after_the_switch_is_cut_without_waiting_for_the_filter() {
    let mut p = hog_plant(true);
    let quiet = p.n;
    let t_load = p.load_with_thread_switch(1.0);
    p.run_until(t_load + 0.9);
    assert!(
        p.changes_since(t_load).is_empty(),
        "{:?}",
        p.changes_since(t_load)
    );
    p.load = 1.3;
    let t_rise = p.t;
    p.run_until(t_load + 30.0);
    let under = p.changes_since(t_load);
    assert_eq!(under.len(), 1, "one cut (quiet {quiet}): {under:?}");
    assert!(under[0].1 < quiet, "{under:?}");
    assert!(
        under[0].0 - t_rise <= 0.1,
        "cut {} s after the rise: {under:?}",
        under[0].0 - t_rise
    );
    let c = p.steady_cost();
    assert!(c <= 0.7 * DT, "steady cost {c} at {}", p.n);
    // not deeper than the first cut's 10 % margin asks (the count whose
    // cost at 1.3× is 0.9 of the budget: 1028), less 5 % for the noise
    let aimed = (0.9 * 0.7 * DT / 1.3 - 170e-6) / (6e-9 * (1.0 + Q));
    assert!(p.n as f64 >= 0.95 * aimed, "{} against {aimed}", p.n);
}

/// Regression (`sph realtime --hog 15:35`, 2026-12-24): the calibration's
/// prior under-predicted the machine by about 1.5×, and the first steps,
/// dearer still, were far behind. After the cut the first one-second
/// window's level was measured against the prior (the model is refitted at
/// decisions, and the dwell had none), at 1.53 where the fitted model put
/// the same steps at 1.0. That one window held the level's envelope at 1.5
/// for its 20 s and the dead band at its 25 % limit, and the count stayed
/// at 1052 for the whole minute at 0.38 ms per 1 ms step. Here the prior is
/// the truth's shape at 1/1.6 of its cost and the steps up to the end of
/// the first cut cost 1.8× (it lands near 0.9/1.8 of what holds, at 1158
/// of 2451). The first growth then comes within 10 s of the start (the cut's
/// transition, the dwell and five windows: 8.2 s) and the count is at 0.7
/// of what holds the budget or more within 15 s, without a step over dt
/// after the cut. (The growth limit a transition sets leaves up to a
/// quarter of the count unused: the growths go to 1528 and 1812, 0.74, the
/// last whose transition's first step holds dt.) Checked: with each
/// window's level kept as measured, they came at 25.2 and 29.2 s.
#[test]
fn a_window_measured_against_the_prior_does_not_hold_growth_back() {
    let mut p = Plant::new(2400, 0.05);
    let t = p.truth;
    let prior = Coefficients {
        a: t.a / 1.6,
        c: t.c / 1.6,
        b: t.b / 1.6,
    };
    p.planner = Planner::new(prior, 1.0, 2400, 0.0);
    p.load = 1.8;
    while p.changes.is_empty() || p.transition.is_some() {
        p.step();
    }
    p.load = 1.0;
    let cut = p.changes[0];
    assert!(cut.1 < 2000, "{:?}", p.changes);
    p.over = 0;
    p.run_until(60.0);
    let hold = sustainable(1.0);
    let grew = p.changes.get(1).filter(|c| c.1 > cut.1).map(|c| c.0);
    assert!(grew.is_some_and(|t| t <= 10.0), "{:?}", p.changes);
    let reached = p
        .changes
        .iter()
        .find(|c| c.1 as f64 >= 0.7 * hold)
        .map(|c| c.0);
    assert!(
        reached.is_some_and(|t| t <= 15.0),
        "reached 0.7 of {hold:.0} at {reached:?}: {:?}",
        p.changes
    );
    assert!((p.n as f64) <= hold * 1.04, "{:?}", p.changes);
    assert_eq!(p.over, 0, "{:?}", p.changes);
}
