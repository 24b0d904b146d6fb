//! Start-up calibration: before the fluid is released, time steps of the
//! scene at a few counts (at rest), preview the scene's own motion at a
//! small count for the sub-steps it will need, and choose the count whose
//! steps hold the budget in that motion. The node then builds the fluid at
//! that count directly, so no transition runs while the fluid settles.

use super::planner::{substeps_at, work, Coefficients};
use crate::params::ParamError;
use crate::scene::Scene;
use crate::solver::Solver;
use std::time::Instant;

/// Steps before the timed ones at each count (caches, lists, the pool).
const WARM_STEPS: usize = 5;
/// Timed steps per count, in bursts of `BURST`; the cheapest burst's
/// median is the count's cost.
const TIMED_STEPS: usize = 40;
/// Simulated time of the motion preview [s]: the default scene's collapse
/// reaches the far wall (the fastest, most sub-stepped flow) by about 0.4 s.
/// Its steps are paced at dt, so each preview takes at least this long.
const PREVIEW_TIME: f64 = 0.5;
/// The preview's sub-steps are averaged over windows of this many steps,
/// and the largest window mean is the motion's need: a second at dt = 1 ms,
/// as the model controller's windows (the whole preview at the default dt).
const PREVIEW_WINDOW: usize = 1000;
/// Timed steps run in bursts of this many with `BURST_PAUSE` after each, as
/// the node's loop runs them (ten 1-ms steps per 100 Hz tick, then a
/// sleep): at 2621 particles, steps timed back to back took 0.59 ms and the
/// same steps in the loop, where the workers sleep between ticks, 0.62–0.75
/// ms (one run each).
const BURST: usize = 8;
const BURST_PAUSE: std::time::Duration = std::time::Duration::from_millis(2);
/// A timed count that costs at least this share of the next larger one's
/// (twice its particles) was slowed by other load, or the larger one was
/// timed in a lucky moment: at rest the cost grows with the count, and
/// halving it saves 50–57 % on this project's scenes (864, 1800 and 4000
/// particles at 0.237, 0.475 and 1.091 ms). A quiet run once read 4000 at
/// 0.74 ms and 1800 at 0.79, started at 1372 and grew four times
/// (docs/realtime.md). Such timings are taken again once.
const DISORDER: f64 = 0.9;

/// What the calibration measured and chose.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Calibration {
    /// The count chosen.
    pub count: usize,
    /// The count the model says holds the budget (before the bounds and the
    /// lattice) [-].
    pub ideal: f64,
    /// Spacing and stiffness of the scene at that count [m], [Pa].
    pub spacing: f64,
    pub stiffness: f64,
    /// (count, cost per step [s]: the cheapest burst's median) at rest.
    pub timed: Vec<(usize, f64)>,
    /// Listed pairs per particle at rest, at each timed count.
    pub rest_pairs: Vec<f64>,
    /// Sub-steps the scene's motion needs (the preview's largest window mean).
    pub motion_substeps: f64,
    /// Listed pairs per particle in that motion (the preview's largest
    /// window mean).
    pub motion_pairs: f64,
    /// Count the motion preview ran at.
    pub preview_count: usize,
    /// The preview's steps' median cost (paced at dt, as the loop runs
    /// them) over what the rest timings predict for that count and motion,
    /// when above 1 (else 1): the motion's own cost (list rebuilds, a
    /// stirred layout), the pacing's and the machine's speed then, which
    /// every prediction of the calibration is scaled by [-].
    pub motion_excess: f64,
    /// Fitted coefficients (all the fixed cost per sub-step).
    pub coefficients: Coefficients,
    /// The same counts timed on one thread, and their fit, when the thread
    /// choice can run (`threads` 0 on several cores): the model controller
    /// plans with them after a switch to one thread. A level times the
    /// several-thread shape over-stated the fixed part there (its
    /// synchronisation): a far cut under a busy process predicted 0.68 ms at
    /// 748 particles, which then cost 0.27–0.30 ms on one thread.
    pub timed_one: Vec<(usize, f64)>,
    pub coefficients_one: Option<Coefficients>,
    /// Predicted cost per step at `count` in that motion [s].
    pub predicted_cost: f64,
    /// budget · dt [s].
    pub budget_cost: f64,
    /// Whether the rest timings were taken again because a smaller count
    /// cost nearly as much as a larger one (`DISORDER`), on all threads or
    /// on one.
    pub retimed: bool,
    /// Wall time the calibration took [s].
    pub wall_time: f64,
}

impl Calibration {
    /// The one-line log message.
    pub fn summary(&self) -> String {
        let timed: Vec<String> = self
            .timed
            .iter()
            .map(|(n, c)| format!("{n}: {:.3} ms", c * 1e3))
            .collect();
        let one = if self.timed_one.is_empty() {
            String::new()
        } else {
            let t: Vec<String> = self
                .timed_one
                .iter()
                .map(|(n, c)| format!("{n}: {:.3} ms", c * 1e3))
                .collect();
            format!(" (one thread: {})", t.join(", "))
        };
        let again = if self.retimed {
            " (timed again: a smaller count cost nearly as much as a larger)"
        } else {
            ""
        };
        format!(
            "calibration: {} particles (model: {:.0}); at rest {}{}{}; motion (previewed at {}) needs {:.2} sub-steps and {:.1} pairs per particle, its steps {:.2}x the rest timings' prediction; predicted {:.3} ms per step against a budget of {:.3} ms; took {:.2} s",
            self.count,
            self.ideal,
            timed.join(", "),
            one,
            again,
            self.preview_count,
            self.motion_substeps,
            self.motion_pairs,
            self.motion_excess,
            self.predicted_cost * 1e3,
            self.budget_cost * 1e3,
            self.wall_time
        )
    }
}

/// The scene with its fluid at (at most, as near as the lattice allows)
/// `n` particles: the spacing scaled by (n0/n)^(1/3) and β by the square of
/// that (β ∝ h², as a transition would leave it, method.md eq 12).
pub fn scene_at_count(scene: &Scene, n: usize) -> Scene {
    let n0 = scene.particle_count();
    if n == 0 || n >= n0 {
        return scene.clone();
    }
    let dx0 = scene.fluid.spacing;
    let at = |dx: f64| {
        let mut s = scene.clone();
        s.fluid.spacing = dx;
        let ratio = dx / dx0;
        s.solver.stiffness = scene.solver.stiffness * ratio * ratio;
        s
    };
    // The lattice count falls in steps as the spacing grows: from the
    // estimate, grow the spacing until the count is at most n, then take
    // the smallest such spacing in fine steps.
    let mut dx = dx0 * (n0 as f64 / n as f64).cbrt();
    for _ in 0..200 {
        if at(dx).particle_count() <= n {
            break;
        }
        dx *= 1.002;
    }
    for _ in 0..200 {
        let smaller = dx / 1.002;
        if smaller <= dx0 || at(smaller).particle_count() > n {
            break;
        }
        dx = smaller;
    }
    at(dx)
}

/// What a motion preview measured: the largest window means of the
/// sub-steps and of the listed pairs per particle, the count it ran at, and
/// the median cost of its steps [s].
type Previewed = (f64, f64, usize, f64);

/// The scene's own motion at `n` particles over `PREVIEW_TIME` (pairs at
/// least `q_floor`).
fn preview(scene: &Scene, n: usize, q_floor: f64) -> Result<Previewed, ParamError> {
    let sc = scene_at_count(scene, n);
    let mut s = Solver::new(&sc)?;
    let steps = (PREVIEW_TIME / sc.solver.dt).round().max(1.0) as usize;
    let mut subs = Vec::with_capacity(steps);
    let mut qs = Vec::with_capacity(steps);
    let mut costs = Vec::with_capacity(steps);
    // Paced as the node's loop paces them, one step per dt of wall time:
    // back to back they cost less (warm workers and caches), and 2601
    // particles whose back-to-back preview matched the rest timings cost
    // 32 % more in the loop (2026-12-22).
    let start = Instant::now();
    for k in 0..steps {
        let due = start + std::time::Duration::from_secs_f64(k as f64 * sc.solver.dt);
        let now = Instant::now();
        if now < due {
            std::thread::sleep(due - now);
        }
        let t0 = Instant::now();
        let r = s.step().map_err(|e| {
            ParamError::new("calibration", format!("the motion preview failed: {e}"))
        })?;
        costs.push(t0.elapsed().as_secs_f64());
        subs.push(r.substeps.max(1) as f64);
        let (pf, pb) = s.neighbour_pairs();
        qs.push((pf + pb) as f64 / s.fluid().len().max(1) as f64);
    }
    let win = PREVIEW_WINDOW.min(subs.len()).max(1);
    let largest_mean = |v: &[f64], floor: f64| {
        v.windows(win)
            .step_by((win / 5).max(1))
            .map(|w| w.iter().sum::<f64>() / w.len() as f64)
            .fold(floor, f64::max)
    };
    costs.sort_by(f64::total_cmp);
    Ok((
        largest_mean(&subs, 1.0),
        largest_mean(&qs, q_floor),
        s.fluid().len(),
        costs[costs.len() / 2],
    ))
}

/// Times `TIMED_STEPS` steps of each solver after a warm-up, one burst of
/// each in turn, and returns each one's cost [s]: the median of a burst,
/// the cheapest burst's. Other load on a shared machine only ever slows a
/// burst down, and it came in bursts that fell on one count more than the
/// others (864 particles read 0.441 ms under one, 0.20 ms in the runs
/// around it), which started the count 25 % low.
fn timed_steps(solvers: &mut [Solver]) -> Result<Vec<f64>, ParamError> {
    let step = |s: &mut Solver| {
        s.step()
            .map_err(|e| ParamError::new("calibration", format!("a calibration step failed: {e}")))
    };
    for s in solvers.iter_mut() {
        for _ in 0..WARM_STEPS {
            step(s)?;
        }
    }
    let bursts = TIMED_STEPS.div_ceil(BURST);
    let mut t: Vec<Vec<Vec<f64>>> = vec![Vec::with_capacity(bursts); solvers.len()];
    for _ in 0..bursts {
        for (i, s) in solvers.iter_mut().enumerate() {
            let mut burst = Vec::with_capacity(BURST);
            for _ in 0..BURST {
                let t0 = Instant::now();
                step(s)?;
                burst.push(t0.elapsed().as_secs_f64());
            }
            t[i].push(burst);
            std::thread::sleep(BURST_PAUSE);
        }
    }
    Ok(t.iter().map(|b| cheapest_burst(b)).collect())
}

/// Whether the rest timings `table` ((count, cost), any order) are out of
/// order: a count costing at least `DISORDER` of a larger one's.
fn disordered(table: &[(usize, f64)]) -> bool {
    table.iter().any(|&(n, c)| {
        table
            .iter()
            .any(|&(m, d)| m > n && c >= DISORDER * d && d.is_finite())
    })
}

/// The costs of `counts` from `first` (as `timed_steps` gives them), timed
/// again by `again` once if they are out of order (`disordered`), then
/// each count's cheaper reading: other load only slows a timing down.
/// Returns the costs and whether they were timed again.
fn ordered_costs(
    counts: &[usize],
    first: Vec<f64>,
    again: impl FnOnce() -> Result<Vec<f64>, ParamError>,
) -> Result<(Vec<f64>, bool), ParamError> {
    let table: Vec<(usize, f64)> = counts.iter().copied().zip(first.iter().copied()).collect();
    if !disordered(&table) {
        return Ok((first, false));
    }
    let second = again()?;
    Ok((
        first.iter().zip(&second).map(|(a, b)| a.min(*b)).collect(),
        true,
    ))
}

/// The median of the burst whose median is least [s].
fn cheapest_burst(bursts: &[Vec<f64>]) -> f64 {
    bursts
        .iter()
        .map(|b| {
            let mut v = b.clone();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        })
        .fold(f64::INFINITY, f64::min)
}

/// Calibrates `scene` (its adaptation parameters give the budget and the
/// bounds) on this machine and returns what it chose: the rest timings and
/// their fit here, the previews and the choice in `choose_count`.
pub fn calibrate(scene: &Scene) -> Result<Calibration, ParamError> {
    let t0 = Instant::now();
    let p = &scene.adaptation;
    let n0 = scene.particle_count();
    let nmax = p.max_particles_for(n0).min(n0);
    let nmin = p.min_particles.min(nmax);
    let dt = scene.solver.dt;
    // Three counts from the largest allowed down to a quarter of it.
    let mut counts: Vec<usize> = [1.0, 0.5, 0.25]
        .iter()
        .map(|f| ((nmax as f64 * f) as usize).max(nmin).max(1))
        .collect();
    counts.dedup();
    let mut timed = Vec::new();
    let mut rest_pairs = Vec::new();
    let mut works = Vec::new();
    let mut solvers = counts
        .iter()
        .map(|&n| Solver::new(&scene_at_count(scene, n)))
        .collect::<Result<Vec<_>, _>>()?;
    let built: Vec<usize> = solvers.iter().map(|s| s.fluid().len()).collect();
    let first = timed_steps(&mut solvers)?;
    let (costs, mut retimed) = ordered_costs(&built, first, || timed_steps(&mut solvers))?;
    for (s, &cost) in solvers.iter().zip(&costs) {
        let (pf, pb) = s.neighbour_pairs();
        let m = s.fluid().len();
        timed.push((m, cost));
        rest_pairs.push((pf + pb) as f64 / m.max(1) as f64);
        works.push((work(m, pf + pb), cost));
    }
    let coefficients = fit_rest(&works);
    // One thread too, where the thread choice may go to it (a tenth of a
    // second at the default scene's counts).
    let choice_runs = scene.solver.threads == 0 && solvers.iter().any(|s| s.threads() > 1);
    let (mut timed_one, mut coefficients_one) = (Vec::new(), None);
    if choice_runs {
        for s in &mut solvers {
            s.use_threads(1);
        }
        let first = timed_steps(&mut solvers)?;
        let (costs, again) = ordered_costs(&built, first, || timed_steps(&mut solvers))?;
        retimed |= again;
        let mut works_one = Vec::new();
        for (s, &cost) in solvers.iter().zip(&costs) {
            let (pf, pb) = s.neighbour_pairs();
            let m = s.fluid().len();
            timed_one.push((m, cost));
            works_one.push((work(m, pf + pb), cost));
        }
        coefficients_one = Some(fit_rest(&works_one));
    }
    drop(solvers);
    let budget_cost = p.budget * dt;
    let q_rest = rest_pairs.iter().sum::<f64>() / rest_pairs.len() as f64;
    let mut table = timed.clone();
    table.sort_by_key(|t| t.0);
    let choice = choose_count(&table, q_rest, budget_cost, nmin, nmax, |n| {
        preview(scene, n, q_rest)
    })?;
    let want = (choice.ideal.floor().max(0.0) as usize).clamp(nmin, nmax);
    let sc = scene_at_count(scene, want);
    let count = sc.particle_count();
    let m = choice.motion;
    Ok(Calibration {
        count,
        ideal: choice.ideal,
        spacing: sc.fluid.spacing,
        stiffness: sc.solver.stiffness,
        timed,
        rest_pairs,
        motion_substeps: m.s,
        motion_pairs: m.q,
        preview_count: m.at as usize,
        motion_excess: m.excess,
        coefficients,
        timed_one,
        coefficients_one,
        predicted_cost: motion_cost(&table, q_rest, Some(m), count as f64),
        budget_cost,
        retimed,
        wall_time: t0.elapsed().as_secs_f64(),
    })
}

/// cost = k + b·w at rest (one sub-step), least squares over the timed
/// (work, cost) pairs; the fixed part is charged per sub-step (an upper
/// bound when the motion sub-steps: part of it is per step).
fn fit_rest(works: &[(f64, f64)]) -> Coefficients {
    let m = works.len() as f64;
    let (sx, sy) = works
        .iter()
        .fold((0.0, 0.0), |a, &(w, c)| (a.0 + w, a.1 + c));
    let (mx, my) = (sx / m, sy / m);
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for &(w, c) in works {
        sxx += (w - mx).powi(2);
        sxy += (w - mx) * (c - my);
    }
    let mut b = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    if b <= 0.0 {
        // Timings too noisy to show the slope: all the cost per unit.
        b = my / mx.max(1.0);
    }
    let k = (my - b * mx).max(0.0);
    Coefficients { a: 0.0, c: k, b }
}

/// A motion a preview measured: its sub-steps `s` and listed pairs per
/// particle `q` (the largest window means) at count `at`, and its steps'
/// measured cost over the rest timings' prediction, at least 1 (`excess`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    pub s: f64,
    pub q: f64,
    pub at: f64,
    pub excess: f64,
}

/// The cost per step at rest at count `n` [s], interpolated between the
/// timed counts of `table` (sorted by count; piecewise linear,
/// proportional below the smallest and above the largest). Not the straight
/// line through all of them: the cost per particle rises with the count in
/// places (measured 0.376 ms at 1800 and 1.262 ms at 4000 in one run), and a
/// line through both under-counts in between.
fn rest_cost(table: &[(usize, f64)], n: f64) -> f64 {
    let (n0, c0) = (table[0].0 as f64, table[0].1);
    if n <= n0 {
        return c0 * n / n0.max(1.0);
    }
    for w in table.windows(2) {
        let (a, ca, b, cb) = (w[0].0 as f64, w[0].1, w[1].0 as f64, w[1].1);
        if n <= b {
            return ca + (cb - ca) * (n - a) / (b - a).max(1.0);
        }
    }
    let (a, ca) = (table[table.len() - 1].0 as f64, table[table.len() - 1].1);
    ca * n / a.max(1.0)
}

/// The predicted cost per step at count `n` in `motion` (at rest when
/// None) [s]: the rest cost scaled by the sub-steps (extrapolated from the
/// preview's count with the planner's rule, `substeps_at`), the work of
/// the motion's pairs and the preview's measured excess.
fn motion_cost(table: &[(usize, f64)], q_rest: f64, motion: Option<Motion>, n: f64) -> f64 {
    let Some(m) = motion else {
        return rest_cost(table, n);
    };
    rest_cost(table, n) * substeps_at(m.s, m.at, n) * (1.0 + m.q) / (1.0 + q_rest) * m.excess
}

/// The largest count up to `hi` whose predicted step holds `limit` [s]
/// (bisection; the cost grows with the count).
fn count_for(
    table: &[(usize, f64)],
    q_rest: f64,
    motion: Option<Motion>,
    limit: f64,
    hi: f64,
) -> f64 {
    let pred = |n: f64| motion_cost(table, q_rest, motion, n);
    if pred(hi) <= limit {
        return hi;
    }
    let (mut lo, mut up) = (0.0, hi);
    for _ in 0..60 {
        let m = 0.5 * (lo + up);
        if pred(m) <= limit {
            lo = m;
        } else {
            up = m;
        }
    }
    lo
}

/// What the previews chose: the count the model says holds the budget
/// (before the lattice) and the motion it plans with.
#[derive(Debug, Clone, Copy)]
struct Choice {
    ideal: f64,
    motion: Motion,
}

/// Chooses the start count from the rest timings and up to three motion
/// previews (`preview(n)` runs the scene's motion at the lattice count at
/// most n). The first preview runs at the count rest timing suggests; while
/// a preview's count does not hold the budget in its own motion, the next
/// runs at the count it says holds, then halfway back up. A preview that
/// holds vouches for larger counts by the planner's sub-step
/// extrapolation, up to the smallest previewed count above it that did
/// not hold: there the motion was measured, and more than it.
fn choose_count(
    table: &[(usize, f64)],
    q_rest: f64,
    budget: f64,
    nmin: usize,
    nmax: usize,
    mut preview: impl FnMut(usize) -> Result<Previewed, ParamError>,
) -> Result<Choice, ParamError> {
    let first =
        (count_for(table, q_rest, None, budget, nmax as f64).max(1.0) as usize).clamp(nmin, nmax);
    // (motion, the count that motion says holds)
    let mut run = |n: usize| -> Result<(Motion, f64), ParamError> {
        let (s, q, at, measured) = preview(n)?;
        let mut m = Motion {
            s,
            q,
            at: at as f64,
            excess: 1.0,
        };
        // Only a dearer motion than predicted counts: the rest timings are
        // each count's cheapest burst, and one preview's steps are the
        // noisier measure of the two.
        let predicted = motion_cost(table, q_rest, Some(m), m.at);
        if measured.is_finite() && predicted > 0.0 {
            m.excess = (measured / predicted).max(1.0);
        }
        Ok((m, count_for(table, q_rest, Some(m), budget, nmax as f64)))
    };
    let holds = |p: &(Motion, f64)| p.1 >= 0.97 * p.0.at || p.0.at as usize <= nmin;
    let mut best = run(first)?;
    // The smallest previewed count above `best` that did not hold; the rest
    // timing's count bounds the first preview (a motion costs at least rest).
    let mut ceiling = best.0.at;
    if !holds(&best) {
        let hi = best.0.at;
        let lo = run((best.1.max(1.0) as usize).clamp(nmin, nmax))?;
        best = lo;
        if holds(&lo) {
            ceiling = hi;
            let mid = run(((lo.0.at + hi) / 2.0) as usize)?;
            if holds(&mid) && mid.0.at > lo.0.at {
                best = mid;
            } else if mid.0.at > lo.0.at {
                ceiling = mid.0.at;
            }
        } else {
            ceiling = lo.0.at;
        }
    }
    let (motion, said) = best;
    let ideal = if holds(&best) && ceiling > motion.at {
        // below the ceiling's lattice count, as far as the motion holds
        said.min(ceiling - 1.0).max(motion.at)
    } else {
        said.min(motion.at)
    };
    Ok(Choice { ideal, motion })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_burst_of_other_load_does_not_raise_a_counts_cost() {
        // Five bursts at 0.2 ms with a step of jitter; then the same with
        // two of them slowed to 0.44 ms (the disturbed start-up that began
        // 25 % low): the cost stays the quiet bursts' median.
        let quiet = vec![vec![0.21e-3, 0.20e-3, 0.19e-3, 0.20e-3, 0.22e-3]; 5];
        let mut loaded = quiet.clone();
        loaded[1] = vec![0.44e-3; 5];
        loaded[2] = vec![0.45e-3, 0.43e-3, 0.19e-3, 0.44e-3, 0.46e-3];
        assert_eq!(cheapest_burst(&quiet), 0.20e-3);
        assert_eq!(cheapest_burst(&loaded), 0.20e-3);
        // One fast step in a slow burst does not count: a burst's median.
        assert_eq!(cheapest_burst(&loaded[1..3]), 0.44e-3);
    }

    /// The quiet timings of docs/realtime.md's log line (864, 1800 and 4000
    /// particles at 0.237, 0.475, 1.091 ms: each halving saves 50–57 %)
    /// are in order; the disturbed quiet run's (1800 at 0.79 ms, 4000 at
    /// 0.74) and one at 0.91 of the larger count's cost are not, whatever
    /// the order they are listed in.
    #[test]
    fn a_smaller_count_costing_as_much_as_a_larger_one_is_timed_again() {
        let quiet = [(4000, 1.091e-3), (1800, 0.475e-3), (864, 0.237e-3)];
        assert!(!disordered(&quiet));
        assert!(disordered(&[
            (4000, 0.74e-3),
            (1800, 0.79e-3),
            (864, 0.237e-3)
        ]));
        assert!(disordered(&[
            (864, 0.237e-3),
            (1800, 0.91e-3),
            (4000, 1.0e-3)
        ]));
        // just under the line: 0.89 of the larger one's
        assert!(!disordered(&[(1800, 0.89e-3), (4000, 1.0e-3)]));
        // In order: the first timings stand, the second round is not run.
        let counts = [4000, 1800, 864];
        let (c, again) = ordered_costs(&counts, quiet.iter().map(|t| t.1).collect(), || {
            panic!("timed again")
        })
        .unwrap();
        assert!(!again);
        assert_eq!(c, vec![1.091e-3, 0.475e-3, 0.237e-3]);
        // Out of order: each count's cheaper reading of the two rounds.
        let (c, again) = ordered_costs(&counts, vec![0.74e-3, 0.79e-3, 0.237e-3], || {
            Ok(vec![1.05e-3, 0.46e-3, 0.25e-3])
        })
        .unwrap();
        assert!(again);
        assert_eq!(c, vec![0.74e-3, 0.46e-3, 0.237e-3]);
        // A round that fails fails the calibration.
        let e = ordered_costs(&counts, vec![0.74e-3, 0.79e-3, 0.237e-3], || {
            Err(ParamError::new("calibration", "a calibration step failed"))
        });
        assert!(e.is_err());
    }

    /// A synthetic machine for `choose_count`: rest cost piecewise linear
    /// through three timed counts, a lattice of 256-particle steps, pairs as
    /// at rest, the motion's sub-steps given by `subs(n)`, and its steps
    /// `excess` times dearer than the rest timings say.
    fn synthetic_choice(
        subs: impl Fn(f64) -> f64,
        excess: f64,
    ) -> (Choice, Vec<(usize, bool)>, f64) {
        let table = [(1000, 0.25e-3), (2000, 0.45e-3), (4000, 0.90e-3)];
        let (q, budget) = (50.0, 0.7e-3);
        let lattice = |n: usize| n / 256 * 256;
        let mut seen = Vec::new();
        let choice = choose_count(&table, q, budget, 500, 4000, |n| {
            let at = lattice(n);
            seen.push(at);
            let cost = excess * rest_cost(&table, at as f64) * subs(at as f64);
            Ok((subs(at as f64), q, at, cost))
        })
        .unwrap();
        // the true largest count that holds, by bisection on the machine
        let truth = |m: f64| excess * rest_cost(&table, m) * subs(m) <= budget;
        let (mut lo, mut hi) = (500.0, 4000.0);
        for _ in 0..60 {
            let m = 0.5 * (lo + hi);
            if truth(m) {
                lo = m;
            } else {
                hi = m;
            }
        }
        let held = seen.iter().map(|&n| (n, truth(n as f64))).collect();
        (choice, held, lo)
    }

    /// The sub-steps grow with the count as the planner extrapolates them
    /// (1 + 0.24 (n/2048)^(1/3), the default scene's 1.24 at 2048): the
    /// choice is the machine's true count, past the largest lattice count a
    /// preview held at. Before, a preview vouched for its own count only,
    /// and the calibration started one lattice step low (2048 where 2312
    /// held; the planner grew there once the collapse had settled).
    #[test]
    fn a_held_preview_vouches_up_to_the_next_count_that_did_not_hold() {
        let (c, seen, truth) = synthetic_choice(|n| 1.0 + 0.24 * (n / 2048.0).cbrt(), 1.0);
        let best_held = seen.iter().filter(|p| p.1).map(|p| p.0).max().unwrap();
        assert!(
            truth > best_held as f64 + 50.0,
            "the case needs a gap: {seen:?}, {truth}"
        );
        // the bisections stop within 1e-9 of the count
        assert!(
            (c.ideal - truth).abs() < 1e-6 * truth,
            "{} vs {truth} ({seen:?})",
            c.ideal
        );
        assert_eq!(c.motion.at as usize, best_held);
    }

    /// Sub-steps that grow faster than the extrapolation (∝ n²): the
    /// choice stays below the smallest previewed count that did not hold.
    #[test]
    fn the_choice_stays_below_a_preview_that_did_not_hold() {
        let (c, seen, _) = synthetic_choice(|n| 1.0 + 0.24 * (n / 2048.0).powi(2), 1.0);
        let failed_above = seen
            .iter()
            .filter(|p| !p.1 && p.0 as f64 > c.motion.at)
            .map(|p| p.0)
            .min()
            .expect("a preview above the choice failed");
        assert!(c.ideal < failed_above as f64, "{} vs {seen:?}", c.ideal);
        assert!(c.ideal >= c.motion.at, "{} vs {seen:?}", c.ideal);
    }

    /// Regression (quiet `sph realtime` runs of 2026-12-22: three of three
    /// started 15–30 % over what the collapse cost, and were cut 2–3 s in,
    /// with the cut's transition late at every step): the preview's steps
    /// cost 1.3× what the rest timings predict, and the choice is the count
    /// that holds the budget at that cost (within 1e-6, the bisection), not
    /// the 1.3× larger one the rest timings alone give. A preview that
    /// costs less than predicted does not raise the count (0.8×: the same
    /// choice as 1×).
    #[test]
    fn a_preview_dearer_than_predicted_lowers_the_count() {
        let subs = |n: f64| 1.0 + 0.24 * (n / 2048.0).cbrt();
        let (c, _, truth) = synthetic_choice(subs, 1.3);
        assert!(
            (c.ideal - truth).abs() < 1e-6 * truth,
            "{} vs {truth}",
            c.ideal
        );
        assert!((c.motion.excess - 1.3).abs() < 1e-9, "{}", c.motion.excess);
        let (plain, _, plain_truth) = synthetic_choice(subs, 1.0);
        assert!(
            plain.ideal > 1.2 * c.ideal,
            "{} vs {}",
            plain.ideal,
            c.ideal
        );
        let (cheap, _, _) = synthetic_choice(subs, 0.8);
        assert!((cheap.ideal - plain_truth).abs() < 1e-6 * plain_truth);
        assert_eq!(cheap.motion.excess, 1.0);
    }

    /// The scaled scene holds at most the count asked for, within a few
    /// percent of it (the lattice's steps), with β scaled as h².
    #[test]
    fn scene_at_count_scales_spacing_and_stiffness() {
        let s = Scene::default_scene();
        let n0 = s.particle_count();
        for want in [n0 / 2, n0 / 3, 1500, 777] {
            let t = scene_at_count(&s, want);
            let got = t.particle_count();
            assert!(got <= want, "{got} > {want}");
            // a block of 20x20x10 lattice points: one less layer along an
            // axis is 5-10 %; the search takes the smallest spacing with
            // count <= want, so the gap is below one layer's share.
            assert!(got as f64 >= 0.88 * want as f64, "{got} for {want}");
            let r = t.fluid.spacing / s.fluid.spacing;
            assert!((t.solver.stiffness / s.solver.stiffness - r * r).abs() < 1e-12);
        }
        assert_eq!(scene_at_count(&s, n0).particle_count(), n0);
    }
}
