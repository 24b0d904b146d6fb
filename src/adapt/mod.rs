//! Adaptive particle count (method.md §2): a controller that turns measured
//! compute time into a target count (eq 6), and transitions that move mass,
//! h and β over T_b (eqs 7–9, 12) while particles vanish or appear.
//!
//! The whole mass change lives here: `simulation` (the `Simulation` that
//! starts, ramps and finishes transitions through the solver's transition
//! API), `compensation` (which compensation mode runs, and what it asks of
//! the solver), `planner` and the paper's controller (when counts change),
//! `calibrate` and `threads`. The solver computes the compensation term
//! and imports nothing from here.

pub use crate::params::{AdaptParams, ControllerKind, Ramp, Selection};

pub mod calibrate;
pub mod compensation;
pub mod planner;
pub mod simulation;
pub mod threads;

impl AdaptParams {
    /// The model controller's tunables for a scene that starts with `n0`.
    pub fn plan_params(&self, n0: usize) -> planner::PlanParams {
        planner::PlanParams {
            budget: self.budget,
            decision_period: self.decision_period,
            filter_time: self.filter_time,
            max_change: self.max_change,
            dwell: self.dwell,
            min_particles: self.min_particles,
            max_particles: self.max_particles_for(n0),
        }
    }
}

impl Ramp {
    /// r(s) for s ∈ [0, 1] (clamped outside).
    pub fn value(&self, s: f64) -> f64 {
        let s = s.clamp(0.0, 1.0);
        match self {
            Ramp::Linear => s,
            Ramp::Smoothstep => s * s * (3.0 - 2.0 * s),
            Ramp::Smootherstep => s * s * s * (s * (6.0 * s - 15.0) + 10.0),
        }
    }

    /// dr/ds for s ∈ [0, 1] (0 outside).
    pub fn rate(&self, s: f64) -> f64 {
        if !(0.0..=1.0).contains(&s) {
            return 0.0;
        }
        match self {
            Ramp::Linear => 1.0,
            Ramp::Smoothstep => 6.0 * s * (1.0 - s),
            Ramp::Smootherstep => 30.0 * s * s * (1.0 - s) * (1.0 - s),
        }
    }

    pub const ALL: [Ramp; 3] = [Ramp::Linear, Ramp::Smoothstep, Ramp::Smootherstep];

    /// The ramp of this name (`linear`, `smoothstep`, `smootherstep`).
    pub fn parse(s: &str) -> Option<Ramp> {
        Ramp::ALL.into_iter().find(|r| r.name() == s)
    }

    pub fn name(&self) -> &'static str {
        match self {
            Ramp::Linear => "linear",
            Ramp::Smoothstep => "smoothstep",
            Ramp::Smootherstep => "smootherstep",
        }
    }
}

/// The particle-count controller: eq (6) on a filtered compute time, with
/// a budget, a dead band, a decision period, bounds and a limit on the
/// change per transition. Pure: it is fed (compute time, clock time) pairs,
/// so tests drive it with synthetic timings.
#[derive(Debug, Clone)]
pub struct Controller {
    /// Filtered compute time per step [s]; None before the first sample.
    filtered: Option<f64>,
    /// Clock time of the last decision (or of the first sample) [s].
    last_decision: Option<f64>,
}

impl Default for Controller {
    fn default() -> Self {
        Self::new()
    }
}

impl Controller {
    pub fn new() -> Self {
        Controller {
            filtered: None,
            last_decision: None,
        }
    }

    /// Forgets the filter state (after a transition, whose steps cost more
    /// than steady ones, or after a reset).
    pub fn reset(&mut self, now: f64) {
        self.filtered = None;
        self.last_decision = Some(now);
    }

    /// Feeds one step's compute time `dtc` [s], for a step of `dt` [s] of
    /// simulated time, measured at clock time `now` [s]. The filter is
    /// exponential with time constant `filter_time` in simulated time:
    /// weight 1 − exp(−dt/τ) for every new sample, so it estimates the mean
    /// compute time per step, which is what holding real time needs.
    /// (Weighted by the clock time between samples, as it once was, a step
    /// stretched by preemption weighs in proportion to its own length: under
    /// a CPU hog, steps of 0.4 ms with one in ten stretched to 5 ms by the
    /// hog's time slice then filtered to 3 ms instead of their 0.86 ms mean,
    /// and the controller cut the count again and again.)
    pub fn observe(&mut self, dtc: f64, dt: f64, now: f64, p: &AdaptParams) {
        if !dtc.is_finite() || dtc < 0.0 {
            return;
        }
        self.filtered = Some(match self.filtered {
            None => dtc,
            Some(f) => {
                let w = if p.filter_time > 0.0 && dt.is_finite() && dt > 0.0 {
                    1.0 - (-dt / p.filter_time).exp()
                } else {
                    1.0
                };
                f + w * (dtc - f)
            }
        });
        if self.last_decision.is_none() {
            self.last_decision = Some(now);
        }
    }

    /// The filtered compute time per step [s].
    pub fn filtered(&self) -> Option<f64> {
        self.filtered
    }

    /// A new target count, or None to stay. `n` is the current count, `dt`
    /// the step, `n_max` the upper bound. Decisions come at most once per
    /// `decision_period`.
    pub fn decide(
        &mut self,
        n: usize,
        dt: f64,
        now: f64,
        p: &AdaptParams,
        n_max: usize,
    ) -> Option<usize> {
        let f = self.filtered?;
        let last = self.last_decision?;
        if now - last < p.decision_period || f <= 0.0 {
            return None;
        }
        self.last_decision = Some(now);
        // eq (6) with the budget: the count whose step would take budget·dt.
        let ratio = p.budget * dt / f;
        if (ratio - 1.0).abs() < p.hysteresis {
            return None;
        }
        let ratio = ratio.clamp(1.0 - p.max_change, 1.0 + p.max_change);
        let target = ((n as f64) * ratio).round() as usize;
        let target = target.clamp(p.min_particles, n_max.max(p.min_particles));
        if target == n {
            None
        } else {
            Some(target)
        }
    }
}

impl Selection {
    pub const ALL: [Selection; 2] = [Selection::Random, Selection::Even];

    pub fn name(&self) -> &'static str {
        match self {
            Selection::Random => "random",
            Selection::Even => "even",
        }
    }

    /// The selection of this name (`random`, `even`).
    pub fn parse(s: &str) -> Option<Selection> {
        Selection::ALL.into_iter().find(|x| x.name() == s)
    }
}

/// 3-D Morton (Z-order) code of integer coordinates (21 bits each).
pub fn morton3(x: u32, y: u32, z: u32) -> u64 {
    fn spread(v: u32) -> u64 {
        let mut x = (v as u64) & 0x1f_ffff;
        x = (x | (x << 32)) & 0x1f00000000ffff;
        x = (x | (x << 16)) & 0x1f0000ff0000ff;
        x = (x | (x << 8)) & 0x100f00f00f00f00f;
        x = (x | (x << 4)) & 0x10c30c30c30c30c3;
        x = (x | (x << 2)) & 0x1249249249249249;
        x
    }
    spread(x) | (spread(y) << 1) | (spread(z) << 2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramps_go_from_zero_to_one_with_matching_rates() {
        for r in [Ramp::Linear, Ramp::Smoothstep, Ramp::Smootherstep] {
            assert_eq!(r.value(0.0), 0.0);
            assert_eq!(r.value(1.0), 1.0);
            for k in 1..100 {
                let s = k as f64 / 100.0;
                let e = 1e-6;
                let fd = (r.value(s + e) - r.value(s - e)) / (2.0 * e);
                assert!((fd - r.rate(s)).abs() < 1e-6, "{r:?} at {s}");
                assert!(r.value(s) > r.value(s - 0.01));
            }
        }
    }

    fn params() -> AdaptParams {
        AdaptParams {
            enabled: true,
            min_particles: 100,
            max_particles: 1000,
            decision_period: 1.0,
            filter_time: 0.5,
            hysteresis: 0.1,
            max_change: 0.25,
            budget: 0.8,
            ..Default::default()
        }
    }

    /// A step at 2·budget·dt asks for half the particles, limited to −25 %.
    #[test]
    fn controller_lowers_count_when_slow() {
        let p = params();
        let mut c = Controller::new();
        let dt = 0.001;
        let mut t = 0.0;
        let mut decision = None;
        for _ in 0..1000 {
            t += 0.0016;
            c.observe(0.0016, dt, t, &p);
            if let Some(n) = c.decide(800, dt, t, &p, 1000) {
                decision = Some((t, n));
                break;
            }
        }
        let (t, n) = decision.expect("a decision");
        assert!((t - 1.0).abs() < 0.002, "decided at {t}");
        assert_eq!(n, 600); // 800 · (1 − 0.25)
    }

    /// Timing noise inside the dead band never changes the count.
    #[test]
    fn controller_ignores_noise_within_hysteresis() {
        let p = params();
        let mut c = Controller::new();
        let dt = 0.001;
        let mut t = 0.0;
        let mut rng = 12345u64;
        for _ in 0..20000 {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let noise = ((rng >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 0.3; // ±15 %
            let dtc = 0.8 * dt * (1.0 + noise);
            t += dtc;
            c.observe(dtc, dt, t, &p);
            assert_eq!(c.decide(800, dt, t, &p, 1000), None);
        }
    }

    /// Regression (CPU hog, 2026-12-13): steps stretched by preemption must
    /// not dominate the filter. Nine steps of 0.4 ms and one of 5 ms, over
    /// and over, have a mean of 0.86 ms per step; the filter must give that
    /// mean (within 5 %: the exponential filter still ripples by about one
    /// sample's weight times the 4.6 ms spread, (1 − exp(−1/200))·4.6 ≈
    /// 0.02 ms), not the 2.0 ms a clock-time weighting gives here (each
    /// sample weighted by its 1 or 5 ms of clock time).
    #[test]
    fn filter_weighs_steps_not_clock_time_so_preempted_steps_do_not_dominate() {
        let p = AdaptParams {
            filter_time: 0.2,
            ..params()
        };
        let mut c = Controller::new();
        let dt = 0.001;
        let mut t = 0.0;
        for k in 0..20000 {
            let dtc: f64 = if k % 10 == 9 { 0.005 } else { 0.0004 };
            t += dtc.max(dt);
            c.observe(dtc, dt, t, &p);
        }
        let f = c.filtered().unwrap();
        assert!((f / 0.00086 - 1.0).abs() < 0.05, "filtered {f}");
        // and it decides by that mean: 0.8·1 ms / 0.86 ms = 0.93, inside the
        // 0.1 dead band, so no change
        assert_eq!(c.decide(800, dt, t + 2.0, &p, 1000), None);
    }

    /// Fast steps raise the count, bounded by n_max.
    #[test]
    fn controller_raises_count_up_to_bound() {
        let p = params();
        let mut c = Controller::new();
        let mut t = 0.0;
        let mut got = None;
        // 1.2 s of 0.2 ms steps: the first decision comes after one period.
        for _ in 0..6000 {
            t += 0.0002;
            c.observe(0.0002, 0.001, t, &p);
            if let Some(n) = c.decide(900, 0.001, t, &p, 1000) {
                got = Some(n);
                break;
            }
        }
        assert_eq!(got, Some(1000));
    }

    #[test]
    fn morton_interleaves() {
        assert_eq!(morton3(1, 0, 0), 1);
        assert_eq!(morton3(0, 1, 0), 2);
        assert_eq!(morton3(0, 0, 1), 4);
        assert_eq!(morton3(3, 3, 3), 63);
    }
}
