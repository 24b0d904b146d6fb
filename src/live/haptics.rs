//! What a haptic loop needs around the solver, per tool (pure, no DDS):
//! - [`ToolMotion`]: the tool's commanded motion from the poses' stamps,
//!   not their arrival times, so uneven delivery does not become force noise;
//! - [`WrenchFilter`]: a first-order low-pass and a saturation of the wrench;
//! - [`LocalModel`]: force ≈ f0 + K·(x − x0) + D·(v − v0), fitted over the
//!   recent steps, so a servo loop faster than the fluid can interpolate.
//!
//! Times are wall-clock seconds on one axis (ROS time, as the stamps).

use std::collections::VecDeque;

use nalgebra::{Isometry3, Matrix3, SMatrix, SVector, Translation3, UnitQuaternion, Vector3};

use crate::solver::Wrench;

type V3 = Vector3<f64>;

/// Poses kept per tool for the velocity estimate.
const MOTION_HISTORY: usize = 16;

/// The velocity is the displacement over the poses of the last
/// `VELOCITY_SPAN` seconds of stamps (a few samples of a 1 kHz stream: a
/// pose quantised to 0.1 mm then gives ≤ 0.05 m/s of velocity noise).
pub const VELOCITY_SPAN: f64 = 0.002;

/// Stamps closer than this [s] give no velocity (a sender that stamps
/// with a counter, or bursts of one instant): the last estimate stays.
pub const MIN_VELOCITY_SPAN: f64 = 1e-4;

/// The newest pose is carried forward along the estimated velocity by at
/// most this long [s]: the time since it was due (arrival jitter, the wait
/// for the step). Longer gaps hold the tool at the extrapolated pose; the
/// dead-man (`pose_timeout`) holds it for good later.
pub const MAX_EXTRAPOLATION: f64 = 0.01;

/// Span of each bucket of the delay-floor estimate [s]: the floor is the
/// smallest arrival − stamp over the last one to two buckets, so it follows
/// a drifting clock within two seconds.
const DELAY_BUCKET: f64 = 1.0;

/// A tool's commanded motion from its stamped poses.
#[derive(Debug, Clone, Default)]
pub struct ToolMotion {
    /// (stamp [s], pose), oldest first.
    poses: VecDeque<(f64, Isometry3<f64>)>,
    velocity: V3,
    angular_velocity: V3,
    /// Smallest arrival − stamp seen in the current and previous bucket.
    floor_now: Option<f64>,
    floor_prev: Option<f64>,
    bucket_start: f64,
}

impl ToolMotion {
    /// Takes an accepted pose that arrived at `arrival` with the sender's
    /// `stamp` (None: unstamped, the arrival time stands in). A stamp older
    /// than the newest one starts a new time base (a restarted publisher).
    pub fn offer(&mut self, stamp: Option<f64>, arrival: f64, pose: Isometry3<f64>) {
        let s = stamp.unwrap_or(arrival);
        if self.poses.back().is_some_and(|&(last, _)| s < last) {
            self.clear();
        }
        let delay = arrival - s;
        if self.floor_now.is_none() && self.floor_prev.is_none() {
            self.bucket_start = arrival;
        }
        if arrival - self.bucket_start >= DELAY_BUCKET {
            self.floor_prev = self.floor_now;
            self.floor_now = None;
            self.bucket_start = arrival;
        }
        self.floor_now = Some(self.floor_now.map_or(delay, |f| f.min(delay)));
        if self.poses.len() == MOTION_HISTORY {
            self.poses.pop_front();
        }
        self.poses.push_back((s, pose));
        self.estimate_velocity();
    }

    fn estimate_velocity(&mut self) {
        let Some(&(s1, p1)) = self.poses.back() else {
            return;
        };
        // the oldest pose within the span (or the one just before it, if
        // the stream is slower than the span)
        let mut base = None;
        for &(s0, p0) in self.poses.iter().rev().skip(1) {
            base = Some((s0, p0));
            if s1 - s0 >= VELOCITY_SPAN {
                break;
            }
        }
        match base {
            Some((s0, p0)) if s1 - s0 >= MIN_VELOCITY_SPAN => {
                let span = s1 - s0;
                self.velocity = (p1.translation.vector - p0.translation.vector) / span;
                let rel = p1.rotation * p0.rotation.inverse();
                self.angular_velocity = rel.scaled_axis() / span;
            }
            Some(_) => {}
            None => {
                self.velocity = V3::zeros();
                self.angular_velocity = V3::zeros();
            }
        }
    }

    /// Forgets the poses (the tool holds; the next pose starts afresh).
    pub fn clear(&mut self) {
        *self = ToolMotion::default();
    }

    /// The commanded pose at wall time `now`: the newest pose carried
    /// along the velocity for the time since it was due on this clock
    /// (its stamp plus the smallest delay seen), at most
    /// [`MAX_EXTRAPOLATION`]. None before the first pose.
    /// The carried velocity is capped at `max_speed` [m/s] and
    /// `max_angular` [rad/s] (the solver's tool speed limits).
    pub fn target_at(&self, now: f64, max_speed: f64, max_angular: f64) -> Option<Isometry3<f64>> {
        let &(s, p) = self.poses.back()?;
        let cap = |v: V3, m: f64| {
            let n = v.norm();
            if n > m {
                v * (m / n)
            } else {
                v
            }
        };
        let (vel, ang) = (
            cap(self.velocity, max_speed),
            cap(self.angular_velocity, max_angular),
        );
        let floor = match (self.floor_now, self.floor_prev) {
            (Some(a), Some(b)) => a.min(b),
            (Some(a), None) | (None, Some(a)) => a,
            (None, None) => 0.0,
        };
        let tau = (now - (s + floor)).clamp(0.0, MAX_EXTRAPOLATION);
        let rot = UnitQuaternion::from_scaled_axis(ang * tau);
        Some(Isometry3::from_parts(
            Translation3::from(p.translation.vector + vel * tau),
            rot * p.rotation,
        ))
    }

    /// The velocity from the stamps (linear [m/s], angular [rad/s]).
    pub fn velocity(&self) -> (V3, V3) {
        (self.velocity, self.angular_velocity)
    }
}

/// A first-order low-pass over the wrench and a saturation of its norms.
#[derive(Debug, Clone, Default)]
pub struct WrenchFilter {
    state: Option<Wrench>,
}

/// `w` with its force norm at most `max_force` and its torque norm at most
/// `max_torque` (0 = no limit); and whether it was cut.
pub fn saturate(w: Wrench, max_force: f64, max_torque: f64) -> (Wrench, bool) {
    let cap = |v: V3, m: f64| {
        let n = v.norm();
        if m > 0.0 && n > m {
            (v * (m / n), true)
        } else {
            (v, false)
        }
    };
    let (force, a) = cap(w.force, max_force);
    let (torque, b) = cap(w.torque, max_torque);
    (Wrench { force, torque }, a || b)
}

impl WrenchFilter {
    /// Takes one step's wrench (`dt` after the last one); returns the
    /// filtered wrench. Time constant `tau` [s], 0 = no filter.
    pub fn update(&mut self, w: Wrench, dt: f64, tau: f64) -> Wrench {
        let out = match self.state {
            Some(y) if tau > 0.0 => {
                let a = 1.0 - (-dt / tau).exp();
                Wrench {
                    force: y.force + (w.force - y.force) * a,
                    torque: y.torque + (w.torque - y.torque) * a,
                }
            }
            _ => w,
        };
        self.state = Some(out);
        out
    }

    pub fn reset(&mut self) {
        self.state = None;
    }
}

/// Steps the local model is fitted over (64 ms at dt = 1 ms).
pub const MODEL_WINDOW: usize = 64;

/// Ridge weight on the normalised slopes, per sample: pulls slopes the
/// window does not excite towards zero instead of letting noise set them
/// (1e-3 biases a well excited slope by about 0.1 %).
const MODEL_RIDGE: f64 = 1e-3;

/// Spread below which a regressor is taken as not excited: its slopes are
/// zero [m, m/s].
const MIN_SPREAD_X: f64 = 1e-6;
const MIN_SPREAD_V: f64 = 1e-5;

/// The fitted model, at the newest sample (x0, v0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceModel {
    /// The force the model gives at (x0, v0) [N].
    pub force: V3,
    /// ∂f/∂x [N/m].
    pub stiffness: Matrix3<f64>,
    /// ∂f/∂v [N·s/m].
    pub damping: Matrix3<f64>,
    /// At least half a window of samples, a finite solution.
    pub valid: bool,
}

impl Default for ForceModel {
    fn default() -> ForceModel {
        ForceModel {
            force: V3::zeros(),
            stiffness: Matrix3::zeros(),
            damping: Matrix3::zeros(),
            valid: false,
        }
    }
}

/// Least squares of force against position and velocity over the last
/// [`MODEL_WINDOW`] steps.
#[derive(Debug, Clone, Default)]
pub struct LocalModel {
    /// (x, v, f) per step, oldest first.
    samples: VecDeque<(V3, V3, V3)>,
}

impl LocalModel {
    pub fn push(&mut self, x: V3, v: V3, f: V3) {
        if self.samples.len() == MODEL_WINDOW {
            self.samples.pop_front();
        }
        self.samples.push_back((x, v, f));
    }

    pub fn reset(&mut self) {
        self.samples.clear();
    }

    /// The fit at the newest sample. Regressors are centred and scaled to
    /// unit spread, so the ridge weight means the same for millimetres and
    /// metres; slopes of a regressor that does not move are zero.
    pub fn fit(&self) -> ForceModel {
        let n = self.samples.len();
        let Some(&(x0, v0, _)) = self.samples.back() else {
            return ForceModel::default();
        };
        let nf = n as f64;
        let (mut mx, mut mv, mut mf) = (V3::zeros(), V3::zeros(), V3::zeros());
        for (x, v, f) in &self.samples {
            mx += x;
            mv += v;
            mf += f;
        }
        mx /= nf;
        mv /= nf;
        mf /= nf;
        let mut spread = SVector::<f64, 6>::zeros();
        for (x, v, _) in &self.samples {
            for a in 0..3 {
                spread[a] += (x[a] - mx[a]).powi(2);
                spread[3 + a] += (v[a] - mv[a]).powi(2);
            }
        }
        let mut scale = SVector::<f64, 6>::zeros();
        for k in 0..6 {
            let sd = (spread[k] / nf).sqrt();
            let min = if k < 3 { MIN_SPREAD_X } else { MIN_SPREAD_V };
            scale[k] = if sd > min { 1.0 / sd } else { 0.0 };
        }
        let row = |x: &V3, v: &V3| {
            let mut r = SVector::<f64, 6>::zeros();
            for a in 0..3 {
                r[a] = (x[a] - mx[a]) * scale[a];
                r[3 + a] = (v[a] - mv[a]) * scale[3 + a];
            }
            r
        };
        let mut ata = SMatrix::<f64, 6, 6>::identity() * (MODEL_RIDGE * nf);
        let mut atb = SMatrix::<f64, 6, 3>::zeros();
        for (x, v, f) in &self.samples {
            let r = row(x, v);
            ata += r * r.transpose();
            atb += r * (f - mf).transpose();
        }
        let Some(chol) = ata.cholesky() else {
            return ForceModel::default();
        };
        // coefficients on the scaled regressors; slope = coef · scale
        let c = chol.solve(&atb);
        let mut stiffness = Matrix3::zeros();
        let mut damping = Matrix3::zeros();
        for i in 0..3 {
            for a in 0..3 {
                stiffness[(i, a)] = c[(a, i)] * scale[a];
                damping[(i, a)] = c[(3 + a, i)] * scale[3 + a];
            }
        }
        let force = mf + stiffness * (x0 - mx) + damping * (v0 - mv);
        let ok = force
            .iter()
            .chain(stiffness.iter())
            .chain(damping.iter())
            .all(|z| z.is_finite());
        if !ok {
            return ForceModel::default();
        }
        ForceModel {
            force,
            stiffness,
            damping,
            valid: n >= MODEL_WINDOW / 2,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64) -> Isometry3<f64> {
        Isometry3::translation(x, 0.0, 0.0)
    }

    /// A tool moving at 0.1 m/s, its 1 kHz poses delivered unevenly (in
    /// pairs, with 0–3 ms of extra delay): the velocity is the true one and
    /// the target at each 1-ms step lies on the true path delayed by the
    /// smallest delivery delay, whatever the arrival pattern.
    #[test]
    fn motion_from_stamps_ignores_uneven_arrival() {
        let mut m = ToolMotion::default();
        let v = 0.1;
        let base_delay = 0.0005;
        let extra = [0.0, 0.003, 0.001, 0.0, 0.002, 0.0];
        // one writer delivers in order: a delayed pose holds back the next
        let mut arrivals: Vec<(f64, f64)> = Vec::new();
        let mut prev: f64 = 0.0;
        for k in 0..200 {
            let s = k as f64 * 1e-3;
            prev = prev.max(s + base_delay + extra[k % extra.len()]);
            arrivals.push((prev, s));
        }
        let mut i = 0;
        let mut worst: f64 = 0.0;
        for step in 0..200 {
            let now = 0.02 + step as f64 * 1e-3;
            while i < arrivals.len() && arrivals[i].0 <= now {
                let (arr, s) = arrivals[i];
                m.offer(Some(s), arr, at(v * s));
                i += 1;
            }
            if now > 0.03 && now < 0.19 {
                let t = m.target_at(now, 10.0, 10.0).unwrap();
                let want = v * (now - base_delay);
                worst = worst.max((t.translation.vector.x - want).abs());
                assert!((m.velocity().0.x - v).abs() < 1e-9, "{:?}", m.velocity());
            }
        }
        // on the path exactly, to round-off (the path is linear)
        assert!(worst < 1e-12, "{worst}");
    }

    /// Poses that stop: the target moves on for at most MAX_EXTRAPOLATION.
    #[test]
    fn extrapolation_is_bounded_and_clear_holds() {
        let mut m = ToolMotion::default();
        assert!(m.target_at(0.0, 10.0, 10.0).is_none());
        for k in 0..10 {
            let s = k as f64 * 1e-3;
            m.offer(Some(s), s, at(s));
        }
        let far = m.target_at(10.0, 10.0, 10.0).unwrap().translation.vector.x;
        assert!((far - (0.009 + MAX_EXTRAPOLATION)).abs() < 1e-12, "{far}");
        // the speed cap: 1 m/s carried at most 0.5 m/s
        let capped = m.target_at(10.0, 0.5, 10.0).unwrap().translation.vector.x;
        assert!(
            (capped - (0.009 + 0.5 * MAX_EXTRAPOLATION)).abs() < 1e-12,
            "{capped}"
        );
        // an older stamp: a new time base, no velocity from the old one
        m.offer(Some(0.0), 0.02, at(0.5));
        assert_eq!(m.velocity().0, V3::zeros());
        m.clear();
        assert!(m.target_at(1.0, 10.0, 10.0).is_none());
        // stamps 1 ns apart (a counter): no velocity from them
        m.offer(Some(1.0), 1.0, at(0.0));
        m.offer(Some(1.0 + 1e-9), 1.0, at(0.1));
        assert_eq!(m.velocity().0, V3::zeros());
    }

    #[test]
    fn filter_and_saturation() {
        let mut f = WrenchFilter::default();
        let w = |x: f64| Wrench {
            force: V3::new(x, 0.0, 0.0),
            torque: V3::zeros(),
        };
        assert_eq!(f.update(w(0.0), 1e-3, 0.01).force.x, 0.0);
        // a unit step: after one time constant 1 − 1/e of the way
        let mut y = 0.0;
        for _ in 0..10 {
            y = f.update(w(1.0), 1e-3, 0.01).force.x;
        }
        assert!((y - (1.0 - (-1.0f64).exp())).abs() < 1e-12, "{y}");
        // tau 0 passes through
        assert_eq!(f.update(w(3.0), 1e-3, 0.0).force.x, 3.0);
        let (s, cut) = saturate(w(5.0), 2.0, 0.0);
        assert!(cut && (s.force.x - 2.0).abs() < 1e-12);
        let (s, cut) = saturate(w(1.0), 2.0, 1.0);
        assert!(!cut && s.force.x == 1.0);
        assert!(!saturate(w(1e9), 0.0, 0.0).1);
    }

    /// Force generated from known K and D along an exciting path: the fit
    /// returns them (to the ridge's bias, ~1e-3) and the force at the
    /// newest sample.
    #[test]
    fn local_model_recovers_stiffness_and_damping() {
        let k = Matrix3::new(-200.0, 10.0, 0.0, 0.0, -150.0, 5.0, 0.0, 0.0, -300.0);
        let d = Matrix3::new(-2.0, 0.0, 0.0, 0.5, -3.0, 0.0, 0.0, 0.0, -1.0);
        let f0 = V3::new(0.1, -0.2, 4.0);
        let mut m = LocalModel::default();
        let mut last = (V3::zeros(), V3::zeros());
        for i in 0..MODEL_WINDOW * 2 {
            let t = i as f64 * 1e-3;
            let w = [200.0, 290.0, 410.0];
            let x = V3::new(
                1e-3 * (w[0] * t).sin(),
                1e-3 * (w[1] * t).sin(),
                1e-3 * (w[2] * t).sin(),
            );
            let v = V3::new(
                1e-3 * w[1] * (w[1] * t).cos(),
                1e-3 * w[2] * (w[2] * t).cos(),
                1e-3 * w[0] * (w[0] * t).cos(),
            );
            m.push(x, v, f0 + k * x + d * v);
            last = (x, v);
        }
        let fit = m.fit();
        assert!(fit.valid);
        // ridge bias ~1e-3 of each slope, plus what it shifts between
        // correlated regressors: 2 % of the largest entry
        assert!(
            (fit.stiffness - k).abs().max() < 0.02 * 300.0,
            "{}",
            fit.stiffness
        );
        assert!(
            (fit.damping - d).abs().max() < 0.02 * 3.0,
            "{}",
            fit.damping
        );
        let want = f0 + k * last.0 + d * last.1;
        assert!(
            (fit.force - want).norm() < 0.02 * want.norm(),
            "{} vs {want}",
            fit.force
        );
    }

    /// A still tool: no slope is invented, the force is the mean.
    #[test]
    fn local_model_of_a_still_tool_is_its_mean_force() {
        let mut m = LocalModel::default();
        for i in 0..MODEL_WINDOW {
            let f = V3::new(0.0, 0.0, 1.0 + if i % 2 == 0 { 0.1 } else { -0.1 });
            m.push(V3::new(0.2, 0.2, 0.3), V3::zeros(), f);
        }
        let fit = m.fit();
        assert!(fit.valid);
        assert_eq!(fit.stiffness, Matrix3::zeros());
        assert_eq!(fit.damping, Matrix3::zeros());
        assert!((fit.force.z - 1.0).abs() < 1e-12);
    }
}
