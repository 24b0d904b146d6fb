//! Checks on incoming tool poses. Pure.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// Why a pose was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseReject {
    /// A coordinate or quaternion component is NaN or infinite (dropped).
    NonFinite,
    /// The quaternion's norm is (nearly) zero (dropped).
    BadQuaternion,
    /// The position is farther than the margin outside the container (dropped).
    OutOfBounds,
    /// The stamp is older than the last accepted one (ignored).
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

/// Validates a pose against the container [lo, hi] grown by `margin` and
/// the last accepted stamp. Unstamped poses (0, 0) are never stale.
pub fn check_pose(
    position: [f64; 3],
    quat_xyzw: [f64; 4],
    stamp: Stamp,
    last: Option<Stamp>,
    lo: Vector3<f64>,
    hi: Vector3<f64>,
    margin: f64,
) -> Result<Isometry3<f64>, PoseReject> {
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
    if n.is_nan() || n <= 1e-6 {
        return Err(PoseReject::BadQuaternion);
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
    Ok(Isometry3::from_parts(
        Translation3::from(p),
        UnitQuaternion::from_quaternion(q),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chk(
        p: [f64; 3],
        q: [f64; 4],
        s: Stamp,
        last: Option<Stamp>,
    ) -> Result<Isometry3<f64>, PoseReject> {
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
    fn accepts_and_normalises() {
        let iso = chk([0.5, 0.5, 1.2], [0.0, 0.0, 0.0, 2.0], (1, 0), None).unwrap();
        assert!((iso.rotation.quaternion().norm() - 1.0).abs() < 1e-12);
        assert_eq!(iso.translation.vector, Vector3::new(0.5, 0.5, 1.2));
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
}
