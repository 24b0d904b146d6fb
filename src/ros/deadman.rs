//! Dead-man check on a tool's pose stream. Pure: the caller passes the time.
//!
//! A tool is *armed* by its first accepted pose. When no accepted pose has
//! arrived for `pose_timeout` seconds, the tool is *held*: the node makes its
//! commanded pose its current pose, so it stops where it is (it does not
//! finish a move toward a stale command) and stays in the fluid. The next
//! accepted pose releases it. A timeout of 0 disables the check.

use std::time::Instant;

#[derive(Debug, Clone, Default)]
pub struct DeadMan {
    last: Option<Instant>,
    held: bool,
}

impl DeadMan {
    /// An accepted pose arrived at `now`. Returns true when it ends a hold.
    pub fn accepted(&mut self, now: Instant) -> bool {
        self.last = Some(now);
        std::mem::replace(&mut self.held, false)
    }

    /// True exactly once per silence: when the tool is armed, not yet held,
    /// the timeout is on (> 0) and no pose came for longer than it.
    pub fn expired(&mut self, now: Instant, timeout: f64) -> bool {
        let Some(last) = self.last else {
            return false;
        };
        if self.held || timeout <= 0.0 {
            return false;
        }
        if now.saturating_duration_since(last).as_secs_f64() > timeout {
            self.held = true;
            return true;
        }
        false
    }

    pub fn held(&self) -> bool {
        self.held
    }

    /// Seconds since the last accepted pose (None before the first).
    pub fn silence(&self, now: Instant) -> Option<f64> {
        self.last
            .map(|l| now.saturating_duration_since(l).as_secs_f64())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn holds_once_after_the_timeout_and_releases_on_a_pose() {
        let t0 = Instant::now();
        let at = |s: f64| t0 + Duration::from_secs_f64(s);
        let mut d = DeadMan::default();
        // not armed before the first pose
        assert!(!d.expired(at(100.0), 0.5));
        assert_eq!(d.silence(at(1.0)), None);
        assert!(!d.accepted(at(1.0)));
        assert!(!d.expired(at(1.4), 0.5));
        assert!(!d.expired(at(1.5), 0.5), "exactly at the timeout: not yet");
        assert!(d.expired(at(1.51), 0.5));
        assert!(d.held());
        assert!(!d.expired(at(3.0), 0.5), "reported once");
        assert!((d.silence(at(3.0)).unwrap() - 2.0).abs() < 1e-9);
        assert!(d.accepted(at(3.1)), "a pose ends the hold");
        assert!(!d.held());
        assert!(!d.expired(at(3.5), 0.5));
        assert!(d.expired(at(3.7), 0.5));
    }

    #[test]
    fn timeout_zero_never_holds() {
        let t0 = Instant::now();
        let mut d = DeadMan::default();
        d.accepted(t0);
        assert!(!d.expired(t0 + Duration::from_secs(3600), 0.0));
        assert!(!d.held());
    }
}
