//! The diagnostics level and message from the node's health figures. Pure.

/// Health figures over the last diagnostics period.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Health {
    /// Simulated over wall time in the last second.
    pub real_time_factor: f64,
    /// Ticks in the period that ended behind wall time.
    pub deadline_misses: u64,
    /// Steps in the period.
    pub steps: u64,
    /// Poses dropped in the period (non-finite, out of bounds, bad or
    /// non-unit quaternion, undecodable).
    pub dropped_poses: u64,
    /// Particles quarantined in the period.
    pub quarantined: u64,
    /// The last step error, if stepping currently fails.
    pub step_error: Option<String>,
    /// Tools held by the dead-man check (their pose stream stopped).
    pub tools_held: Vec<String>,
}

pub const OK: u8 = 0;
pub const WARN: u8 = 1;
pub const ERROR: u8 = 2;

/// Real-time factor below which the node reports it is behind.
pub const BEHIND_RTF: f64 = 0.9;

/// Deadline misses above this share of the period's steps make a WARN
/// [-]: the real-time target allows 1 % (docs/realtime.md); with one step
/// per 1-ms tick a preempted step or two in a second is below it, and a
/// WARN for each would make the level useless to watch.
pub const MISS_WARN_FRACTION: f64 = 0.01;

/// (level, message): ERROR on quarantined particles or failing steps, WARN
/// when behind real time or dropping poses, else OK.
pub fn assess(h: &Health) -> (u8, String) {
    let mut errors = Vec::new();
    let mut warns = Vec::new();
    if let Some(e) = &h.step_error {
        errors.push(format!("step failing: {e}"));
    }
    if h.quarantined > 0 {
        errors.push(format!("{} particles quarantined", h.quarantined));
    }
    let misses = h.deadline_misses as f64 > MISS_WARN_FRACTION * h.steps.max(1) as f64;
    if h.real_time_factor < BEHIND_RTF || misses {
        warns.push(format!(
            "behind real time (factor {:.2}, {} deadline misses)",
            h.real_time_factor, h.deadline_misses
        ));
    }
    if h.dropped_poses > 0 {
        warns.push(format!("{} tool poses dropped", h.dropped_poses));
    }
    if !h.tools_held.is_empty() {
        warns.push(format!(
            "no poses, holding still: {}",
            h.tools_held.join(", ")
        ));
    }
    if !errors.is_empty() {
        errors.extend(warns);
        (ERROR, errors.join("; "))
    } else if !warns.is_empty() {
        (WARN, warns.join("; "))
    } else {
        (OK, "running in real time".into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels() {
        let ok = Health {
            real_time_factor: 1.0,
            steps: 1000,
            ..Default::default()
        };
        assert_eq!(assess(&ok).0, OK);
        // 1 % of the second's steps late is within the target, more is not
        for (misses, level) in [(10, OK), (11, WARN)] {
            let h = Health {
                deadline_misses: misses,
                ..ok.clone()
            };
            assert_eq!(assess(&h).0, level, "{misses} misses");
        }
        assert_eq!(
            assess(&Health {
                real_time_factor: 0.5,
                ..ok.clone()
            })
            .0,
            WARN
        );
        // no steps in the period: any miss counts
        assert_eq!(
            assess(&Health {
                deadline_misses: 3,
                steps: 0,
                ..ok.clone()
            })
            .0,
            WARN
        );
        let w = assess(&Health {
            dropped_poses: 2,
            ..ok.clone()
        });
        assert_eq!(w.0, WARN);
        assert!(w.1.contains("2 tool poses dropped"));
        let e = assess(&Health {
            quarantined: 1,
            dropped_poses: 1,
            ..ok.clone()
        });
        assert_eq!(e.0, ERROR);
        assert!(e.1.contains("quarantined") && e.1.contains("dropped"));
        let h = assess(&Health {
            tools_held: vec!["stylus".into()],
            ..ok.clone()
        });
        assert_eq!(h.0, WARN);
        assert!(h.1.contains("holding still: stylus"), "{}", h.1);
        assert_eq!(
            assess(&Health {
                step_error: Some("cfl".into()),
                ..ok
            })
            .0,
            ERROR
        );
    }
}
