//! Scripted tool paths: keyframes of pose against simulated time, linear in
//! position and slerp in orientation, held at the ends or looped. The
//! offline runs and the node (until a pose arrives on the tool's topic)
//! move a tool along its path.

use crate::params::ParamError;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// One keyframe: where the tool frame is at simulated time `t`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Keyframe {
    /// Simulated time [s], ≥ 0, strictly increasing along the path.
    pub t: f64,
    /// Position of the tool frame [m].
    pub position: [f64; 3],
    /// Orientation, quaternion [x, y, z, w] (ROS order); identity if left out.
    #[serde(default = "super::identity_quat")]
    pub orientation: [f64; 4],
}

/// A tool's scripted path. In YAML:
/// `path: {loop: true, keyframes: [{t: 0, position: [..]}, {t: 2, position: [..]}]}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToolPath {
    /// At least one keyframe, in increasing `t`.
    pub keyframes: Vec<Keyframe>,
    /// Repeat the path with period t_last − t_first; the last keyframe must
    /// then equal the first (else the tool would jump at each wrap).
    #[serde(rename = "loop", default)]
    pub looped: bool,
}

/// A keyframe's orientation as a unit quaternion (normalised; validated
/// beforehand to be normalisable).
fn rotation(k: &Keyframe) -> UnitQuaternion<f64> {
    let [x, y, z, w] = k.orientation;
    UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
}

fn pose(k: &Keyframe) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(Vector3::from(k.position)), rotation(k))
}

impl ToolPath {
    /// The pose at simulated time `t`: the first keyframe before it, the
    /// last after it (unless looped), between two keyframes linear in
    /// position and slerp (shortest arc) in orientation.
    pub fn pose_at(&self, t: f64) -> Isometry3<f64> {
        let ks = &self.keyframes;
        let (first, last) = (&ks[0], &ks[ks.len() - 1]);
        let span = last.t - first.t;
        let t = if self.looped && span > 0.0 && t > last.t {
            first.t + (t - first.t).rem_euclid(span)
        } else {
            t
        };
        if t.is_nan() || t <= first.t {
            // before the start, and a NaN time, hold the first pose
            return pose(first);
        }
        if t >= last.t {
            return pose(last);
        }
        // the segment [ks[i], ks[i+1]] holding t
        let i = ks.partition_point(|k| k.t <= t) - 1;
        let (a, b) = (&ks[i], &ks[i + 1]);
        let s = (t - a.t) / (b.t - a.t);
        let p = Vector3::from(a.position).lerp(&Vector3::from(b.position), s);
        let (qa, mut qb) = (rotation(a), rotation(b));
        if qa.coords.dot(&qb.coords) < 0.0 {
            // q and −q are one rotation: take the short way round
            qb = UnitQuaternion::new_unchecked(-qb.into_inner());
        }
        let q = qa.try_slerp(&qb, s, 1e-12).unwrap_or(qa);
        Isometry3::from_parts(Translation3::from(p), q)
    }

    /// Checks the path of `tools[k]`; the first failure names its field.
    pub fn validate(&self, k: usize) -> Result<(), ParamError> {
        let f = |s: String| format!("tools[{k}].path.{s}");
        if self.keyframes.is_empty() {
            return Err(ParamError::new(
                f("keyframes".into()),
                "needs at least one keyframe",
            ));
        }
        for (j, kf) in self.keyframes.iter().enumerate() {
            let g = |s: &str| f(format!("keyframes[{j}].{s}"));
            if !kf.t.is_finite() || kf.t < 0.0 {
                return Err(ParamError::new(
                    g("t"),
                    format!("must be a finite time >= 0 s, got {}", kf.t),
                ));
            }
            if j > 0 && kf.t <= self.keyframes[j - 1].t {
                return Err(ParamError::new(
                    g("t"),
                    format!(
                        "must be later than the keyframe before ({} s), got {} s",
                        self.keyframes[j - 1].t,
                        kf.t
                    ),
                ));
            }
            if !kf.position.iter().all(|x| x.is_finite()) {
                return Err(ParamError::new(
                    g("position"),
                    format!("must be finite, got {:?}", kf.position),
                ));
            }
            let q = kf.orientation;
            let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
            if !n.is_finite() || n < 1e-6 {
                return Err(ParamError::new(
                    g("orientation"),
                    format!("cannot be normalised: {q:?}"),
                ));
            }
        }
        if self.looped {
            let (a, b) = (
                &self.keyframes[0],
                &self.keyframes[self.keyframes.len() - 1],
            );
            if self.keyframes.len() < 2 {
                return Err(ParamError::new(
                    f("loop".into()),
                    "a looped path needs at least two keyframes",
                ));
            }
            let (pa, pb) = (pose(a), pose(b));
            let gap = (pa.translation.vector - pb.translation.vector).norm();
            let turn = pa.rotation.angle_to(&pb.rotation);
            // 1 µm and 1 µrad: equal up to the digits a scene file carries
            if gap > 1e-6 || turn > 1e-6 {
                return Err(ParamError::new(
                    f("loop".into()),
                    format!(
                        "a looped path must end where it starts (last keyframe = first), \
                         else the tool jumps at each wrap: {gap:.3e} m and {turn:.3e} rad apart"
                    ),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kf(t: f64, x: f64, yaw: f64) -> Keyframe {
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
        Keyframe {
            t,
            position: [x, 0.0, 0.0],
            orientation: [q.i, q.j, q.k, q.w],
        }
    }

    #[test]
    fn interpolates_linearly_and_by_slerp_and_holds_the_ends() {
        let p = ToolPath {
            keyframes: vec![kf(1.0, 0.0, 0.0), kf(3.0, 0.4, 1.0)],
            looped: false,
        };
        p.validate(0).unwrap();
        let m = p.pose_at(2.0);
        // halfway: x = 0.2, yaw = 0.5 rad (slerp is uniform in angle)
        assert!((m.translation.x - 0.2).abs() < 1e-12);
        assert!((m.rotation.euler_angles().2 - 0.5).abs() < 1e-12);
        assert_eq!(p.pose_at(0.0).translation.x, 0.0);
        assert_eq!(p.pose_at(f64::NAN).translation.x, 0.0);
        assert!((p.pose_at(10.0).translation.x - 0.4).abs() < 1e-12);
    }

    #[test]
    fn slerp_takes_the_short_way_round() {
        // yaw 3.0 and −3.0 rad are 0.283 rad apart across ±π, not 6 rad
        let a = kf(0.0, 0.0, 3.0);
        let mut b = kf(1.0, 0.0, -3.0);
        // the same rotation written as −q must not change the path
        for c in &mut b.orientation {
            *c = -*c;
        }
        let p = ToolPath {
            keyframes: vec![a, b],
            looped: false,
        };
        let mid = p.pose_at(0.5).rotation.euler_angles().2;
        assert!((mid.abs() - std::f64::consts::PI).abs() < 1e-9, "{mid}");
    }

    #[test]
    fn a_loop_wraps_with_its_period() {
        let p = ToolPath {
            keyframes: vec![kf(0.5, 0.0, 0.0), kf(1.5, 1.0, 0.0), kf(2.5, 0.0, 0.0)],
            looped: true,
        };
        p.validate(0).unwrap();
        // period 2 s: t = 5 is t = 1 of the first lap, x = 0.5
        assert!((p.pose_at(5.0).translation.x - 0.5).abs() < 1e-12);
        assert!((p.pose_at(1.0).translation.x - 0.5).abs() < 1e-12);
    }

    #[test]
    fn scene_files_carry_paths_and_name_a_bad_one() {
        let s = crate::Scene::load("stirring").unwrap();
        let path = s.tools[0].path.as_ref().unwrap();
        assert!(path.looped && path.keyframes.len() == 9);
        // the tool starts where its path does
        assert_eq!(s.tools[0].pose(), path.pose_at(0.0));
        let yaml = include_str!("../../config/scenes/stirring.yaml")
            .replace("{t: 8.0, position: [0.95,", "{t: 8.0, position: [0.9,");
        let e = crate::Scene::from_yaml(&yaml, "s.yaml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("tools[0].path.loop") && e.contains("end where it starts"),
            "{e}"
        );
        let yaml = yaml.replace("loop: true", "loop: true\n      speed: 2");
        let e = crate::Scene::from_yaml(&yaml, "s.yaml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("speed"), "{e}");
    }

    #[test]
    fn bad_paths_are_refused_with_the_field() {
        let bad = |keyframes: Vec<Keyframe>, looped: bool| {
            ToolPath { keyframes, looped }.validate(2).unwrap_err()
        };
        let e = bad(vec![], false);
        assert_eq!(e.field, "tools[2].path.keyframes");
        let e = bad(vec![kf(1.0, 0.0, 0.0), kf(1.0, 1.0, 0.0)], false);
        assert_eq!(e.field, "tools[2].path.keyframes[1].t");
        assert!(e.reason.contains("later"), "{}", e.reason);
        let e = bad(vec![kf(-1.0, 0.0, 0.0)], false);
        assert_eq!(e.field, "tools[2].path.keyframes[0].t");
        let mut k = kf(0.0, 0.0, 0.0);
        k.position[1] = f64::INFINITY;
        assert_eq!(
            bad(vec![k], false).field,
            "tools[2].path.keyframes[0].position"
        );
        k = kf(0.0, 0.0, 0.0);
        k.orientation = [0.0; 4];
        assert_eq!(
            bad(vec![k], false).field,
            "tools[2].path.keyframes[0].orientation"
        );
        let e = bad(vec![kf(0.0, 0.0, 0.0), kf(1.0, 0.1, 0.0)], true);
        assert_eq!(e.field, "tools[2].path.loop");
        assert!(e.reason.contains("end where it starts"), "{}", e.reason);
        assert_eq!(
            bad(vec![kf(0.0, 0.0, 0.0)], true).field,
            "tools[2].path.loop"
        );
    }
}
