//! What a haptic loop needs around the solver, per tool (pure, no DDS):
//! - [`ToolMotion`]: the tool's commanded motion from the poses' stamps,
//!   not their arrival times, so uneven delivery does not become force noise;
//! - [`WrenchFilter`]: a first-order low-pass and a saturation of the wrench;
//! - [`LocalModel`]: wrench ≈ w0 + K·(x − x0) + D·(v − v0) (force and
//!   torque), fitted over the recent steps, so a servo loop faster than the
//!   fluid can interpolate.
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
/// for the step). When no newer pose comes, the carried offset fades back
/// to zero over the same time again, so a stream that stops leaves the tool
/// on its last pose, not beyond it (a publisher that sends a goal and stops
/// means the goal). Only a stream whose last two stamps are at most this
/// far apart is extrapolated: slower senders get their poses as they are.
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
    /// Stamp interval of the last two poses [s] (infinite with one).
    interval: f64,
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
        self.interval = self
            .poses
            .back()
            .map_or(f64::INFINITY, |&(last, _)| s - last);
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
        let since = (now - (s + floor)).max(0.0);
        let tau = if self.interval > MAX_EXTRAPOLATION {
            0.0
        } else if since <= MAX_EXTRAPOLATION {
            since
        } else {
            (2.0 * MAX_EXTRAPOLATION - since).max(0.0)
        };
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

/// The fitted model of the wrench, at the newest sample (x0, v0): world
/// frame, the torque about the tool origin. Only the tool's position and
/// linear velocity are regressors (its orientation and angular velocity
/// are not).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WrenchModel {
    /// The force the model gives at (x0, v0) [N].
    pub force: V3,
    /// ∂f/∂x [N/m].
    pub stiffness: Matrix3<f64>,
    /// ∂f/∂v [N·s/m].
    pub damping: Matrix3<f64>,
    /// The torque the model gives at (x0, v0) [N·m].
    pub torque: V3,
    /// ∂τ/∂x [N·m/m].
    pub torque_stiffness: Matrix3<f64>,
    /// ∂τ/∂v [N·m·s/m].
    pub torque_damping: Matrix3<f64>,
    /// At least half a window of samples, a finite solution (force and
    /// torque alike).
    pub valid: bool,
}

impl Default for WrenchModel {
    fn default() -> WrenchModel {
        WrenchModel {
            force: V3::zeros(),
            stiffness: Matrix3::zeros(),
            damping: Matrix3::zeros(),
            torque: V3::zeros(),
            torque_stiffness: Matrix3::zeros(),
            torque_damping: Matrix3::zeros(),
            valid: false,
        }
    }
}

/// Least squares of force and torque against position and velocity over
/// the last [`MODEL_WINDOW`] steps.
#[derive(Debug, Clone, Default)]
pub struct LocalModel {
    /// (x, v, wrench) per step, oldest first.
    samples: VecDeque<(V3, V3, Wrench)>,
}

impl LocalModel {
    pub fn push(&mut self, x: V3, v: V3, w: Wrench) {
        if self.samples.len() == MODEL_WINDOW {
            self.samples.pop_front();
        }
        self.samples.push_back((x, v, w));
    }

    pub fn reset(&mut self) {
        self.samples.clear();
    }

    /// The fit at the newest sample. Regressors are centred and scaled to
    /// unit spread, so the ridge weight means the same for millimetres and
    /// metres; slopes of a regressor that does not move are zero. Force
    /// and torque share the regressors, so one normal matrix serves both:
    /// six right-hand sides, one solve.
    pub fn fit(&self) -> WrenchModel {
        let n = self.samples.len();
        let Some(&(x0, v0, _)) = self.samples.back() else {
            return WrenchModel::default();
        };
        let nf = n as f64;
        let (mut mx, mut mv) = (V3::zeros(), V3::zeros());
        let (mut mf, mut mt) = (V3::zeros(), V3::zeros());
        for (x, v, w) in &self.samples {
            mx += x;
            mv += v;
            mf += w.force;
            mt += w.torque;
        }
        mx /= nf;
        mv /= nf;
        mf /= nf;
        mt /= nf;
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
        // right-hand sides: columns 0..3 the force, 3..6 the torque
        let mut atb = SMatrix::<f64, 6, 6>::zeros();
        for (x, v, w) in &self.samples {
            let r = row(x, v);
            ata += r * r.transpose();
            let (df, dt) = (w.force - mf, w.torque - mt);
            let b = SVector::<f64, 6>::new(df.x, df.y, df.z, dt.x, dt.y, dt.z);
            atb += r * b.transpose();
        }
        let Some(chol) = ata.cholesky() else {
            return WrenchModel::default();
        };
        // coefficients on the scaled regressors; slope = coef · scale
        let c = chol.solve(&atb);
        // (∂/∂x, ∂/∂v) of the output components col..col + 3
        let slopes = |col: usize| {
            let mut kx = Matrix3::zeros();
            let mut kv = Matrix3::zeros();
            for i in 0..3 {
                for a in 0..3 {
                    kx[(i, a)] = c[(a, col + i)] * scale[a];
                    kv[(i, a)] = c[(3 + a, col + i)] * scale[3 + a];
                }
            }
            (kx, kv)
        };
        let (stiffness, damping) = slopes(0);
        let (torque_stiffness, torque_damping) = slopes(3);
        let force = mf + stiffness * (x0 - mx) + damping * (v0 - mv);
        let torque = mt + torque_stiffness * (x0 - mx) + torque_damping * (v0 - mv);
        let ok = force
            .iter()
            .chain(stiffness.iter())
            .chain(damping.iter())
            .chain(torque.iter())
            .chain(torque_stiffness.iter())
            .chain(torque_damping.iter())
            .all(|z| z.is_finite());
        if !ok {
            return WrenchModel::default();
        }
        WrenchModel {
            force,
            stiffness,
            damping,
            torque,
            torque_stiffness,
            torque_damping,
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

    fn wrench(force: V3, torque: V3) -> Wrench {
        Wrench { force, torque }
    }

    /// The exciting path of the model tests at step `i` (1 kHz): each axis
    /// of x a 1-mm sine, each of v the speed of another axis, so position
    /// and velocity regressors are not collinear.
    fn exciting_path(i: usize) -> (V3, V3) {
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
        (x, v)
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

    /// Poses that stop: the target moves on for at most MAX_EXTRAPOLATION,
    /// then back onto the last pose over as long again, and stays there.
    #[test]
    fn extrapolation_is_bounded_and_clear_holds() {
        let mut m = ToolMotion::default();
        assert!(m.target_at(0.0, 10.0, 10.0).is_none());
        for k in 0..10 {
            let s = k as f64 * 1e-3;
            m.offer(Some(s), s, at(s));
        }
        let x = |m: &ToolMotion, t: f64, vmax: f64| {
            m.target_at(t, vmax, 10.0).unwrap().translation.vector.x
        };
        let last = 9.0 * 1e-3; // the last pose, as offered
        let peak = x(&m, last + MAX_EXTRAPOLATION, 10.0);
        assert!((peak - (last + MAX_EXTRAPOLATION)).abs() < 1e-12, "{peak}");
        let half_back = x(&m, last + 1.5 * MAX_EXTRAPOLATION, 10.0);
        assert!(
            (half_back - (last + 0.5 * MAX_EXTRAPOLATION)).abs() < 1e-12,
            "{half_back}"
        );
        // the regression this pins: a stream that stopped left the tool
        // 1 m/s × MAX_EXTRAPOLATION beyond its last pose for good
        assert_eq!(x(&m, 10.0, 10.0), last);
        // the speed cap: 1 m/s carried at most 0.5 m/s
        let capped = x(&m, last + MAX_EXTRAPOLATION, 0.5);
        assert!(
            (capped - (last + 0.5 * MAX_EXTRAPOLATION)).abs() < 1e-12,
            "{capped}"
        );
        // a slow sender (poses 50 ms apart): its poses as they are
        let mut slow = ToolMotion::default();
        slow.offer(Some(0.0), 0.0, at(0.0));
        slow.offer(Some(0.05), 0.05, at(0.05));
        assert_eq!(x(&slow, 0.055, 10.0), 0.05);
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
            let (x, v) = exciting_path(i);
            m.push(x, v, wrench(f0 + k * x + d * v, V3::zeros()));
            last = (x, v);
        }
        let fit = m.fit();
        assert!(fit.valid);
        // a torque that is zero throughout is modelled as zero, to round-off
        assert!(fit.torque.norm() < 1e-12, "{}", fit.torque);
        assert!(fit.torque_stiffness.abs().max() < 1e-9);
        assert!(fit.torque_damping.abs().max() < 1e-12);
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

    /// Torque generated from known A = ∂τ/∂x, B = ∂τ/∂v and τ at a
    /// reference point, plus uniform noise, along the exciting path with a
    /// force from other K, D beside it: the fit returns A, B and the torque
    /// at the newest sample, and the force part is what it is without the
    /// torque (the two share the normal matrix, not their solutions).
    #[test]
    fn local_model_recovers_torque_slopes() {
        let k = Matrix3::new(-200.0, 10.0, 0.0, 0.0, -150.0, 5.0, 0.0, 0.0, -300.0);
        let d = Matrix3::new(-2.0, 0.0, 0.0, 0.5, -3.0, 0.0, 0.0, 0.0, -1.0);
        let f0 = V3::new(0.1, -0.2, 4.0);
        // not symmetric, every entry non-zero: a transposed or misplaced
        // entry of the solution cannot pass
        let a = Matrix3::new(3.0, -12.0, 7.0, 15.0, 2.0, -9.0, -4.0, 11.0, -6.0);
        let b = Matrix3::new(0.05, 0.3, -0.2, -0.25, 0.1, 0.15, 0.4, -0.35, -0.08);
        let tau0 = V3::new(0.02, -0.05, 0.01);
        // the reference point is off the path's centre, so τ0 is not the mean
        let (xr, vr) = (V3::new(2e-3, -1e-3, 5e-4), V3::new(0.1, -0.05, 0.2));
        let tau = |x: V3, v: V3| tau0 + a * (x - xr) + b * (v - vr);
        let noise_amp = 1e-4; // N·m, uniform in ±noise_amp
        let mut seed: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut noise = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            noise_amp * ((seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0)
        };
        let mut m = LocalModel::default();
        let mut force_only = LocalModel::default();
        let mut last = (V3::zeros(), V3::zeros());
        for i in 0..MODEL_WINDOW * 2 {
            let (x, v) = exciting_path(i);
            let f = f0 + k * x + d * v;
            let n = V3::new(noise(), noise(), noise());
            m.push(x, v, wrench(f, tau(x, v) + n));
            force_only.push(x, v, wrench(f, V3::zeros()));
            last = (x, v);
        }
        let fit = m.fit();
        assert!(fit.valid);
        // ∂τ/∂x: the ridge's bias (1e-3 per normalised slope, shifted
        // between correlated regressors) gives 0.023 here without noise,
        // 0.15 % of the largest entry: 0.5 % allowed; the noise (σ ≈ 6e-5
        // N·m over a 0.7-mm spread and 64 samples) ~0.01 per entry: 0.05
        let ea = (fit.torque_stiffness - a).abs().max();
        assert!(ea < 0.005 * 15.0 + 0.05, "{ea}: {}", fit.torque_stiffness);
        // ∂τ/∂v: the ridge gives 3.8e-4 without noise, 0.1 % of the
        // largest entry: 0.5 % allowed; the noise over a ≥ 0.14-m/s spread
        // ~5e-5 per entry: 2.5e-4
        let eb = (fit.torque_damping - b).abs().max();
        assert!(eb < 0.005 * 0.4 + 2.5e-4, "{eb}: {}", fit.torque_damping);
        // τ at the newest sample: the slopes' bias over the newest sample's
        // offset from the window's mean gives 1.1e-4 N·m without noise, the
        // noise adds ~1e-5 to the mean: 1e-3 N·m (2 % of |τ0|) allowed
        let want = tau(last.0, last.1);
        let et = (fit.torque - want).norm();
        assert!(et < 1e-3, "{et}: {} vs {want}", fit.torque);
        // the force part does not see the torque: same normal matrix, its
        // own right-hand sides (to round-off of the shared solve)
        let alone = force_only.fit();
        assert!((fit.stiffness - alone.stiffness).abs().max() < 1e-9);
        assert!((fit.damping - alone.damping).abs().max() < 1e-12);
        assert!((fit.force - alone.force).norm() < 1e-12);
        assert!((fit.stiffness - k).abs().max() < 0.02 * 300.0);
    }

    /// A still tool: no slope is invented, force and torque are the means.
    #[test]
    fn local_model_of_a_still_tool_is_its_mean_force() {
        let mut m = LocalModel::default();
        for i in 0..MODEL_WINDOW {
            let s = if i % 2 == 0 { 0.1 } else { -0.1 };
            let f = V3::new(0.0, 0.0, 1.0 + s);
            let t = V3::new(0.05 - 0.1 * s, 0.0, -0.02);
            m.push(V3::new(0.2, 0.2, 0.3), V3::zeros(), wrench(f, t));
        }
        let fit = m.fit();
        assert!(fit.valid);
        assert_eq!(fit.stiffness, Matrix3::zeros());
        assert_eq!(fit.damping, Matrix3::zeros());
        assert!((fit.force.z - 1.0).abs() < 1e-12);
        assert_eq!(fit.torque_stiffness, Matrix3::zeros());
        assert_eq!(fit.torque_damping, Matrix3::zeros());
        assert!((fit.torque - V3::new(0.05, 0.0, -0.02)).norm() < 1e-12);
    }

    /// Fewer than half a window: a model, not valid; a non-finite torque
    /// sample makes the whole model invalid and zero, as a non-finite
    /// force does.
    #[test]
    fn local_model_validity_covers_the_torque() {
        let mut m = LocalModel::default();
        for i in 0..MODEL_WINDOW / 2 - 1 {
            let (x, v) = exciting_path(i);
            m.push(x, v, wrench(V3::new(0.0, 0.0, 1.0), V3::new(0.1, 0.0, 0.0)));
        }
        assert!(!m.fit().valid);
        let (x, v) = exciting_path(MODEL_WINDOW / 2);
        m.push(x, v, wrench(V3::new(0.0, 0.0, 1.0), V3::new(0.1, 0.0, 0.0)));
        assert!(m.fit().valid);
        m.push(x, v, wrench(V3::zeros(), V3::new(f64::NAN, 0.0, 0.0)));
        assert_eq!(m.fit(), WrenchModel::default());
    }
}
