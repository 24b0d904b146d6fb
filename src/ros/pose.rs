//! Checks on incoming tool poses. Pure.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use ros2_interfaces_jazzy_serde::geometry_msgs::msg::PoseStamped;

/// Why a pose was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseReject {
    /// A coordinate or quaternion component is NaN or infinite (dropped).
    NonFinite,
    /// The quaternion's norm is (nearly) zero: no rotation at all (dropped).
    BadQuaternion,
    /// The quaternion is not unit length beyond [`QUAT_NORM2_TOLERANCE`] (dropped).
    NonUnitQuaternion,
    /// The position is farther than the margin outside the container (dropped).
    OutOfBounds,
    /// The stamp is older than the last accepted one of that tool (ignored).
    Stale,
}

impl PoseReject {
    /// Dropped poses count towards the WARN in diagnostics; stale ones do not.
    pub fn is_drop(&self) -> bool {
        !matches!(self, PoseReject::Stale)
    }
}

/// Stamp as (sec, nanosec); (0, 0) means "not stamped".
pub type Stamp = (i32, u32);

/// Norm below which a quaternion counts as zero.
pub const QUAT_ZERO_NORM: f64 = 1e-6;

/// Largest |‖q‖² − 1| that is renormalised and accepted. A unit quaternion
/// written with 4 significant digits, or sent through float32, is within
/// about 1e-3 of unit norm; an error of more than 1 % in ‖q‖² means the
/// sender is not sending a rotation (for example Euler angles or an
/// uninitialised message), so the pose is dropped instead of guessed.
pub const QUAT_NORM2_TOLERANCE: f64 = 1e-2;

/// Wall time after the last accepted pose of a tool from which an older
/// stamp is taken as a new time base (a restarted publisher, a looping bag,
/// a reset simulated clock) instead of stale. It also bounds how long one
/// pose stamped far in the future can block the tool.
pub const STALE_RESET_S: f64 = 1.0;

/// Validates a pose against the container [lo, hi] grown by `margin` and
/// the last accepted stamp. Unstamped poses (0, 0) are never stale.
/// Returns the pose (quaternion renormalised) and whether it needed
/// renormalising.
pub fn check_pose(
    position: [f64; 3],
    quat_xyzw: [f64; 4],
    stamp: Stamp,
    last: Option<Stamp>,
    lo: Vector3<f64>,
    hi: Vector3<f64>,
    margin: f64,
) -> Result<(Isometry3<f64>, bool), PoseReject> {
    if !position
        .iter()
        .chain(quat_xyzw.iter())
        .all(|x| x.is_finite())
    {
        return Err(PoseReject::NonFinite);
    }
    let [x, y, z, w] = quat_xyzw;
    let q = Quaternion::new(w, x, y, z);
    let n = q.norm();
    // a finite quaternion can still overflow its norm (components ~1e200)
    if !n.is_finite() {
        return Err(PoseReject::NonUnitQuaternion);
    }
    if n <= QUAT_ZERO_NORM {
        return Err(PoseReject::BadQuaternion);
    }
    let err2 = (n * n - 1.0).abs();
    if err2 > QUAT_NORM2_TOLERANCE {
        return Err(PoseReject::NonUnitQuaternion);
    }
    let p = Vector3::from(position);
    for a in 0..3 {
        if p[a] < lo[a] - margin || p[a] > hi[a] + margin {
            return Err(PoseReject::OutOfBounds);
        }
    }
    if stamp != (0, 0) {
        if let Some(l) = last {
            if stamp < l {
                return Err(PoseReject::Stale);
            }
        }
    }
    Ok((
        Isometry3::from_parts(Translation3::from(p), UnitQuaternion::from_quaternion(q)),
        err2 > 0.0,
    ))
}

/// Counts of what happened to the poses of all tools, since start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PoseCounters {
    /// Samples taken from the subscriptions (decoded or not).
    pub received: u64,
    /// Samples the DDS layer could not decode into a PoseStamped.
    pub decode_errors: u64,
    pub non_finite: u64,
    pub zero_quaternion: u64,
    pub non_unit_quaternion: u64,
    pub out_of_bounds: u64,
    pub stale: u64,
    /// Accepted poses whose quaternion was renormalised (within tolerance).
    pub renormalised: u64,
    /// Accepted poses overtaken by a newer accepted pose of the same tool
    /// in the same I/O pass (only the newest is sent to the simulation).
    pub coalesced: u64,
    /// Accepted poses sent to the simulation.
    pub applied: u64,
    /// Older stamps taken as a new time base after [`STALE_RESET_S`].
    pub stamp_resets: u64,
}

impl PoseCounters {
    /// Poses dropped as invalid (not counting stale ones or decode errors).
    pub fn dropped(&self) -> u64 {
        self.non_finite + self.zero_quaternion + self.non_unit_quaternion + self.out_of_bounds
    }

    fn count(&mut self, why: PoseReject) {
        match why {
            PoseReject::NonFinite => self.non_finite += 1,
            PoseReject::BadQuaternion => self.zero_quaternion += 1,
            PoseReject::NonUnitQuaternion => self.non_unit_quaternion += 1,
            PoseReject::OutOfBounds => self.out_of_bounds += 1,
            PoseReject::Stale => self.stale += 1,
        }
    }

    /// (diagnostics key, value) pairs, in a fixed order.
    pub fn key_values(&self) -> Vec<(&'static str, u64)> {
        vec![
            ("poses_received_total", self.received),
            ("poses_applied_total", self.applied),
            ("poses_coalesced_total", self.coalesced),
            ("poses_renormalised_total", self.renormalised),
            ("pose_decode_errors_total", self.decode_errors),
            ("pose_non_finite_total", self.non_finite),
            ("pose_zero_quaternion_total", self.zero_quaternion),
            ("pose_non_unit_quaternion_total", self.non_unit_quaternion),
            ("pose_out_of_bounds_total", self.out_of_bounds),
            ("stale_poses_total", self.stale),
            ("pose_stamp_resets_total", self.stamp_resets),
        ]
    }
}

/// One tool's pose intake: validates every sample of an I/O pass in order
/// and keeps the newest accepted one.
#[derive(Debug, Clone, Default)]
pub struct PoseIntake {
    last_stamp: Option<Stamp>,
    /// Wall time [s, any origin] of the last accepted pose.
    last_accept_t: Option<f64>,
    /// The newest accepted pose of the current pass.
    pending: Option<Isometry3<f64>>,
}

impl PoseIntake {
    /// Checks one received pose at wall time `now_s`; counts the outcome.
    #[allow(clippy::too_many_arguments)]
    pub fn offer(
        &mut self,
        msg: &PoseStamped,
        now_s: f64,
        lo: Vector3<f64>,
        hi: Vector3<f64>,
        margin: f64,
        c: &mut PoseCounters,
    ) -> Result<(), PoseReject> {
        c.received += 1;
        let pp = &msg.pose.position;
        let q = &msg.pose.orientation;
        let stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec);
        let mut r = check_pose(
            [pp.x, pp.y, pp.z],
            [q.x, q.y, q.z, q.w],
            stamp,
            self.last_stamp,
            lo,
            hi,
            margin,
        );
        if r == Err(PoseReject::Stale)
            && self
                .last_accept_t
                .is_some_and(|t| now_s - t >= STALE_RESET_S)
        {
            c.stamp_resets += 1;
            r = check_pose(
                [pp.x, pp.y, pp.z],
                [q.x, q.y, q.z, q.w],
                stamp,
                None,
                lo,
                hi,
                margin,
            );
        }
        match r {
            Ok((iso, renormalised)) => {
                if stamp != (0, 0) {
                    self.last_stamp = Some(stamp);
                }
                self.last_accept_t = Some(now_s);
                c.renormalised += renormalised as u64;
                if self.pending.replace(iso).is_some() {
                    c.coalesced += 1;
                }
                Ok(())
            }
            Err(why) => {
                c.count(why);
                Err(why)
            }
        }
    }

    /// Ends a pass: the newest accepted pose, if any, to send on.
    pub fn take(&mut self, c: &mut PoseCounters) -> Option<Isometry3<f64>> {
        let p = self.pending.take();
        c.applied += p.is_some() as u64;
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chk(
        p: [f64; 3],
        q: [f64; 4],
        s: Stamp,
        last: Option<Stamp>,
    ) -> Result<(Isometry3<f64>, bool), PoseReject> {
        check_pose(
            p,
            q,
            s,
            last,
            Vector3::zeros(),
            Vector3::new(1.0, 1.0, 1.0),
            0.5,
        )
    }

    #[test]
    fn accepts_and_renormalises_within_tolerance() {
        // ‖q‖² = 1.0049: within 1e-2, renormalised
        let (iso, renorm) = chk([0.5, 0.5, 1.2], [0.0, 0.0, 0.0, 1.00245], (1, 0), None).unwrap();
        assert!(renorm);
        assert!((iso.rotation.quaternion().norm() - 1.0).abs() < 1e-12);
        assert_eq!(iso.translation.vector, Vector3::new(0.5, 0.5, 1.2));
        let (_, renorm) = chk([0.5; 3], [0.0, 0.0, 0.0, 1.0], (1, 0), None).unwrap();
        assert!(!renorm);
    }

    #[test]
    fn rejects() {
        let q = [0.0, 0.0, 0.0, 1.0];
        assert_eq!(
            chk([f64::NAN, 0.0, 0.0], q, (0, 0), None),
            Err(PoseReject::NonFinite)
        );
        assert_eq!(
            chk([0.0; 3], [0.0, f64::INFINITY, 0.0, 1.0], (0, 0), None),
            Err(PoseReject::NonFinite)
        );
        assert_eq!(
            chk([0.0; 3], [0.0; 4], (0, 0), None),
            Err(PoseReject::BadQuaternion)
        );
        assert_eq!(
            chk([0.0; 3], [0.0, 0.0, 0.0, 2.0], (0, 0), None),
            Err(PoseReject::NonUnitQuaternion)
        );
        assert_eq!(
            chk([0.0; 3], [0.0, 0.0, 0.0, 0.99], (0, 0), None),
            Err(PoseReject::NonUnitQuaternion)
        );
        // finite components whose norm overflows
        assert_eq!(
            chk([0.0; 3], [1e200, 0.0, 0.0, 1e200], (0, 0), None),
            Err(PoseReject::NonUnitQuaternion)
        );
        assert_eq!(
            chk([2.0, 0.0, 0.0], q, (0, 0), None),
            Err(PoseReject::OutOfBounds)
        );
        assert_eq!(
            chk([0.0, -0.6, 0.0], q, (0, 0), None),
            Err(PoseReject::OutOfBounds)
        );
        assert_eq!(
            chk([0.0; 3], q, (5, 0), Some((5, 1))),
            Err(PoseReject::Stale)
        );
        assert!(!PoseReject::Stale.is_drop());
        assert!(PoseReject::OutOfBounds.is_drop());
        // same stamp, newer stamp and unstamped are fine
        assert!(chk([0.0; 3], q, (5, 1), Some((5, 1))).is_ok());
        assert!(chk([0.0; 3], q, (6, 0), Some((5, 1))).is_ok());
        assert!(chk([0.0; 3], q, (0, 0), Some((5, 1))).is_ok());
    }

    fn msg(x: f64, w: f64, sec: i32) -> PoseStamped {
        let mut m = PoseStamped::default();
        m.header.stamp.sec = sec;
        m.pose.position.x = x;
        m.pose.orientation.w = w;
        m
    }

    /// Every kind is counted once; only the newest accepted pose of a pass
    /// goes on, the others are counted as coalesced.
    #[test]
    fn intake_counts_and_coalesces() {
        let (lo, hi) = (Vector3::zeros(), Vector3::new(1.0, 1.0, 1.0));
        let mut c = PoseCounters::default();
        let mut t = PoseIntake::default();
        let mut offer = |m: &PoseStamped, now: f64, c: &mut PoseCounters| {
            t.offer(m, now, lo, hi, 0.5, c).map(|_| ())
        };
        assert!(offer(&msg(0.1, 1.0, 10), 0.0, &mut c).is_ok());
        assert!(offer(&msg(0.2, 1.001, 11), 0.0, &mut c).is_ok());
        assert!(offer(&msg(f64::NAN, 1.0, 12), 0.0, &mut c).is_err());
        assert!(offer(&msg(0.3, 0.0, 12), 0.0, &mut c).is_err());
        assert!(offer(&msg(0.3, 3.0, 12), 0.0, &mut c).is_err());
        assert!(offer(&msg(9.0, 1.0, 12), 0.0, &mut c).is_err());
        assert_eq!(
            offer(&msg(0.3, 1.0, 9), 0.5, &mut c),
            Err(PoseReject::Stale)
        );
        // an older stamp long after the last accepted one: new time base
        assert!(offer(&msg(0.4, 1.0, 1), 0.0 + STALE_RESET_S, &mut c).is_ok());
        let got = t.take(&mut c).unwrap();
        assert_eq!(got.translation.vector.x, 0.4);
        assert!(t.take(&mut c).is_none());
        assert_eq!(
            c,
            PoseCounters {
                received: 8,
                decode_errors: 0,
                non_finite: 1,
                zero_quaternion: 1,
                non_unit_quaternion: 1,
                out_of_bounds: 1,
                stale: 1,
                renormalised: 1,
                coalesced: 2,
                applied: 1,
                stamp_resets: 1,
            }
        );
        assert_eq!(c.dropped(), 4);
    }
}
